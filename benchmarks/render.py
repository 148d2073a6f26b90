"""Benchmark of mrdlib.render on the CPU: frames per second and the cost of a minute of video.

    python benchmarks/render.py [--quick]

Writes ``benchmarks/results/render.json``:

- ``backend``: the rendering backend found ("egl", "osmesa" or "matplotlib");
- ``fps_320x240``: frames per second of ``render_frames`` at 320x240 for a real AIST++ dance
  (30 fps), FK and camera included, after one warm-up call (the best of 3 runs of 300 frames; the
  machine is shared, so the best run is the least disturbed one);
- ``cpu_ms_per_frame_320x240``: CPU time of the rendering process per frame (all its threads,
  the software rasteriser's included), and ``fps_320x240_one_free_core`` = 1000 / that: the rate
  an otherwise idle core would reach; ``load_average_1min`` (before, after) says how shared the
  machine was while measuring;
- ``fps_320x240_matplotlib``: the same for the matplotlib fallback (in a subprocess: PyOpenGL
  picks its platform once per process), on 60 frames;
- ``video_seconds_per_minute``: wall seconds to render and encode one minute of dance (1,800 frames
  at 30 fps, 320x240) into an MP4 with sound; ``encode_seconds_per_minute``: the encoding part.
"""
from __future__ import annotations

import argparse
import glob
import os
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")   # before torch loads OpenMP (_machine.py)
sys.path.insert(0, ROOT)
sys.path.insert(0, HERE)

from _machine import write_result  # noqa: E402

from mrdlib import render  # noqa: E402
from mrdlib.data import aistpp  # noqa: E402
from mrdlib.motion import Motion  # noqa: E402

FPS = 30


def real_dance(seconds: float) -> Motion:
    """A real AIST++ dance at 30 fps, repeated to ``seconds`` (the longest file is 32 s)."""
    files = (sorted(glob.glob(os.path.join(ROOT, "data_stubs", "aistpp_real", "motions", "*.pkl")))
             or sorted(glob.glob("/work/shared/data/aistpp_real/motions/*.pkl")))
    m = max((aistpp.load_motion(f) for f in files), key=len).resample(FPS)
    n = int(seconds * FPS)
    reps = -(-n // len(m))
    return Motion.concatenate([m] * reps).crop(0, n)


def fps_of_render(motion: Motion, repeats: int) -> tuple:
    """(best wall-clock fps, CPU milliseconds per frame of this process, all its threads)."""
    render.render_frames(motion.crop(0, 10), 320, 240, progress=False)         # warm-up
    best, cpu_ms = 0.0, float("inf")
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        render.render_frames(motion, 320, 240, progress=False)
        best = max(best, len(motion) / (time.perf_counter() - t0))
        cpu_ms = min(cpu_ms, 1000 * (time.process_time() - c0) / len(motion))
    return best, cpu_ms


def fps_matplotlib(frames: int) -> float:
    code = ("import sys, time; sys.path.insert(0, %r); sys.path.insert(0, %r)\n"
            "from render import real_dance; from mrdlib import render\n"
            "m = real_dance(%f); render.render_frames(m.crop(0, 5), 320, 240)\n"
            "t = time.perf_counter(); render.render_frames(m, 320, 240, progress=False)\n"
            "print(len(m) / (time.perf_counter() - t))\n") % (ROOT, HERE, frames / FPS)
    env = dict(os.environ, MRD_RENDER_BACKEND="matplotlib")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         check=True)
    return float(out.stdout.strip().splitlines()[-1])


def minute_of_video(seconds: float) -> tuple:
    """(render + encode seconds, encode seconds) for ``seconds`` of dance with music, scaled to
    60 s."""
    from mrdlib.audio import click_track

    m = real_dance(seconds)
    sr = 22050
    music = click_track(120, seconds + 2.0, sr)             # longer than the dance: trimmed
    t0 = time.perf_counter()
    frames = render.render_frames(m, 320, 240, progress=False)
    t1 = time.perf_counter()
    with tempfile.TemporaryDirectory() as d:
        path = render.write_video(frames, os.path.join(d, "minute.mp4"), FPS, audio=music, sr=sr,
                                  progress=False)
        t2 = time.perf_counter()
        info = render.video_info(path)
    assert info["audio"] and info["video"], info
    scale = 60.0 / seconds
    return (t2 - t0) * scale, (t2 - t1) * scale


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="fewer frames (a smoke run)")
    args = ap.parse_args()
    n, repeats, minute = (60, 1, 6.0) if args.quick else (300, 3, 60.0)
    figures = {"backend": render.backend()}
    load_before = os.getloadavg()[0]
    fps, cpu_ms = fps_of_render(real_dance(n / FPS), repeats)
    figures["fps_320x240"] = round(fps, 1)
    figures["cpu_ms_per_frame_320x240"] = round(cpu_ms, 1)
    figures["fps_320x240_one_free_core"] = round(1000 / cpu_ms, 1)
    figures["fps_320x240_matplotlib"] = round(fps_matplotlib(min(n, 60)), 1)
    total, encode = minute_of_video(minute)
    figures["video_seconds_per_minute"] = round(total, 1)
    figures["encode_seconds_per_minute"] = round(encode, 1)
    figures["load_average_1min"] = [round(load_before, 2), round(os.getloadavg()[0], 2)]
    figures["settings"] = {"frames": n, "repeats": repeats, "video_seconds_measured": minute,
                           "width": 320, "height": 240, "fps": FPS, "quick": args.quick}
    path = write_result("render", figures)
    print(path)
    for k, v in figures.items():
        print(f"  {k}: {v}")


if __name__ == "__main__":
    main()
