"""Motion graph and stage 1: build speed, pruning, long-song retrieval, seams, beat alignment.

    python benchmarks/graph.py            -> benchmarks/results/graph.json

Figures (all measured here, on this machine):

- ``build_seconds_5000_clips``: bank features + Algorithm 1 + pruning for 5000 clips of 1 s
  (synthetic world, mirrored takes, windows every 10 frames so 5000 clips fit); embedding excluded.
  Wall time, best of ``BUILD_REPEATS`` (all runs and their CPU times are listed too: the machine
  is shared, see ``load_average_at_start``); the last run's bank/edges/prune split is given.
- ``speedup_vs_pair_loop``: the literal per-pair loop of Algorithm 1 (``pair_loop_edges``) timed
  on ``PAIR_LOOP_ROWS`` source clips against all 5000 targets, extrapolated linearly to all rows
  (its cost per pair does not depend on the pair), divided by the vectorised edge time.
- ``kept_fraction``: nodes kept by pruning on the AIST++ stubs, default GraphConfig, clips of the
  contrastive window (2 s) [and of 1 s].
- ``stage1_seconds_10min``, ``frames_10min``: stage 1 (music embedding, emissions, Viterbi, top-k,
  stitching) for a 10-minute synthetic song; music features are computed before the clock starts.
- ``seam_ratio``: mean over synthetic seams of the largest joint velocity change at the seam over
  the 99th percentile inside clips, after smoothing (offset, 0.2 s); ``seam_ratio_before``:
  root alignment only.
- ``bas_stage1``, ``bas_random_walk``: Bailando BAS on held-out (test split) songs of the synthetic
  world, graph built on the train split (fixed 2 s clips); the random walk is averaged over 5
  seeds. Also ``bas_stage1_beat_aligned`` (clips cut at their music's beats, 4 beats each),
  ``bas_stage1_beat_embedder`` (the untrained rhythm baseline instead of the contrastive model)
  and ``bas_ground_truth`` (the songs' own dances).
"""
from __future__ import annotations

import os
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))
sys.path.insert(0, HERE)

from _machine import write_result  # noqa: E402

N_CLIPS = 5000
PAIR_LOOP_ROWS = 4
BUILD_REPEATS = 2
LONG_SONG_S = 600.0


def _timed(fn, *a, **k):
    t = time.perf_counter()
    out = fn(*a, **k)
    return out, time.perf_counter() - t


def bench_build(motions) -> dict:
    from mrdlib.graph import ClipBank, GraphConfig, MotionGraph, build_edges, pair_loop_edges
    takes = motions + [m.mirror() for m in motions]
    walls, cpus = [], []
    for _ in range(BUILD_REPEATS):        # the machine is shared: report every run and the best
        t0, c0 = time.perf_counter(), time.process_time()
        bank = ClipBank.from_motions(takes, clip_len=30, stride=10)
        bank = bank.subset(np.arange(min(N_CLIPS, len(bank))))
        t_bank = time.perf_counter() - t0
        edges, t_edges = _timed(build_edges, bank, GraphConfig())
        graph = MotionGraph(bank, np.arange(len(bank)), edges, GraphConfig())
        pruned, t_prune = _timed(graph.prune)
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    _, t_loop = _timed(pair_loop_edges, bank, GraphConfig(), range(PAIR_LOOP_ROWS))
    loop_all = t_loop * len(bank) / PAIR_LOOP_ROWS
    return {"n_clips": len(bank), "build_seconds_5000_clips": min(walls),
            "build_seconds_all_runs": walls, "build_cpu_seconds_all_runs": cpus,
            "bank_seconds": t_bank, "edges_seconds": t_edges, "prune_seconds": t_prune,
            "n_edges_5000": len(edges), "kept_fraction_5000": pruned.kept_fraction,
            "pair_loop_seconds_measured": t_loop, "pair_loop_rows_measured": PAIR_LOOP_ROWS,
            "pair_loop_seconds_extrapolated": loop_all,
            "speedup_vs_pair_loop": loop_all / t_edges}


def bench_stubs(window: int) -> dict:
    import glob

    from mrdlib.data import aistpp
    from mrdlib.graph import ClipBank, GraphConfig, MotionGraph
    root = os.path.join(os.path.dirname(HERE), "data_stubs", "aistpp", "motions")
    motions = [aistpp.load_motion(p) for p in sorted(glob.glob(os.path.join(root, "*.pkl")))]
    out = {}
    for clip_len in (window, 30):
        g = MotionGraph.build(ClipBank.from_motions(motions, clip_len=clip_len), GraphConfig())
        p = g.prune()
        out[f"kept_fraction_clip{clip_len}"] = p.kept_fraction
        out[f"stats_before_clip{clip_len}"] = g.stats().as_dict()
        out[f"stats_after_clip{clip_len}"] = p.stats().as_dict()
    out["kept_fraction"] = out[f"kept_fraction_clip{window}"]
    from mrdlib.data import finedance
    fd_root = os.path.join(os.path.dirname(HERE), "data_stubs", "finedance", "motion")
    fd = [finedance.load_motion(p) for p in sorted(glob.glob(os.path.join(fd_root, "*.npy")))]
    if fd:
        g = MotionGraph.build(ClipBank.from_motions(fd, clip_len=30), GraphConfig())
        out["kept_fraction_finedance_stub_clip30"] = g.prune().kept_fraction
    return out


def bas_of(motion, feats) -> float:
    from mrdlib.graph.stage1 import BEAT_COLUMN
    from mrdlib.metrics import beat_align_score
    beats = np.flatnonzero(feats[:, BEAT_COLUMN] > 0.5) / 30.0
    return float(beat_align_score(motion.joints(), beats, 30))


def _embedder():
    """The course's contrastive model when it is already in the zoo's cache (training it here
    would dominate the benchmark), else the untrained rhythm baseline ``beat_embedder``.
    ``MRD_BENCH_EMBEDDER=contrastive`` forces the model (training it if needed)."""
    import glob

    from mrdlib.course import zoo
    from mrdlib.graph.stage1 import Embedder, beat_embedder
    want = os.environ.get("MRD_BENCH_EMBEDDER", "auto")
    cached = glob.glob(str(zoo.cache_dir() / "models" / "contrastive-tiny-*"))
    if want == "contrastive" or (want == "auto" and cached):
        return (Embedder.from_contrastive(zoo.contrastive("tiny", progress=False)),
                "contrastive (zoo, tiny)")
    return beat_embedder(60), "beats (untrained rhythm baseline; contrastive model not cached)"


def main() -> int:
    import torch
    torch.set_num_threads(1)
    from mrdlib import audio
    from mrdlib.data import synth
    from mrdlib.graph.smoothing import SmoothingConfig, seam_roughness
    from mrdlib.graph.stage1 import (
        BEAT_COLUMN,
        Stage1Config,
        beat_embedder,
        build_graph,
        random_walk_motion,
        stage1,
    )

    figures = {"load_average_at_start": list(os.getloadavg())}
    t = time.perf_counter()
    ds = synth.make_dataset(24, 24.0, 0)
    print(f"synthetic world: {len(ds)} takes in {time.perf_counter() - t:.0f} s", flush=True)
    figures.update(bench_build([it.motion for it in ds]))
    print("build:", {k: round(v, 3) for k, v in figures.items() if isinstance(v, float)},
          flush=True)

    emb, figures["embedder"] = _embedder()
    figures.update(bench_stubs(emb.window))

    train = [it for it in ds.split("train")]
    graph, t_graph = _timed(build_graph, train, emb)
    figures["stage1_graph_nodes"] = len(graph)
    figures["stage1_graph_build_seconds_with_embedding"] = t_graph

    # -- a 10-minute song ------------------------------------------------------------------------
    song = synth.make_song("HO", LONG_SONG_S, 7, sr=22050)
    feats = audio.music_features(song.audio, song.sr)
    res, t_s1 = _timed(stage1, feats, graph, emb)
    figures["stage1_seconds_10min"] = t_s1
    figures["frames_10min"] = len(res.motion_mg)
    figures["frames_10min_expected"] = int(LONG_SONG_S * 30)
    joints = res.motion_mg.joints()
    blend = SmoothingConfig().blend_frames(30)
    figures["seam_ratio"] = seam_roughness(joints, res.stitch.seams, blend).ratio_mean
    from mrdlib.graph.stage1 import assemble
    before = assemble(graph, res.path, res.windows, SmoothingConfig(method="none"))
    figures["seam_ratio_before"] = seam_roughness(before.motion.joints(), before.seams,
                                                  blend).ratio_mean
    figures["n_seams_10min"] = int(len(res.stitch.seams))
    beam, t_beam = _timed(stage1, feats, graph, emb, config=Stage1Config(search="beam"))
    figures["stage1_seconds_10min_beam"] = t_beam

    # -- BAS on held-out songs -------------------------------------------------------------------
    s1, s1_aligned, rw, gt, s1_beat = [], [], [], [], []
    beat_graph = build_graph(train, beat_embedder(emb.window))
    take_beats = [np.flatnonzero(audio.music_features(it.audio, it.sr)[:, BEAT_COLUMN] > 0.5) / 30.0
                  for it in train]
    aligned_graph = build_graph(train, emb, beats=take_beats, beats_per_clip=4)
    for it in ds.split("test"):
        f = audio.music_features(it.audio, it.sr)
        s1.append(bas_of(stage1(f, graph, emb).motion_mg, f))
        s1_aligned.append(bas_of(stage1(f, aligned_graph, emb).motion_mg, f))
        s1_beat.append(bas_of(stage1(f, beat_graph, beat_embedder(emb.window)).motion_mg, f))
        rw.append(np.mean([bas_of(random_walk_motion(graph, len(f), seed), f)
                           for seed in range(5)]))
        gt.append(bas_of(it.motion, f))
    figures.update(bas_stage1=float(np.mean(s1)), bas_random_walk=float(np.mean(rw)),
                   bas_stage1_beat_aligned=float(np.mean(s1_aligned)),
                   bas_ground_truth=float(np.mean(gt)),
                   bas_stage1_beat_embedder=float(np.mean(s1_beat)),
                   bas_n_songs=len(s1), bas_variant="bailando")
    figures["load_average_at_end"] = list(os.getloadavg())
    path = write_result("graph", figures)
    print({k: (round(v, 4) if isinstance(v, float) else v) for k, v in figures.items()
           if not isinstance(v, dict)})
    print("wrote", path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
