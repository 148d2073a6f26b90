"""Old import path, kept for users: the module now lives at ``mrdlib.graph.smoothing``."""
import sys

from .graph import smoothing as _moved

sys.modules[__name__] = _moved
