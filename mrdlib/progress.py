"""Progress bars that stay out of CI and stored notebook outputs."""
from __future__ import annotations

import os
import sys


def progress_enabled(progress: bool | None = None) -> bool:
    """``progress`` if given, else on unless ``MRD_PROGRESS=0`` or ``CI`` is set."""
    if progress is not None:
        return bool(progress)
    if os.environ.get("MRD_PROGRESS", "") == "0" or os.environ.get("CI"):
        return False
    return True


def track(iterable, progress: bool | None = None, **kwargs):
    """``tqdm.auto.tqdm(iterable)`` when progress is enabled, else the iterable itself."""
    if not progress_enabled(progress):
        return iterable
    from tqdm.auto import tqdm
    return tqdm(iterable, **kwargs)


def announce(message: str, progress: bool | None = None) -> None:
    """One line ``mrd: message`` on stderr when progress is enabled (what a long step is doing,
    before its first progress bar)."""
    if progress_enabled(progress):
        print(f"mrd: {message}", file=sys.stderr, flush=True)
