"""Old import path, kept for users: the module now lives at ``mrdlib.course.zoo``."""
import sys

from .course import zoo as _moved

sys.modules[__name__] = _moved
