"""Benchmark of the whole system: the cached ``mrd demo`` and a 10-minute song through both stages.

    python benchmarks/pipeline.py [--quick]

Writes ``benchmarks/results/pipeline.json``:

- ``generate_seconds_10min_stage1``: wall seconds of ``MotionRAGDiff.generate(wav, stage=1)`` for a
  10-minute synthetic song read from a wav file (decoding, 35-D features, retrieval, stitching);
- ``generate_seconds_10min_stage2``: the same call with ``stage=2`` (stage 1 again, then the
  diffusion refinement of all windows), and ``refine_seconds_10min``, its stage-2 part alone
  (the difference of the two);
- ``realtime_factor_stage2``: seconds of music per second of compute for the full ``stage=2``
  call (above 1 = faster than the music plays);
- ``peak_rss_gb_10min``: peak resident memory (GB = 1e9 bytes) of a fresh process that loads the
  course models (zoo cache), builds the graph and generates the 10-minute song with both stages
  (``getrusage(RUSAGE_CHILDREN).ru_maxrss`` of that child; the song is synthesised by the parent);
  ``peak_rss_target_gb``: 3 (issue 9);
- ``fit_seconds_cached``: ``MotionRAGDiff.fit()`` with the models in the cache (graph building);
  ``warmup_seconds``: librosa's numba compilation and a 10 s generation before the timed calls;
- ``demo_seconds_cached``: wall seconds of ``python -m mrdlib demo --out <tmp>`` in a subprocess
  after the models are cached (the main job: one held-out song, video, exports, held-out table);
  ``demo_models_ready_seconds``: the part of it the demo reports for loading the models and
  building the graph (a large value means a model was retrained: the cache was stale);
- ``torch_threads_worker``: the worker's torch threads (1: the course's shared 2-core machines).

Timings are single runs on a shared machine (``load_average_1min`` before and after says how
shared). ``--quick`` uses a 60 s song instead of 10 minutes and skips the demo (a smoke run).
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path.insert(0, ROOT)
sys.path.insert(0, HERE)

from _machine import write_result  # noqa: E402

SONG_STYLE, SONG_SEED = "JS", 9001
GB = 1e9
PEAK_RSS_TARGET_GB = 3.0


def maxrss_gb(ru_maxrss: int, platform: str = sys.platform) -> float:
    """``ru_maxrss`` in GB (1e9 bytes): Linux reports kilobytes, macOS bytes."""
    return ru_maxrss / GB if platform == "darwin" else ru_maxrss * 1024 / GB


def write_song(path: str, seconds: float, style: str = SONG_STYLE, seed: int = SONG_SEED) -> str:
    """Synthesise a song of the course's world (``mrdlib.data.synth.make_song``) as a wav file."""
    from mrdlib.data.synth import make_song, write_wav
    song = make_song(style, seconds, seed)
    write_wav(path, song.audio, song.sr)
    return path


def worker(wav: str, out_json: str) -> None:
    """In a fresh process: fit (cached models), generate ``wav`` with stage 1, then stage 2."""
    import torch
    torch.set_num_threads(1)
    from mrdlib.course.pipeline import MotionRAGDiff
    t0 = time.perf_counter()
    pipe = MotionRAGDiff.fit(progress=False)
    t1 = time.perf_counter()
    from mrdlib import audio
    audio.warmup()                    # librosa's numba code compiles once per process: not timed
    y = audio.load_audio(wav, audio.FEATURE_SR)[: 10 * audio.FEATURE_SR]
    pipe.generate(y, audio.FEATURE_SR, stage=2, seed=0, progress=False)    # warm-up, 10 s
    t1b = time.perf_counter()
    g1 = pipe.generate(wav, stage=1)
    t2 = time.perf_counter()
    g2 = pipe.generate(wav, stage=2, seed=0, progress=False)
    t3 = time.perf_counter()
    figures = {"fit_seconds_cached": t1 - t0, "warmup": t1b - t1, "stage1": t2 - t1b,
               "stage2": t3 - t2, "music_seconds": g2.duration, "frames": len(g2.motion),
               "frames_stage1": len(g1.motion),
               "ru_maxrss_self": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss,
               "torch_threads": torch.get_num_threads()}
    with open(out_json, "w") as fh:
        json.dump(figures, fh)


def run_worker(wav: str, work: str) -> tuple[dict, float]:
    """(the worker's figures, the child's peak RSS in GB from RUSAGE_CHILDREN)."""
    out = os.path.join(work, "worker.json")
    before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    subprocess.run([sys.executable, os.path.abspath(__file__), "--worker", wav, out], check=True,
                   cwd=ROOT)
    after = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    if after <= before:      # an earlier child was bigger: fall back to the worker's own report
        after = None
    with open(out) as fh:
        figs = json.load(fh)
    return figs, maxrss_gb(after if after is not None else figs["ru_maxrss_self"])


def demo_seconds(work: str) -> tuple[float, float | None]:
    """(wall seconds of ``mrd demo --out DIR``, the seconds it says its models took to be ready)."""
    import re
    out = os.path.join(work, "demo")
    env = dict(os.environ, MRD_PROGRESS="0")
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "mrdlib", "demo", "--out", out], check=True,
                          cwd=ROOT, env=env, stdout=subprocess.PIPE, text=True)
    wall = time.perf_counter() - t0
    ready = re.search(r"models ready \((\d+) s\)", proc.stdout)
    return wall, float(ready[1]) if ready else None


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--quick", action="store_true", help="a 60 s song, no demo (smoke run)")
    p.add_argument("--worker", nargs=2, metavar=("WAV", "OUT_JSON"), help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.worker:
        worker(*args.worker)
        return 0
    seconds = 60.0 if args.quick else 600.0
    load_before = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="mrd-bench-pipeline-") as work:
        wav = write_song(os.path.join(work, "song.wav"), seconds)
        figs, peak_gb = run_worker(wav, work)
        demo, ready = (None, None) if args.quick else demo_seconds(work)
    key = "10min" if not args.quick else "60s_quick"
    figures = {
        "song": {"style": SONG_STYLE, "seed": SONG_SEED, "seconds": figs["music_seconds"],
                 "frames": figs["frames"]},
        f"generate_seconds_{key}_stage1": round(figs["stage1"], 2),
        f"generate_seconds_{key}_stage2": round(figs["stage2"], 2),
        f"refine_seconds_{key}": round(figs["stage2"] - figs["stage1"], 2),
        "realtime_factor_stage2": round(figs["music_seconds"] / figs["stage2"], 2),
        f"peak_rss_gb_{key}": round(peak_gb, 3),
        "peak_rss_target_gb": PEAK_RSS_TARGET_GB,
        "fit_seconds_cached": round(figs["fit_seconds_cached"], 2),
        "warmup_seconds": round(figs["warmup"], 2),
        "demo_seconds_cached": None if demo is None else round(demo, 1),
        "demo_models_ready_seconds": ready,
        "torch_threads_worker": figs["torch_threads"],
        "load_average_1min": [round(load_before, 2), round(os.getloadavg()[0], 2)],
    }
    if args.quick:
        print(json.dumps(figures, indent=2))
        return 0
    print(json.dumps(figures, indent=2))
    print("wrote", write_result("pipeline", figures))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
