"""Old import path, kept for users: the module now lives at ``mrdlib.graph.stage1``."""
import sys

from .graph import stage1 as _moved

sys.modules[__name__] = _moved
