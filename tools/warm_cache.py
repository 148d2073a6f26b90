"""Get the course ready before the notebooks run (``make test`` calls this before nbval): check
that the shipped course models (``mrdlib/course/models``: the tiny contrastive and diffusion
models, the diffusion-only baseline, the fusion ablation and the motion graph) are whole and
current, load them once, make the course world's windows (notebooks 02, 03), and render the
held-out General MIDI music set (notebook 10) once with FluidSynth into
``$MRD_CACHE/data/gm_music`` (skipped with a note when fluidsynth or a GM soundfont is missing).
Nothing is trained: a stale or damaged shipped model is an error that says to run
``make course-models``.

    python tools/warm_cache.py            # prints what it checked and how long it took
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
    problems = zoo.shipped_problems("tiny")
    if problems:
        for line in problems:
            print(f"warm_cache: {line}", file=sys.stderr)
        return 1
    MotionRAGDiff.fit(profile="tiny")          # contrastive + diffusion models, the graph
    zoo.diffusion("tiny", retrieval=False)    # the diffusion-only baseline (notebook 08)
    trained = [o["name"] for o in zoo.OBTAINED if o["trained"]]
    if trained:                                # cannot happen while the check above passes
        print(f"warm_cache: trained {', '.join(map(str, trained))}", file=sys.stderr)
        return 1
    print(f"shipped course models checked and loaded in {time.perf_counter() - t0:.0f} s "
          f"({zoo.SHIPPED_DIR}); nothing trained")
    t0 = time.perf_counter()
    zoo.contrastive_data("tiny")          # the windows notebooks 02 and 03 read (no training)
    print(f"course windows ready in {time.perf_counter() - t0:.0f} s: {zoo.cache_dir()}")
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
