"""mrdlib: a teachable re-implementation of MotionRAG-Diff (retrieval-augmented diffusion for
long-term music-to-dance generation; Huang, Zhang, Zhang 2025).

Stage 1 (``contrastive``, ``graph``, ``smoothing``) retrieves and stitches dance clips for music of
any length; stage 2 (``diffusion``) refines them; ``metrics`` evaluates as the field does.
"""
from __future__ import annotations

__version__ = "0.1.0"

from . import profiles  # noqa: E402,F401
from .course.notebook import setup_notebook  # noqa: E402,F401

__all__ = ["setup_notebook", "profiles", "__version__"]


def __getattr__(name):
    # Sub-packages load lazily so ``import mrdlib`` stays fast (torch and librosa are heavy).
    import importlib
    if name in {"skeleton", "rotations", "motion", "audio", "data", "metrics", "contrastive",
                "graph", "smoothing", "stage1", "diffusion", "render", "widgets", "export",
                "pipeline", "zoo", "cli", "errors", "manifest", "course", "music", "windows",
                "io_utils"}:
        return importlib.import_module(f".{name}", __name__)
    raise AttributeError(f"module 'mrdlib' has no attribute {name!r}")
