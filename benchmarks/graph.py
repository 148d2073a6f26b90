"""Motion graph and stage 1: build speed, pruning, long-song retrieval, seams, beat alignment, and
the graph at dataset scale.

    python benchmarks/graph.py                 -> benchmarks/results/graph.json   (~6-10 min)
    python benchmarks/graph.py --scale-only    the ``scale`` section only, merged into graph.json
    python benchmarks/graph.py --quick         smoke test (< 1 min): small sizes, nothing written

Figures (all measured here, on this machine):

- ``scale``: for N = 1,000, 5,000, 10,000, 20,000 clips, each size in a **fresh process**
  (``--scale-worker``; one BLAS/OpenMP thread), rows ``capped`` (``GraphConfig(max_successors=
  SCALE_CAP)``) and ``uncapped`` (``max_successors=None``, today's default; only up to
  ``UNCAPPED_MAX_N`` clips, stage 1 up to ``UNCAPPED_STAGE1_MAX_N``: beyond, it needs GBs and
  minutes). Clips: the synthetic world's 48 takes of 24 s and their mirror images, 1 s clips cut
  every ``stride`` frames (30, 10, 5, 3: the largest divisor of 30 that gives N clips, so
  natural successors exist), the first N of them. Per row: ``build_s`` (bank features +
  Algorithm 1 + pruning, wall) and ``build_cpu_s``, ``edges_s`` / ``edges_cpu_s`` (Algorithm 1
  alone), ``prune_s``; ``build_peak_mb``
  (the process's VmHWM, reset when the takes are ready, read after pruning: the whole process,
  interpreter and takes included) and ``inputs_rss_mb`` (its RSS at the reset); ``n_edges``,
  ``max_out_degree``, ``kept_fraction``; ``stage1_cpu_s`` / ``stage1_s`` (CPU / wall seconds of
  ``stage1`` on a 10-minute synthetic song's features, 600 windows: Viterbi, top-4 candidates,
  stitching; with ``random_embedder`` embeddings, embedding excluded) and ``stage1_beam_cpu_s``
  (TANGO's beam search, the paper profile), ``stage1_peak_mb``. Baselines, timed in the same
  process on the same bank: ``pair_loop_s`` / ``pair_loop_cpu_s`` = a plain double loop over
  pairs (per pair: the (24, 3) distances with numpy, the two counts; thresholds precomputed),
  timed on ``pair_rows`` random source clips (~``PAIR_BUDGET`` pairs) against all N targets;
  ``rowwise_s`` / ``rowwise_cpu_s`` = the row-wise numpy a user would write (one source clip
  against all N targets per step, float64), timed on ``rowwise_rows`` source clips
  (~``ROWWISE_BUDGET`` pairs); both extrapolated linearly in the number of source rows to all N
  rows (their cost per row is measured at the real N, so only the row count is extrapolated).
  ``speedup_vs_pair_loop`` and ``speedup_vs_rowwise`` divide those CPU seconds by
  ``edges_cpu_s`` (the machine is shared: CPU seconds swing less with its load than wall
  seconds); ``baselines_agree``: both baselines give the uncapped graph's synthetic edges on the
  rows they ran (checked on the uncapped rows).

- ``build_seconds_5000_clips``: bank features + Algorithm 1 + pruning for 5000 clips of 1 s
  (synthetic world, mirrored takes, windows every 10 frames so 5000 clips fit); embedding excluded.
  Wall time, best of ``BUILD_REPEATS`` (all runs and their CPU times are listed too: the machine
  is shared, see ``load_average_at_start``); the last run's bank/edges/prune split is given.
- ``speedup_vs_pair_loop``: the literal per-pair loop of Algorithm 1 (``pair_loop_edges``) timed
  on ``PAIR_LOOP_ROWS`` source clips against all 5000 targets, extrapolated linearly to all rows
  (its cost per pair does not depend on the pair), divided by the vectorised edge time. That
  loop is the teaching reference (it recomputes the thresholds for every pair), about 4.5 times
  slower than a plain loop: ``scale`` gives the honest ratios against a plain loop and against
  row-wise numpy.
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
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")   # before torch loads OpenMP (_machine.py)
sys.path.insert(0, os.path.dirname(HERE))
sys.path.insert(0, HERE)

import memory  # noqa: E402  (peak RSS readers, shared with the memory benchmark)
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


# ---- the graph at dataset scale (fresh process per size) ----------------------------------------

SCALE_SIZES = (1000, 5000, 10000, 20000)
SCALE_CAP = 32                   # GraphConfig.max_successors of the capped rows
UNCAPPED_MAX_N = 10000           # uncapped rows beyond this need several GB
UNCAPPED_STAGE1_MAX_N = 5000     # uncapped stage 1 beyond this takes minutes
PAIR_BUDGET = 200_000            # pairs the plain loop is timed on (per size)
ROWWISE_BUDGET = 2_000_000       # pairs the row-wise baseline is timed on
STRIDES = (30, 15, 10, 6, 5, 3, 2, 1)   # divisors of the 30-frame clip: natural successors exist
QUICK_SIZES = (500, 1500)


def scale_takes():
    """The synthetic world's takes and their mirror images (96 takes of 24 s at 30 fps)."""
    from mrdlib.data import synth
    ds = synth.make_dataset(24, 24.0, 0)
    motions = [it.motion for it in ds]
    return motions + [m.mirror() for m in motions]


def scale_bank(takes, n: int):
    """The first ``n`` 1 s clips cut every ``stride`` frames, stride the largest of ``STRIDES``
    that gives ``n`` clips. -> (bank, stride)."""
    from mrdlib.graph import ClipBank
    stride = next((s for s in STRIDES if sum((len(t) - 30) // s + 1 for t in takes) >= n), 1)
    bank = ClipBank.from_motions(takes, clip_len=30, stride=stride)
    return bank.subset(np.arange(min(n, len(bank)))), stride


def _baseline_inputs(bank, config):
    from mrdlib.graph import thresholds
    assert config.count_rule == "separate" and config.threshold_reading == "last_frame"
    t_p, t_v = thresholds(bank, config)
    return (bank.tail_pos[:, -1].astype(np.float64), bank.tail_vel[:, -1].astype(np.float64),
            bank.head_pos.astype(np.float64), bank.head_vel.astype(np.float64), t_p, t_v)


def plain_pair_loop(bank, config, rows) -> list:
    """Algorithm 1 as a plain double loop over pairs (what a first implementation does, with
    the thresholds computed once per clip): per pair, the (24, 3) distances and the two counts.
    Returns the synthetic edges (i, j, cost) out of ``rows``."""
    from mrdlib.graph.edges import COST_RATIO_CAP
    last_p, last_v, head_p, head_v, t_p, t_v = _baseline_inputs(bank, config)
    take, start, stop = bank.take.tolist(), bank.start.tolist(), bank.stop.tolist()
    T = config.min_joints
    out = []
    for i in rows:
        for j in range(len(bank)):
            if take[i] == take[j] and start[j] < stop[i] and start[i] < stop[j]:
                continue                                 # same take, overlapping (self too)
            s_p = np.linalg.norm(last_p[i] - head_p[j], axis=-1)          # (24,)
            s_v = np.linalg.norm(last_v[i] - head_v[j], axis=-1)
            if (s_p < t_p[i]).sum() >= T and (s_v < t_v[i]).sum() >= T:
                cost = (np.minimum(s_p / t_p[i], COST_RATIO_CAP)
                        + np.minimum(s_v / t_v[i], COST_RATIO_CAP)).mean() / 2
                out.append((int(i), j, float(cost)))
    return out


def rowwise_numpy(bank, config, rows) -> list:
    """Algorithm 1 row by row with numpy: one source clip against all N targets per step."""
    from mrdlib.graph.edges import COST_RATIO_CAP
    last_p, last_v, head_p, head_v, t_p, t_v = _baseline_inputs(bank, config)
    T = config.min_joints
    out = []
    for i in rows:
        s_p = np.linalg.norm(last_p[i] - head_p, axis=-1)               # (N, 24)
        s_v = np.linalg.norm(last_v[i] - head_v, axis=-1)
        ok = ((s_p < t_p[i]).sum(axis=1) >= T) & ((s_v < t_v[i]).sum(axis=1) >= T)
        ok &= ~((bank.take == bank.take[i]) & (bank.start < bank.stop[i])
                & (bank.start[i] < bank.stop))
        js = np.flatnonzero(ok)
        cost = (np.minimum(s_p[js] / t_p[i], COST_RATIO_CAP)
                + np.minimum(s_v[js] / t_v[i], COST_RATIO_CAP)).mean(axis=1) / 2
        out.extend(zip([int(i)] * len(js), js.tolist(), cost.tolist()))
    return out


def scale_worker(n: int, cap, song_path: str, out_path: str, quick: bool) -> None:
    """One size in this fresh process: build, peak memory, stage 1, baselines -> json."""
    import json

    from mrdlib.graph import GraphConfig, MotionGraph, build_edges
    from mrdlib.graph.stage1 import Stage1Config, random_embedder, stage1
    config = GraphConfig(max_successors=cap)
    takes = scale_takes()
    row = {"n_clips": n, "max_successors": cap}
    row["inputs_rss_mb"] = memory._status_kb("VmRSS") / 1024
    row["peak_reset"] = memory._reset_peak()
    w0, c0 = time.perf_counter(), time.process_time()
    bank, row["stride"] = scale_bank(takes, n)
    row["bank_s"] = time.perf_counter() - w0
    c1 = time.process_time()
    edges, row["edges_s"] = _timed(build_edges, bank, config)
    row["edges_cpu_s"] = time.process_time() - c1
    graph = MotionGraph(bank, np.arange(len(bank)), edges, config)
    pruned, row["prune_s"] = _timed(graph.prune)
    row["build_s"] = time.perf_counter() - w0
    row["build_cpu_s"] = time.process_time() - c0
    row["build_peak_mb"] = memory._status_kb("VmHWM") / 1024
    row["n_clips"] = len(bank)
    row["n_edges"] = len(edges)
    deg = np.bincount(edges.src[~edges.natural], minlength=len(bank))
    row["max_out_degree"] = int(deg.max())
    row["mean_synthetic_out_degree"] = float(deg.mean())
    row["kept_fraction"] = pruned.kept_fraction
    row["n_edges_pruned"] = len(pruned.edges)
    del graph
    # -- stage 1 on a 10-minute song (skipped where the uncapped graph would take minutes) --
    if cap is not None or n <= UNCAPPED_STAGE1_MAX_N or quick:
        emb = random_embedder(30, 16)
        g = pruned.with_embeddings(emb.motion(bank.clip_vectors()))
        feats = np.load(song_path)
        memory._reset_peak()
        for name, cfg in (("stage1", Stage1Config()), ("stage1_beam", Stage1Config.paper())):
            w, c = time.perf_counter(), time.process_time()
            res = stage1(feats, g, emb, config=cfg)
            row[f"{name}_s"] = time.perf_counter() - w
            row[f"{name}_cpu_s"] = time.process_time() - c
        row["stage1_windows"] = len(res.path)
        row["stage1_frames"] = len(res.motion_mg)
        row["stage1_peak_mb"] = memory._status_kb("VmHWM") / 1024
    # -- the two baselines on a subsample of source rows, in this same process --
    pair_rows = 2 if quick else max(2, min(200, PAIR_BUDGET // n))     # ~200,000 pairs
    row_rows = 20 if quick else max(50, min(400, ROWWISE_BUDGET // n))  # ~2,000,000 pairs
    rng = np.random.default_rng(0)
    rows_p = np.sort(rng.choice(len(bank), pair_rows, replace=False))
    rows_r = np.sort(rng.choice(len(bank), row_rows, replace=False))
    c = time.process_time()
    loop, t_loop = _timed(plain_pair_loop, bank, config, rows_p)
    c_loop, c = time.process_time() - c, time.process_time()
    roww, t_row = _timed(rowwise_numpy, bank, config, rows_r)
    c_row = time.process_time() - c
    scale = len(bank) / pair_rows, len(bank) / row_rows
    row.update(pair_rows=pair_rows, pair_loop_s_measured=t_loop, pair_loop_s=t_loop * scale[0],
               pair_loop_cpu_s=c_loop * scale[0], rowwise_rows=row_rows,
               rowwise_s_measured=t_row, rowwise_s=t_row * scale[1],
               rowwise_cpu_s=c_row * scale[1])
    # ratios of CPU seconds: the machine is shared, wall times swing with its load
    row["speedup_vs_pair_loop"] = row["pair_loop_cpu_s"] / row["edges_cpu_s"]
    row["speedup_vs_rowwise"] = row["rowwise_cpu_s"] / row["edges_cpu_s"]
    if cap is None:                  # the baselines find exactly the uncapped synthetic edges
        syn = edges.subset(~edges.natural)
        succ = bank.natural_successor()
        agree = True
        for found, rows in ((loop, rows_p), (roww, rows_r)):
            m = np.isin(syn.src, rows)
            want = set(zip(syn.src[m].tolist(), syn.dst[m].tolist()))
            got = {(a, b) for a, b, _ in found if succ[a] != b}
            agree &= want == got
        row["baselines_agree"] = bool(agree)
    with open(out_path, "w") as f:
        json.dump(row, f)


def song_features(seconds: float, path: str) -> str:
    """Music features of a synthetic song of ``seconds`` (computed once, saved as .npy)."""
    from mrdlib import audio
    from mrdlib.data import synth
    song = synth.make_song("HO", seconds, 7, sr=22050)
    np.save(path, audio.music_features(song.audio, song.sr).astype(np.float32))
    return path


def bench_scale(quick: bool = False) -> dict:
    """The ``scale`` section: one fresh process per (size, cap); see the module doc."""
    import json
    import subprocess
    import tempfile
    sizes = QUICK_SIZES if quick else SCALE_SIZES
    seconds = 60.0 if quick else LONG_SONG_S
    env = {**os.environ, "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1",
           "MKL_NUM_THREADS": "1"}
    rows = {"capped": [], "uncapped": []}
    with tempfile.TemporaryDirectory() as tmp:
        song = song_features(seconds, os.path.join(tmp, "song.npy"))
        for n in sizes:
            for kind, cap in (("capped", SCALE_CAP), ("uncapped", None)):
                if cap is None and n > UNCAPPED_MAX_N:
                    continue
                out = os.path.join(tmp, f"{kind}_{n}.json")
                t = time.perf_counter()
                subprocess.run([sys.executable, os.path.abspath(__file__), "--scale-worker",
                                str(n), str(cap), song, out] + (["--quick"] if quick else []),
                               check=True, env=env)
                with open(out) as f:
                    r = json.load(f)
                rows[kind].append(r)
                print(f"scale {kind:>8} N={r['n_clips']:>6}: build {r['build_s']:.2f} s, peak "
                      f"{r['build_peak_mb']:.0f} MB, edges {r['n_edges']}, stage 1 "
                      f"{r.get('stage1_cpu_s', float('nan')):.2f} CPU-s (beam "
                      f"{r.get('stage1_beam_cpu_s', float('nan')):.2f}), "
                      f"x{r['speedup_vs_pair_loop']:.0f} vs plain loop, "
                      f"x{r['speedup_vs_rowwise']:.1f} vs row-wise "
                      f"({time.perf_counter() - t:.0f} s)", flush=True)
    return {"scale": {"capped": rows["capped"], "uncapped": rows["uncapped"],
                      "cap": SCALE_CAP, "song_seconds": seconds,
                      "threads": "OMP/OpenBLAS/MKL_NUM_THREADS=1 in the workers",
                      "bank": "synthetic world, 48 takes of 24 s + mirrors, 1 s clips cut every "
                              "`stride` frames, first N clips"}}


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


def main(argv=None) -> int:
    import argparse
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="smoke test: small sizes, no file")
    ap.add_argument("--scale-only", action="store_true",
                    help="only the scale section, merged into the existing graph.json")
    ap.add_argument("--scale-worker", nargs=4, metavar=("N", "CAP", "SONG", "OUT"),
                    help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.scale_worker:
        n, cap, song, out = args.scale_worker
        scale_worker(int(n), None if cap == "None" else int(cap), song, out, args.quick)
        return 0
    if args.quick:
        figures = bench_scale(quick=True)
        print("quick run: nothing written")
        return 0
    if args.scale_only:
        import json
        path = os.path.join(HERE, "results", "graph.json")
        old = json.load(open(path)) if os.path.exists(path) else {}
        old.pop("machine", None)
        old.update(bench_scale())
        print("wrote", write_result("graph", old))
        return 0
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
    figures.update(bench_scale())
    figures["load_average_at_end"] = list(os.getloadavg())
    path = write_result("graph", figures)
    print({k: (round(v, 4) if isinstance(v, float) else v) for k, v in figures.items()
           if not isinstance(v, dict)})
    print("wrote", path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
