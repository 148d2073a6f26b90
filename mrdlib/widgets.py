"""Old import path, kept for users: the module now lives at ``mrdlib.render.widgets``."""
import sys

from .render import widgets as _moved

sys.modules[__name__] = _moved
