"""Benchmark of the beat trackers on the held-out General MIDI music set (``mrdlib.data.gm_music``).

    python benchmarks/beats.py [--quick]

Renders the set with FluidSynth (cached under ``$MRD_CACHE/data/gm_music``), tracks beats with the
fixed-tempo tracker (one tempo per song: the features' beat column, librosa's ``beat_track``) and
the dynamic tracker (a local tempo per frame, ``mrdlib.beats``), and scores both against the
beats the MIDI file defines with mir_eval. Writes ``benchmarks/results/beats.json``:

- ``songs``: per song ``name``, ``tempo`` (the MIDI's), ``beat_f_measure`` (dynamic tracker; F
  with a 70 ms window), ``beat_cmlt``, ``beat_amlt`` (continuity at the correct metrical level /
  at any allowed level), the same three for ``..._fixed_tempo``, and ``tempo_changes_found``
  (where the dynamic tempo settles on a new value, seconds and BPM), ``offbeat_ratio`` (rho of
  ``mrdlib.beat_phase``: the kick drum's onsets between the tracked beats over those on them; the
  beats move half a beat above ``PHASE_FLIP_RATIO``) and ``beat_f_measure_no_phase_check`` (the
  dynamic tracker without that check, the same run);
- ``mean``: the mean of every score over the songs; ``seconds``: the wall time of each tracker.
Songs whose ground truth starts at 0 s are scored from 5 s, mir_eval's default (the trackers need
a few beats to lock on, as listeners do).
``--quick`` scores three short songs.
"""
from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")   # before torch loads OpenMP (_machine.py)
sys.path.insert(0, ROOT)
sys.path.insert(0, HERE)

from _machine import write_result  # noqa: E402

QUICK_SONGS = ("rock_120_4-4", "waltz_90_3-4", "tempo_change_96_132")


def scores(reference_s: np.ndarray, estimated_s: np.ndarray) -> dict:
    """F-measure, CMLt and AMLt of estimated beats against the reference (mir_eval)."""
    import mir_eval
    ref = mir_eval.beat.trim_beats(np.asarray(reference_s, float))
    est = mir_eval.beat.trim_beats(np.asarray(estimated_s, float))
    f = mir_eval.beat.f_measure(ref, est)
    _cmlc, cmlt, _amlc, amlt = mir_eval.beat.continuity(ref, est)
    return {"f_measure": float(f), "cmlt": float(cmlt), "amlt": float(amlt)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    from mrdlib import beats
    from mrdlib.data import gm_music
    from mrdlib.music import Music

    names = QUICK_SONGS if args.quick else None
    songs = gm_music.heldout_music_set(names=names)
    rows, seconds = [], {"fixed": 0.0, "dynamic": 0.0}
    for song in songs:
        music = Music.load(song.path)
        row = {"name": song.name, "tempo": song.spec.bpm_text()}
        for tracker, suffix in (("dynamic", ""), ("fixed", "_fixed_tempo")):
            start = time.perf_counter()
            est = music.dance_beats(tracker)
            seconds[tracker] += time.perf_counter() - start
            for k, v in scores(song.beats_s, est).items():
                row[f"beat_{k}{suffix}"] = round(v, 4)
        row["offbeat_ratio"] = round(float(music._derived.get("offbeat_ratio", 0.0)), 3)
        unchecked = Music.from_features(music.features).dance_beats("dynamic")
        row["beat_f_measure_no_phase_check"] = round(scores(song.beats_s, unchecked)
                                                     ["f_measure"], 4)
        row["tempo_changes_found"] = [[round(t, 1), round(b, 1)] for t, b in
                                      beats.tempo_changes(music.tempo("dynamic"), 30.0)]
        rows.append(row)
        print(f"  {song.name:24s} F {row['beat_f_measure']:.3f} "
              f"(no phase check {row['beat_f_measure_no_phase_check']:.3f}, rho "
              f"{row['offbeat_ratio']:.2f}; fixed {row['beat_f_measure_fixed_tempo']:.3f})  "
              f"AMLt {row['beat_amlt']:.3f} "
              f"(fixed {row['beat_amlt_fixed_tempo']:.3f})", flush=True)
    keys = [k for k in rows[0] if k.startswith("beat_")]
    mean = {k: round(float(np.mean([r[k] for r in rows])), 4) for k in keys}
    print("mean", mean)
    write_result("beats", {"songs": rows, "mean": mean,
                           "seconds": {k: round(v, 3) for k, v in seconds.items()},
                           "quick": bool(args.quick)})


if __name__ == "__main__":
    main()
