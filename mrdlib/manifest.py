"""Old import path, kept for users: the module now lives at ``mrdlib.course.manifest``."""
import sys

from .course import manifest as _moved

sys.modules[__name__] = _moved
