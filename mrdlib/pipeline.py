"""Old import path, kept for users: the module now lives at ``mrdlib.course.pipeline``."""
import sys

from .course import pipeline as _moved

sys.modules[__name__] = _moved
