"""Benchmark: does the course dance follow music the synthetic world never made?

    python benchmarks/real_music.py [--quick]

On the held-out General MIDI set (``mrdlib.data.gm_music``: rendered with FluidSynth, beats from
the MIDI file), the course pipeline (tiny profile, cached models) dances every song with stage 1
as the paper has it (retrieval and stitching), stage 1 as the course runs it (beat retiming on the
dynamic tracker's beats) and stage 2 (the course refinement of the latter). Writes
``benchmarks/results/real_music.json``:

- ``songs``: one object per song: ``name``, ``bas`` (the course stage 2 against the MIDI's beats,
  Bailando's BAS at 30 fps), ``bas_shift_mean`` / ``bas_shift_std`` (the same dance circularly
  shifted 20 times: its chance level), ``bas_z``, ``bas_z_on_beat`` (the z of a reference dance
  with a motion beat on every MIDI beat, ``metrics.on_beat_reference``: the most a dance can
  reach on this song under the same shifts), ``energy_corr`` (per-second motion energy
  against the music's loudness, ``mrdlib.loudness``; ``energy_corr_onset`` against the onset
  envelope, which hardly sees loudness), ``planted_foot_speed_stage1`` / ``_stage2`` (median
  horizontal speed of planted feet, m/s), ``below_floor_fraction_stage1`` / ``_stage2``
  (frames with a joint more than 2 cm below the floor), ``beat_f_measure`` /
  ``beat_f_measure_fixed_tempo`` (mir_eval, dynamic and fixed-tempo trackers), and the same
  BAS figures for ``stage1_paper`` (no retiming) and ``stage1`` (retimed) under
  ``bas_stage1_paper`` etc.;
- ``mean``: the mean of every number over the songs; ``targets``: the issue's criteria and
  whether they hold; ``z_max_periodic``: the largest z a dance locked to strictly periodic beats
  can reach at 120 BPM (a shift by a whole number of periods re-aligns it), for reading ``bas_z``.
``--quick``: three short songs.
"""
from __future__ import annotations

import argparse
import dataclasses
import math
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
from beats import QUICK_SONGS, scores  # noqa: E402

FPS = 30.0


def z_max_periodic(bpm: float = 120.0, sigma_s: float = 0.05) -> float:
    """z of a dance locked to strictly periodic beats against uniformly random shifts:
    f(phi) = exp(-phi^2 / 2 sigma^2), mean m = sigma sqrt(2 pi) / P, E[f^2] = sigma sqrt(pi) / P,
    z = (1 - m) / sqrt(E[f^2] - m^2) (sigma << P)."""
    P = 60.0 / bpm
    m = sigma_s * math.sqrt(2 * math.pi) / P
    return (1 - m) / math.sqrt(sigma_s * math.sqrt(math.pi) / P - m * m)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    from mrdlib import metrics
    from mrdlib.course.pipeline import MotionRAGDiff
    from mrdlib.data import gm_music
    from mrdlib.loudness import music_loudness
    from mrdlib.metrics.protocols import MetricWarning
    from mrdlib.music import Music

    warnings.simplefilter("ignore", MetricWarning)
    pipe = MotionRAGDiff.fit(profile="tiny")
    paper_stage1 = dataclasses.replace(pipe.profile.stage1, retime=None)
    songs = gm_music.heldout_music_set(names=QUICK_SONGS if args.quick else None)
    rows = []
    for song in songs:
        music = Music.load(song.path)
        gen = pipe.generate(music, stage=2)
        plain = pipe.generate(music, stage=1, stage1_config=paper_stage1).motion
        dances = {"stage1_paper": plain, "stage1": gen.motion_mg, "stage2": gen.motion}
        row = {"name": song.name, "tempo": song.spec.bpm_text(), "seconds": song.duration_s}
        for key, motion in dances.items():
            rep = metrics.beat_alignment_report(motion.joints(), song.beats_s, FPS)
            tag = "" if key == "stage2" else f"_{key}"
            row[f"bas{tag}"] = round(rep.bas, 4)
            row[f"bas_shift_mean{tag}"] = round(rep.shift_mean, 4)
            row[f"bas_shift_std{tag}"] = round(rep.shift_std, 4)
            row[f"bas_z{tag}"] = round(rep.z, 2)
        # the z of a dance with a motion beat on every MIDI beat: how far a dance can get here
        ref = metrics.on_beat_reference(song.beats_s, (len(gen.motion) - 1) / FPS)
        row["bas_z_on_beat"] = round(ref.z, 2)
        loud, onset = music_loudness(music), music.features[:, 0]
        for tag, motion in (("", gen.motion), ("_stage1", gen.motion_mg)):
            row[f"energy_corr{tag}"] = round(metrics.energy_correlation(
                motion.joints(), FPS, loud, FPS), 4)
            row[f"energy_corr_onset{tag}"] = round(metrics.energy_correlation(
                motion.joints(), FPS, onset, FPS), 4)
        for key in ("stage1", "stage2"):
            j = dances[key].joints()
            row[f"planted_foot_speed_{key}"] = round(metrics.planted_foot_speed(j, FPS), 4)
            row[f"below_floor_fraction_{key}"] = round(metrics.below_floor_fraction(j), 4)
        row["beat_f_measure"] = round(scores(song.beats_s, music.dance_beats("dynamic"))
                                      ["f_measure"], 4)
        row["beat_f_measure_fixed_tempo"] = round(scores(song.beats_s,
                                                         music.dance_beats("fixed"))
                                                  ["f_measure"], 4)
        rows.append(row)
        print(f"  {song.name:24s} BAS s1-paper {row['bas_stage1_paper']:.3f} "
              f"s1 {row['bas_stage1']:.3f} s2 {row['bas']:.3f} (shift {row['bas_shift_mean']:.3f}"
              f" +- {row['bas_shift_std']:.3f}, z {row['bas_z']:.1f} of "
              f"{row['bas_z_on_beat']:.1f} on the beats)  energy "
              f"{row['energy_corr']:.2f}  feet s1 {row['planted_foot_speed_stage1']:.3f} s2 "
              f"{row['planted_foot_speed_stage2']:.3f} m/s", flush=True)
    numeric = [k for k, v in rows[0].items() if isinstance(v, (int, float)) and k != "seconds"]
    mean = {k: round(float(np.mean([r[k] for r in rows])), 4) for k in numeric}
    margin = [r["bas"] - r["bas_shift_mean"] for r in rows]
    targets = {
        "bas_above_shift_mean_plus_3_std_every_song": all(
            r["bas"] > r["bas_shift_mean"] + 3 * r["bas_shift_std"] for r in rows),
        "songs_bas_above_shift_mean_plus_3_std": int(sum(
            r["bas"] > r["bas_shift_mean"] + 3 * r["bas_shift_std"] for r in rows)),
        "songs_where_a_dance_on_every_beat_passes_3_std": int(sum(
            r["bas_z_on_beat"] > 3 for r in rows)),
        "bas_margin_mean": round(float(np.mean(margin)), 4),
        "bas_margin_mean_at_least_0.1": bool(np.mean(margin) >= 0.1),
        "energy_corr_mean_at_least_0.3": bool(mean["energy_corr"] >= 0.3),
        "planted_foot_speed_stage2_at_most_twice_stage1_and_under_0.05": bool(
            mean["planted_foot_speed_stage2"] <= 2 * mean["planted_foot_speed_stage1"]
            and mean["planted_foot_speed_stage2"] < 0.05),
        "below_floor_fraction_stage2_under_0.01": bool(mean["below_floor_fraction_stage2"]
                                                       < 0.01),
    }
    print("mean", mean)
    print("targets", targets)
    write_result("real_music", {"songs": rows, "mean": mean, "targets": targets,
                                "z_max_periodic_120bpm": round(z_max_periodic(), 3),
                                "quick": bool(args.quick)})


if __name__ == "__main__":
    main()
