"""Benchmark: does a looser beat retiming make stage 1 follow real music better?

    python benchmarks/retiming.py [--quick]

Stage 1 of the course pipeline (tiny profile, cached models) on the held-out General MIDI set
(``mrdlib.data.gm_music``; FluidSynth), with ``RetimeConfig`` varied one setting at a time: the
playback-rate bounds, the drift bound, the cost of a skipped music beat, the rate weight. For
each setting and song: BAS against the MIDI's beats, its z against 20 circular shifts
(``metrics.beat_alignment_report``), and the share of the tracked music beats the warp pairs
with a dance beat (``Retiming.matched / n_music_beats``).

Writes ``benchmarks/results/retiming.json``: ``settings`` (one object per setting: ``name``,
``retime`` (the changed fields), ``bas_mean``, ``bas_z_mean``, ``songs_z_above_3``,
``matched_fraction_mean``, ``songs`` [{``name``, ``bas``, ``bas_z``, ``matched_fraction``}]) and
``ratios_to_default`` (``bas_ratio``, ``bas_z_ratio`` of each setting against the default
measured in the same run). ``--quick``: three short songs, two settings.
"""
from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import warnings

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")   # before torch loads OpenMP (_machine.py)
sys.path.insert(0, ROOT)
sys.path.insert(0, HERE)

from _machine import write_result  # noqa: E402
from beats import QUICK_SONGS  # noqa: E402

FPS = 30.0
#: name -> the RetimeConfig fields changed from the default.
SETTINGS = {
    "default": {},
    "wider rate bounds": {"min_rate": 0.75, "max_rate": 1.33},
    "larger drift": {"max_drift_s": 0.45},
    "costlier skipped music beat": {"skip_music": 2.0},
    "smaller rate weight": {"rate_weight": 2.0},
    "wider rate bounds and larger drift": {"max_drift_s": 0.45, "min_rate": 0.75,
                                           "max_rate": 1.33},
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    from mrdlib import metrics
    from mrdlib.course.pipeline import MotionRAGDiff
    from mrdlib.data import gm_music
    from mrdlib.metrics.protocols import MetricWarning
    from mrdlib.music import Music

    warnings.simplefilter("ignore", MetricWarning)
    pipe = MotionRAGDiff.fit(profile="tiny", lazy_diffusion=True)
    base = pipe.profile.stage1
    songs = [(s, Music.load(s.path))
             for s in gm_music.heldout_music_set(names=QUICK_SONGS if args.quick else None)]
    chosen = list(SETTINGS)[:2] if args.quick else list(SETTINGS)
    results = []
    for name in chosen:
        cfg = dataclasses.replace(base, retime=dataclasses.replace(base.retime, **SETTINGS[name]))
        rows = []
        for song, music in songs:
            gen = pipe.generate(music, stage=1, stage1_config=cfg)
            rep = metrics.beat_alignment_report(gen.motion.joints(), song.beats_s, FPS)
            warp = gen.stage1.retiming
            rows.append({"name": song.name, "bas": round(rep.bas, 4), "bas_z": round(rep.z, 2),
                         "matched_fraction": round(warp.matched / max(1, warp.n_music_beats), 3)})
        entry = {"name": name, "retime": SETTINGS[name],
                 "bas_mean": round(float(np.mean([r["bas"] for r in rows])), 4),
                 "bas_z_mean": round(float(np.mean([r["bas_z"] for r in rows])), 3),
                 "songs_z_above_3": int(sum(r["bas_z"] > 3 for r in rows)),
                 "matched_fraction_mean": round(float(np.mean([r["matched_fraction"]
                                                                for r in rows])), 3),
                 "songs": rows}
        results.append(entry)
        print(f"  {name:36s} BAS {entry['bas_mean']:.3f}  z {entry['bas_z_mean']:.2f}  z > 3 on "
              f"{entry['songs_z_above_3']}  matched {entry['matched_fraction_mean']:.2f}",
              flush=True)
    default = results[0]
    ratios = {e["name"]: {"bas_ratio": round(e["bas_mean"] / default["bas_mean"], 4),
                          "bas_z_ratio": round(e["bas_z_mean"] / default["bas_z_mean"], 4)}
              for e in results}
    path = write_result("retiming", {"settings": results, "ratios_to_default": ratios,
                                     "n_songs": len(songs), "quick": bool(args.quick)})
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
