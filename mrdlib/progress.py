"""Progress bars that stay out of CI, logs and stored notebook outputs.

On a terminal (stderr is a tty) a step shows a tqdm bar. Elsewhere (CI, ``2> log``, a notebook
runner) a bar would write every update as a carriage-return line, hundreds on one log line; there
a step writes a few plain lines instead: ``mrd: render: 225/900 frame (25%), 3.1 s`` at each
quarter and once at the end (``PLAIN_STEPS``).
"""
from __future__ import annotations

import os
import sys
import time

#: Plain lines per step where stderr is not a terminal: one at each 1/PLAIN_STEPS of the total
#: (the last one at the end); a step of unknown length writes one line at its end.
PLAIN_STEPS = 4


def progress_enabled(progress: bool | None = None) -> bool:
    """``progress`` if given, else on unless ``MRD_PROGRESS=0`` or ``CI`` is set."""
    if progress is not None:
        return bool(progress)
    if os.environ.get("MRD_PROGRESS", "") == "0" or os.environ.get("CI"):
        return False
    return True


def _is_terminal(stream) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError, OSError):     # no isatty, or a closed stream
        return False


def track(iterable, progress: bool | None = None, **kwargs):
    """``tqdm.auto.tqdm(iterable)`` when progress is enabled and stderr is a terminal; plain
    lines (``PlainProgress``) when it is enabled and stderr is not one; else the iterable itself.
    """
    if not progress_enabled(progress):
        return iterable
    if not _is_terminal(sys.stderr):
        return PlainProgress(iterable, **kwargs)
    from tqdm.auto import tqdm
    return tqdm(iterable, **kwargs)


class PlainProgress:
    """An iterable's progress as a few plain lines on stderr (no carriage returns): ``mrd: DESC:
    K/N UNIT (P%), S s`` at each 1/``PLAIN_STEPS`` of N, or ``mrd: DESC: K UNIT, S s`` once at
    the end where N is unknown. Takes tqdm's keywords (``desc``, ``unit``, ``total``,
    ``initial``; the others are ignored); ``set_postfix`` adds its values to the next line."""

    def __init__(self, iterable, desc: str | None = None, total=None, unit: str = "it",
                 initial: int = 0, stream=None, **_ignored):
        self.iterable = iterable
        self.desc = desc or "progress"
        self.unit = unit
        self.initial = int(initial or 0)
        if total is None and hasattr(iterable, "__len__"):
            total = len(iterable) + self.initial
        self.total = None if total is None else int(total)
        self.stream = stream
        self.postfix = ""
        self.lines = 0

    def __len__(self) -> int:
        return len(self.iterable)

    def set_postfix(self, **values) -> None:
        self.postfix = ", ".join(f"{k}={v}" for k, v in values.items())

    def _write(self, done: int, start: float) -> None:
        stream = self.stream if self.stream is not None else sys.stderr
        of = f"{done}/{self.total} {self.unit} ({100 * done // max(self.total, 1)}%)" \
            if self.total else f"{done} {self.unit}"
        extra = f", {self.postfix}" if self.postfix else ""
        print(f"mrd: {self.desc}: {of}, {time.perf_counter() - start:.1f} s{extra}",
              file=stream, flush=True)
        self.lines += 1

    def __iter__(self):
        start = time.perf_counter()
        done = self.initial
        marks = []
        if self.total:
            marks = sorted({self.total * k // PLAIN_STEPS for k in range(1, PLAIN_STEPS + 1)})
            marks = [m for m in marks if m > done]
        for item in self.iterable:
            yield item
            done += 1
            if marks and done >= marks[0]:
                while marks and done >= marks[0]:
                    marks.pop(0)
                self._write(done, start)
        if not self.total or done < self.total:         # unknown length, or ended early
            self._write(done, start)


def announce(message: str, progress: bool | None = None) -> None:
    """One line ``mrd: message`` on stderr when progress is enabled (what a long step is doing,
    before its first progress bar)."""
    if progress_enabled(progress):
        print(f"mrd: {message}", file=sys.stderr, flush=True)
