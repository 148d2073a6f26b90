"""Benchmark: stage 1's energy term: what it buys on real music, what it costs in the course world.

    python benchmarks/energy.py [--quick]

Stage 1 (the tiny profile's settings, beat retiming included) with ``Stage1Config.energy_weight``
swept, on two sets:

- the course world's held-out songs (``_heldout``: 16 test dances of 8 songs + 16 songs of another
  seed; graph of the train split): FID_k, FID_g, Div_k, BAS, PFC as in ``benchmarks/diffusion.py``,
  and ``loudness_corr`` / ``onset_corr``: the per-second motion energy against the music's
  loudness (``mrdlib.loudness``) / onset envelope (``metrics.energy_correlation``), beside the
  ground-truth dances' own (``ground_truth_loudness_corr``: how much the world's dancers follow
  the loudness);
- the held-out General MIDI set (``mrdlib.data.gm_music``; FluidSynth): ``loudness_corr``,
  ``onset_corr``, BAS against the MIDI's beats and its z against 20 circular shifts, per song and
  on average.

Writes ``benchmarks/results/energy.json``: ``sweep`` (one object per setting: ``weight``,
``source``, ``synthetic`` {...}, ``real`` {..., ``songs``}), ``ground_truth_loudness_corr``,
``ground_truth_onset_corr`` and the baseline (weight 0) ratios of each setting
(``fid_k_ratio`` etc.). ``--quick``: weights 0 and 0.3 on three GM songs.
"""
from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time
import warnings

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")   # before torch loads OpenMP (_machine.py)
sys.path.insert(0, ROOT)
sys.path.insert(0, HERE)

from _heldout import (  # noqa: E402
    EXTRA_SECONDS,
    EXTRA_SEED,
    EXTRA_SONGS,
    HeldOut,
    HeldOutSong,
    score,
    upsample,
)
from _machine import write_result  # noqa: E402
from beats import QUICK_SONGS  # noqa: E402

FPS = 30.0
WEIGHTS = (0.0, 0.05, 0.1, 0.2, 0.3, 0.5)


def _corr(joints, curve):
    from mrdlib import metrics
    n = min(len(joints), len(curve))
    return float(metrics.energy_correlation(joints[:n], FPS, curve[:n], FPS))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    from mrdlib import metrics, profiles
    from mrdlib.course import zoo
    from mrdlib.course.pipeline import MotionRAGDiff
    from mrdlib.data import gm_music, synth
    from mrdlib.graph.stage1 import Embedder, build_graph, stage1
    from mrdlib.loudness import music_loudness
    from mrdlib.metrics.protocols import MetricWarning
    from mrdlib.music import Music

    warnings.simplefilter("ignore", MetricWarning)
    prof = profiles.Profile.tiny()
    cm = zoo.contrastive(prof, progress=False)
    emb = Embedder.from_contrastive(cm)
    ds = synth.make_dataset(prof.n_synth_songs, prof.synth_seconds, prof.seed)
    graph = build_graph(list(ds.split("train")), emb)
    extra = synth.make_dataset(EXTRA_SONGS, EXTRA_SECONDS, EXTRA_SEED, dancers_per_song=1)
    synth_music = [(it, Music.load(it.audio, it.sr)) for it in list(ds.split("test")) + list(extra)]
    pool = [upsample(it.motion.joints()) for it in ds]
    gt_loud = [_corr(it.motion.joints(), music_loudness(m)) for it, m in synth_music]
    gt_onset = [_corr(it.motion.joints(), m.features[:, 0]) for it, m in synth_music]

    pipe = MotionRAGDiff.fit(profile="tiny")
    songs = gm_music.heldout_music_set(names=QUICK_SONGS if args.quick else None)
    real_music = [(s, Music.load(s.path)) for s in songs]

    settings = [(w, "loudness") for w in ((0.0, 0.3) if args.quick else WEIGHTS)]
    if not args.quick:
        settings.append((0.3, "onset"))
    sweep = []
    for weight, source in settings:
        t0 = time.process_time()
        cfg = dataclasses.replace(prof.stage1, energy_weight=weight, energy_source=source)
        held_songs = []
        for it, m in synth_music:
            r1 = stage1(m, graph, emb, config=cfg)
            held_songs.append(HeldOutSong(it, m.features, r1, None))
        seqs = [s.stage1.motion_mg.joints() for s in held_songs]
        syn = score(seqs, HeldOut(held_songs, pool, graph, emb))
        syn["loudness_corr"] = float(np.mean([_corr(j, music_loudness(m))
                                              for j, (_, m) in zip(seqs, synth_music)]))
        syn["onset_corr"] = float(np.mean([_corr(j, m.features[:, 0])
                                           for j, (_, m) in zip(seqs, synth_music)]))
        rows = []
        for song, m in real_music:
            j = pipe.generate(m, stage=1, stage1_config=cfg).motion.joints()
            rep = metrics.beat_alignment_report(j, song.beats_s, FPS)
            rows.append({"name": song.name, "loudness_corr": round(_corr(j, music_loudness(m)), 4),
                         "onset_corr": round(_corr(j, m.features[:, 0]), 4),
                         "bas": round(rep.bas, 4), "bas_z": round(rep.z, 2)})
        real = {k: round(float(np.mean([r[k] for r in rows])), 4)
                for k in ("loudness_corr", "onset_corr", "bas", "bas_z")}
        real["songs"] = rows
        entry = {"weight": weight, "source": source,
                 "synthetic": {k: round(float(v), 4) for k, v in syn.items()}, "real": real,
                 "cpu_seconds": round(time.process_time() - t0, 1)}
        sweep.append(entry)
        print(f"  weight {weight:<4g} {source:8s} synthetic FID_k {syn['fid_k']:6.2f} FID_g "
              f"{syn['fid_g']:6.2f} BAS {syn['bas']:.3f} PFC {syn['pfc']:.4f} loudness r "
              f"{syn['loudness_corr']:+.2f} | real loudness r {real['loudness_corr']:+.2f} onset r "
              f"{real['onset_corr']:+.2f} BAS {real['bas']:.3f} z {real['bas_z']:.2f}", flush=True)
    base = sweep[0]["synthetic"]
    for e in sweep:
        e["ratios_to_weight_0"] = {f"{k}_ratio": round(e["synthetic"][k] / base[k], 4)
                                   for k in ("fid_k", "fid_g", "bas", "pfc") if base[k]}
    write_result("energy", {"sweep": sweep,
                            "ground_truth_loudness_corr": round(float(np.mean(gt_loud)), 4),
                            "ground_truth_onset_corr": round(float(np.mean(gt_onset)), 4),
                            "n_synthetic_songs": len(synth_music), "n_real_songs": len(real_music),
                            "quick": bool(args.quick)})
    print(f"ground truth (course world): loudness r {np.mean(gt_loud):+.3f}, onset r "
          f"{np.mean(gt_onset):+.3f}")


if __name__ == "__main__":
    main()
