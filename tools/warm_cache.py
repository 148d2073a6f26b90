"""Warm the course model cache before the notebooks run (``make test`` calls this before nbval):
the tiny contrastive and diffusion models, the diffusion-only baseline and the motion graph,
trained deterministically into ``$MRD_CACHE`` once, so no notebook cell ever trains a model; and
the held-out General MIDI music set (notebook 10), rendered once with FluidSynth into
``$MRD_CACHE/data/gm_music`` (skipped with a note when fluidsynth or a GM soundfont is missing).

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
    from mrdlib.data import gm_music
    if gm_music.synthesiser_available():
        t0 = time.perf_counter()
        songs = gm_music.heldout_music_set()      # rendered once, then found by its checksums
        print(f"held-out GM music set ready in {time.perf_counter() - t0:.0f} s: {len(songs)} "
              f"songs in {gm_music.default_folder()}")
    else:
        print("held-out GM music set skipped: the fluidsynth program or a General MIDI "
              f"soundfont is missing (notebook 10 needs them: {gm_music.APT_COMMAND})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
