"""Warm the course model cache before the notebooks run (``make test`` calls this before nbval):
the tiny contrastive and diffusion models, the diffusion-only baseline and the motion graph,
trained deterministically into ``$MRD_CACHE`` once, so no notebook cell ever trains a model.

    python tools/warm_cache.py            # prints what was trained or found, and how long it took
"""
from __future__ import annotations

import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def main() -> int:
    os.environ.setdefault("MRD_PROGRESS", "0")
    from mrdlib.course import zoo
    from mrdlib.course.pipeline import MotionRAGDiff
    t0 = time.perf_counter()
    MotionRAGDiff.fit(profile="tiny")          # contrastive + diffusion models, the graph
    zoo.diffusion("tiny", retrieval=False)    # the diffusion-only baseline (notebook 08)
    print(f"course model cache warm in {time.perf_counter() - t0:.0f} s: {zoo.cache_dir()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
