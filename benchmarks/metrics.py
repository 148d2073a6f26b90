"""Benchmark of mrdlib.metrics at the AIST++ protocol's size.

    python benchmarks/metrics.py [--quick]

Writes ``benchmarks/results/metrics.json``:

- ``seconds_protocol_aistpp``: features and scores (FID_k, FID_g, Div_k, Div_g, BAS, PFC) for 40
  generated sequences of 1,200 frames against a pool of 1,320 sequences of about 1,000 frames
  (Bailando's AIST++ set sizes), synthetic random-walk joints, cold feature cache, 2 threads;
- ``seconds_protocol_aistpp_1_thread`` (and its CPU seconds): the same on one thread;
- ``seconds_protocol_aistpp_warm_pool``: a new generated set once the pool is cached;
- the machine is shared, so wall times depend on the neighbours: ``load_average_1min`` says how
  busy it was, and the CPU seconds of the one-thread run are the steadier figure;
- ``speedup_vs_frame_loop``: kinetic + geometric features per sequence, the straightforward
  per-frame reference (tests/test_metrics_reference.py) against the library, on a subset measured in
  the same run (CPU seconds).
"""
from __future__ import annotations

import argparse
import importlib.util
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

from mrdlib import metrics  # noqa: E402
from mrdlib.skeleton import SMPL24  # noqa: E402

N_GENERATED, GEN_FRAMES = 40, 1200
N_POOL, POOL_FRAMES = 1320, 1000
FPS = 60


def random_walk(n_frames: int, rng: np.random.Generator) -> np.ndarray:
    """(T, 24, 3) float64: the rest pose at 1 m height, a drifting root and jittering joints."""
    root = np.cumsum(rng.normal(0, 0.004, (n_frames, 1, 3)), axis=0)
    joints = np.cumsum(rng.normal(0, 0.002, (n_frames, 24, 3)), axis=0) * 0.2
    return SMPL24.rest_joints()[None] + np.array([0, 1.0, 0]) + root + joints


def make_sets(seed: int, n_pool: int, n_gen: int):
    rng = np.random.default_rng(seed)
    pool = [random_walk(int(rng.integers(800, 1201)), rng) for _ in range(n_pool)]
    gen = [random_walk(GEN_FRAMES, rng) for _ in range(n_gen)]
    beats = [np.arange(rng.uniform(0, 0.5), GEN_FRAMES / FPS, 60 / 110) for _ in range(n_gen)]
    return pool, gen, beats


def protocol_run(pool, gen, beats, cache, n_jobs) -> tuple[float, float]:
    """(wall seconds, CPU seconds of this process) for the whole protocol evaluation."""
    t0, c0 = time.perf_counter(), time.process_time()
    q = metrics.quality_metrics(gen, pool, fps=FPS, max_frames=GEN_FRAMES, cache=cache,
                                n_jobs=n_jobs)
    q["BAS"] = metrics.mean_beat_align_score(gen, beats, FPS)
    q["PFC"] = float(np.mean([metrics.pfc(P, FPS) for P in gen]))
    assert all(np.isfinite(list(q.values())))
    return time.perf_counter() - t0, time.process_time() - c0


def load_reference():
    path = os.path.join(ROOT, "tests", "test_metrics_reference.py")
    spec = importlib.util.spec_from_file_location("metrics_reference", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def frame_loop_speedup(n_seqs: int, n_frames: int, seed: int = 1) -> dict:
    ref = load_reference()
    rng = np.random.default_rng(seed)
    seqs = [random_walk(n_frames, rng) for _ in range(n_seqs)]
    # CPU time of this process: on a shared machine it is the fairer clock for a ratio
    t0 = time.process_time()
    slow = [np.concatenate([ref.ref_kinetic(P), ref.ref_geometric(P)]) for P in seqs]
    t_loop = (time.process_time() - t0) / n_seqs
    reps = 20
    t0 = time.process_time()
    for _ in range(reps):
        fast = [np.concatenate([metrics.kinetic_features(P), metrics.geometric_features(P)])
                for P in seqs]
    t_vec = (time.process_time() - t0) / (reps * n_seqs)
    np.testing.assert_allclose(np.stack(fast), np.stack(slow), rtol=1e-6)
    return {"seconds_per_sequence_frame_loop": t_loop, "seconds_per_sequence_vectorised": t_vec,
            "speedup_vs_frame_loop": t_loop / t_vec, "subset": f"{n_seqs} x {n_frames} frames"}


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a tenth of the sizes (smoke test)")
    args = parser.parse_args(argv)
    scale = 10 if args.quick else 1
    pool, gen, beats = make_sets(0, N_POOL // scale, N_GENERATED)
    serial, serial_cpu = protocol_run(pool, gen, beats, metrics.FeatureCache(), n_jobs=1)
    cache = metrics.FeatureCache()
    cold, cold_cpu = protocol_run(pool, gen, beats, cache, n_jobs=2)
    _, gen2, beats2 = make_sets(1, 0, N_GENERATED)
    warm, warm_cpu = protocol_run(pool, gen2, beats2, cache, n_jobs=2)
    figures = {
        "seconds_protocol_aistpp": cold,
        "seconds_protocol_aistpp_1_thread": serial,
        "cpu_seconds_protocol_aistpp_1_thread": serial_cpu,
        "seconds_protocol_aistpp_warm_pool": warm,
        "n_jobs": 2,
        "load_average_1min": os.getloadavg()[0],
        "sizes": {"generated": f"{N_GENERATED} x {GEN_FRAMES} frames",
                  "pool": f"{len(pool)} x {int(np.mean([len(P) for P in pool]))} frames (mean)",
                  "fps": FPS, "protocol": "bailando"},
        **frame_loop_speedup(n_seqs=2, n_frames=POOL_FRAMES // scale),
    }
    if args.quick:
        figures["note"] = "--quick: a tenth of the pool; not the protocol size"
    path = write_result("metrics", figures)
    print(f"wrote {path}")
    for k in ("seconds_protocol_aistpp", "seconds_protocol_aistpp_1_thread",
              "cpu_seconds_protocol_aistpp_1_thread", "seconds_protocol_aistpp_warm_pool",
              "speedup_vs_frame_loop"):
        print(f"{k}: {figures[k]:.2f}")
    return figures


if __name__ == "__main__":
    main()
