"""Benchmark of the memory of a video: peak RSS of rendering + encoding a side-by-side MP4 (two
dances, "stage 1 | stage 2", with the music) against the length of the song.

    python benchmarks/memory.py [--quick] [--minutes 1 5 10 30] [--size 160x120]
    python benchmarks/memory.py --render-command [--minutes 3] [--size 1280x720]

Every measurement runs in a fresh Python process, which builds its inputs (two real AIST++ takes
looped to the length, 30 fps, and a click track at 22,050 Hz as the music, float32 mono), renders
one frame of the same look (so the GL context exists), resets its peak RSS (``/proc/self/
clear_refs``), then renders and encodes, and reads its peak (``VmHWM``). ffmpeg runs as its own
process: its peak VmHWM is polled from ``/proc/PID/status`` while it runs (``getrusage(
RUSAGE_CHILDREN)`` would report the forking Python process's size instead).

Writes ``benchmarks/results/memory.json``:

- ``peak_rss_mb_by_minutes``: the streaming path (``write_video(iter_panels(...))``), peak RSS of
  the Python process while rendering and encoding plus the peak of ffmpeg (an upper bound of the
  two together), MiB, by minutes of music; ``rss_mb_per_extra_minute``: its least-squares slope
  (it must stay under 10), and ``slope_parts_mb_per_extra_minute``: of the inputs (the caller's
  dances and music), of what rendering and encoding add in Python, of ffmpeg (the MP4's index);
  ``python_peak_rss_mb_by_minutes``, ``ffmpeg_peak_rss_mb_by_minutes``:
  the two parts; ``inputs_rss_mb_by_minutes``: the RSS before rendering (the dances and the
  music, which the caller holds anyway);
- ``array_path``: the same for the old way, ``render_panels`` then ``write_video(frames)``, which
  holds every frame (only 1 minute: it grows by ``frames_mb_per_second`` a second of music,
  ``frames_mb_per_second_demo_size`` at the demo's 320 x 240 panels);
- ``render_size``: the pixels of one panel; the demo renders 320 x 240, but the rate is measured
  first (``rate_probe``) and where 30 minutes at 320 x 240 would take more than ``--budget-s``
  seconds every length is rendered at 160 x 120 (the memory that grows with the length does not
  depend on the size); 30 minutes is measured only when it fits that budget at the size used,
  else it is listed in ``skipped`` with its estimated time;
- ``frames_per_second``: side-by-side frames rendered and encoded per second, by length;
- ``machine``, ``load_average_1min`` (before, after): the machine is shared.
"""
from __future__ import annotations

import argparse
import glob
import json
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

FPS = 30
SR = 22050
DEMO_SIZE = (320, 240)
SMALL_SIZE = (160, 120)
TITLES = ["stage 1", "stage 2"]


# ---- the measuring process ---------------------------------------------------------------------

def _status_kb(field: str) -> int:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith(field + ":"):
                return int(line.split()[1])
    raise RuntimeError(f"/proc/self/status has no {field}")


def _reset_peak() -> bool:
    """Reset VmHWM to the current RSS (Linux >= 4.0); False where not allowed."""
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
        return True
    except OSError:
        return False


class _FfmpegPeaks:
    """Watch every process this one starts (ffmpeg) and keep the peak RSS (VmHWM,
    polled every 20 ms) of each: ``getrusage(RUSAGE_CHILDREN)`` would count the size of this
    Python process too (a child is forked from it before it runs ffmpeg)."""

    def __init__(self):
        import subprocess as sp
        import threading

        self.peaks_kb = []
        peaks = self.peaks_kb
        original = sp.Popen

        class Watched(original):
            def __init__(self, *a, **k):
                super().__init__(*a, **k)
                slot = len(peaks)
                peaks.append(0)

                def poll(pid=self.pid):
                    path = f"/proc/{pid}/status"
                    while True:
                        try:
                            with open(path) as f:
                                text = f.read()
                        except OSError:
                            return
                        if "State:\tZ" in text:
                            return
                        for line in text.splitlines():
                            if line.startswith("VmHWM:"):
                                peaks[slot] = max(peaks[slot], int(line.split()[1]))
                        time.sleep(0.02)

                threading.Thread(target=poll, daemon=True).start()

        sp.Popen = Watched          # subprocess.run goes through it too


def dances(seconds: float) -> list:
    """Two real AIST++ takes at 30 fps, each looped to ``seconds`` (the takes are ~10 s)."""
    from mrdlib.data import aistpp
    from mrdlib.motion import Motion

    files = (sorted(glob.glob(os.path.join(ROOT, "data_stubs", "aistpp_real", "motions", "*.pkl")))
             or sorted(glob.glob("/work/shared/data/aistpp_real/motions/*.pkl")))
    takes = [aistpp.load_motion(f).resample(FPS) for f in files[:2]]
    takes = (takes * 2)[:2]
    n = max(1, int(round(seconds * FPS)))
    return [Motion.concatenate([m] * -(-n // len(m))).crop(0, n) for m in takes]


def _frame_count(path: str) -> int:
    """Video frames in ``path`` (ffmpeg copies the stream to nowhere and counts)."""
    import re

    from mrdlib import render
    err = subprocess.run([render.ffmpeg_exe(), "-hide_banner", "-i", path, "-map", "0:v:0",
                          "-c", "copy", "-f", "null", "-"], capture_output=True, text=True).stderr
    found = re.findall(r"frame=\s*(\d+)", err)
    return int(found[-1]) if found else -1


def measure(kind: str, seconds: float, width: int, height: int) -> dict:
    """Render and encode ``seconds`` of a side-by-side video in this process ("stream" or
    "array"); the figures of it."""
    import numpy as np

    from mrdlib import render
    from mrdlib.audio import click_track

    a, b = dances(seconds)
    music = click_track(120, seconds + 1.0, SR)          # longer than the dance: trimmed
    render.render_panels([a.crop(0, 1), b.crop(0, 1)], TITLES, width, height, progress=False)
    watch = _FfmpegPeaks()
    inputs_kb = _status_kb("VmRSS")
    reset = _reset_peak()
    with tempfile.TemporaryDirectory(prefix="mrd-memory-") as work:
        out = os.path.join(work, "dance.mp4")
        t0 = time.perf_counter()
        if kind == "stream":
            frames = render.iter_panels([a, b], TITLES, width, height, progress=False)
        else:
            frames = render.render_panels([a, b], TITLES, width, height, progress=False)
        render.write_video(frames, out, FPS, audio=music, sr=SR, progress=False)
        wall = time.perf_counter() - t0
        peak_kb = _status_kb("VmHWM")
        time.sleep(0.1)
        ffmpeg_kb = max(watch.peaks_kb, default=0)
        del frames
        info = render.video_info(out)
        n_video = _frame_count(out)
        size = os.path.getsize(out)
    n = len(a)
    assert info["video"] == "h264" and info["audio"] == "aac", info
    assert n_video == n, (n_video, n)
    return {"kind": kind, "minutes": seconds / 60, "frames": n, "video_frames": n_video,
            "width": 2 * width, "height": height, "wall_s": round(wall, 2),
            "frames_per_second": round(n / wall, 1), "peak_reset": reset,
            "inputs_rss_mb": round(inputs_kb / 1024, 1),
            "python_peak_rss_mb": round(peak_kb / 1024, 1),
            "ffmpeg_peak_rss_mb": round(ffmpeg_kb / 1024, 1),
            "mp4_mb": round(size / 2**20, 2), "duration_s": info["duration_s"],
            "numpy": np.__version__}


def measure_render_command(seconds: float, width: int, height: int) -> dict:
    """``mrd render`` (the command, in this process) of a FineDance motion of ``seconds``
    (``data_stubs/finedance`` takes looped, saved as a (T, 315) npy at 30 fps) with a click track
    as ``--music``, at ``width`` x ``height``: this process's peak RSS from its start (imports
    included, no reset) and ffmpeg's."""
    import numpy as np

    from mrdlib.audio import click_track
    from mrdlib.cli import main as mrd
    from mrdlib.data.synth import write_wav

    takes = [np.load(f) for f in
             sorted(glob.glob(os.path.join(ROOT, "data_stubs", "finedance", "motion", "*.npy")))]
    n = int(round(seconds * FPS))
    rows = np.concatenate(takes * -(-n // sum(len(t) for t in takes)))[:n]
    with tempfile.TemporaryDirectory(prefix="mrd-memory-") as work:
        motion, music = os.path.join(work, "long.npy"), os.path.join(work, "music.wav")
        np.save(motion, rows.astype(np.float32))
        write_wav(music, click_track(120, seconds + 1.0, SR), SR)
        del rows, takes
        out = os.path.join(work, "dance.mp4")
        watch = _FfmpegPeaks()
        t0 = time.perf_counter()
        rc = mrd(["render", motion, "--out", out, "--music", music, "--width", str(width),
                  "--height", str(height)])
        wall = time.perf_counter() - t0
        peak_kb = _status_kb("VmHWM")
        time.sleep(0.1)
        ffmpeg_kb = max(watch.peaks_kb, default=0)
        from mrdlib import render
        info = render.video_info(out)
        n_video = _frame_count(out)
    assert rc == 0 and n_video == n, (rc, n_video, n)
    return {"kind": "mrd render", "minutes": seconds / 60, "frames": n, "width": width,
            "height": height, "wall_s": round(wall, 1),
            "frames_per_second": round(n / wall, 1),
            "python_peak_rss_mb": round(peak_kb / 1024, 1),
            "ffmpeg_peak_rss_mb": round(ffmpeg_kb / 1024, 1),
            "peak_rss_mb": round((peak_kb + ffmpeg_kb) / 1024, 1),
            "array_of_every_frame_gib": round(n * width * height * 3 / 2**30, 1),
            "video": info["video"], "audio": info["audio"], "backend": render.backend()}


def render_command_main(minutes: float, size: tuple, timeout: float) -> dict:
    """Measure ``mrd render`` in a fresh process and add it to ``results/memory.json`` under
    ``render_command`` (the other figures are kept)."""
    from _machine import machine_info

    from mrdlib.io_utils import atomic_write_text
    cmd = [sys.executable, os.path.abspath(__file__), "--child-render", str(minutes),
           f"{size[0]}x{size[1]}"]
    env = dict(os.environ, MRD_PROGRESS="0")
    out = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, env=env, timeout=timeout)
    if out.returncode != 0:
        raise RuntimeError(f"mrd render {minutes} min failed:\n{out.stderr[-3000:]}")
    r = json.loads(out.stdout.strip().splitlines()[-1])
    print(f"  mrd render {minutes:g} min at {size[0]}x{size[1]} ({r['backend']}): peak "
          f"{r['python_peak_rss_mb']} + ffmpeg {r['ffmpeg_peak_rss_mb']} MiB = "
          f"{r['peak_rss_mb']} MiB (every frame as one array: {r['array_of_every_frame_gib']} "
          f"GiB), {r['frames_per_second']} frames/s, {r['wall_s']} s", flush=True)
    path = os.path.join(HERE, "results", "memory.json")
    figures = {}
    if os.path.isfile(path):
        with open(path) as f:
            figures = json.load(f)
    forced = os.environ.get("MRD_RENDER_BACKEND")
    figures["render_command"] = {
        **r, "load_average_1min": round(os.getloadavg()[0], 2), "target_peak_rss_mb": 1536,
        "command": (f"MRD_RENDER_BACKEND={forced} " if forced else "")
        + f"python benchmarks/memory.py --render-command --minutes {minutes:g} "
          f"--size {size[0]}x{size[1]}",
        "machine": machine_info()}
    # the other figures keep the machine they were measured on
    atomic_write_text(path, json.dumps(figures, indent=2) + "\n")
    print(path)
    return r


# ---- the driver --------------------------------------------------------------------------------

def run_child(kind: str, minutes: float, size: tuple, timeout: float) -> dict:
    cmd = [sys.executable, os.path.abspath(__file__), "--child", kind, str(minutes),
           f"{size[0]}x{size[1]}"]
    env = dict(os.environ, MRD_PROGRESS="0")
    out = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, env=env,
                         timeout=timeout)
    if out.returncode != 0:
        raise RuntimeError(f"{kind} {minutes} min failed:\n{out.stderr[-3000:]}")
    r = json.loads(out.stdout.strip().splitlines()[-1])
    print(f"  {kind:6s} {minutes:5.2f} min at {size[0]}x{size[1]}: peak "
          f"{r['python_peak_rss_mb']} + ffmpeg {r['ffmpeg_peak_rss_mb']} MiB "
          f"(inputs {r['inputs_rss_mb']}), {r['frames_per_second']} frames/s, {r['wall_s']} s",
          flush=True)
    return r


def slope(xs: list, ys: list) -> float:
    n = len(xs)
    mx, my = sum(xs) / n, sum(ys) / n
    sxx = sum((x - mx) ** 2 for x in xs)
    return sum((x - mx) * (y - my) for x, y in zip(xs, ys)) / sxx if sxx else 0.0


def _key(minutes: float) -> str:
    return f"{minutes:g}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true",
                    help="a smoke run: 0.1, 0.2, 0.4 minutes at 96x72")
    ap.add_argument("--minutes", type=float, nargs="+", default=None,
                    help="lengths to measure (default 1 5 10, and 30 if it fits --budget-s)")
    ap.add_argument("--size", default=None,
                    help="panel size WxH for every length (default: chosen by the rate probe)")
    ap.add_argument("--budget-s", type=float, default=600.0,
                    help="the longest time one length may take (default 600 s)")
    ap.add_argument("--render-command", action="store_true",
                    help="measure `mrd render` of a FineDance motion (default 3 minutes at "
                         "1280x720) instead, added to memory.json as render_command")
    args = ap.parse_args()
    if args.render_command:
        size = tuple(int(v) for v in (args.size or "1280x720").lower().split("x"))
        minutes = (args.minutes or [3.0])[0]
        render_command_main(minutes, size, max(600.0, 8 * args.budget_s))
        return

    from _machine import write_result

    load_before = os.getloadavg()[0]
    notes, skipped = [], {}
    probe = {}
    if args.quick:
        size, minutes = (96, 72), args.minutes or [0.1, 0.2, 0.4]
        notes.append("quick smoke run: short lengths at 96x72")
    elif args.size:
        size = tuple(int(v) for v in args.size.lower().split("x"))
        minutes = args.minutes or [1, 5, 10]
    else:
        print("rate probe (300 frames):", flush=True)
        demo = run_child("stream", 10 / 60, DEMO_SIZE, 600)
        probe[f"{DEMO_SIZE[0]}x{DEMO_SIZE[1]}"] = demo["frames_per_second"]
        size = DEMO_SIZE
        if 30 * 60 * FPS / demo["frames_per_second"] > args.budget_s:
            size = SMALL_SIZE
            small = run_child("stream", 10 / 60, SMALL_SIZE, 600)
            probe[f"{SMALL_SIZE[0]}x{SMALL_SIZE[1]}"] = small["frames_per_second"]
            notes.append(f"30 minutes at {DEMO_SIZE[0]}x{DEMO_SIZE[1]} would take "
                         f"{30 * 60 * FPS / demo['frames_per_second'] / 60:.0f} min at the "
                         f"probed rate: every length is rendered at {SMALL_SIZE[0]}x"
                         f"{SMALL_SIZE[1]} per panel (the memory that grows with the length "
                         f"does not depend on the size)")
        rate = probe[f"{size[0]}x{size[1]}"]
        minutes = args.minutes or [1, 5, 10, 30]
        for m in list(minutes):
            est = m * 60 * FPS / rate
            if args.minutes is None and est > args.budget_s and m > 10:
                minutes.remove(m)
                skipped[_key(m)] = (f"estimated {est / 60:.0f} min at {rate} frames/s "
                                    f"({size[0]}x{size[1]}), over the {args.budget_s:.0f} s "
                                    f"budget")
                notes.append(f"{m:g} minutes skipped: {skipped[_key(m)]}")
    rate_est = probe.get(f"{size[0]}x{size[1]}", 30.0)

    def timeout(m: float) -> float:
        return max(300.0, 4 * m * 60 * FPS / rate_est)

    print(f"array path (holds every frame), {min(minutes):g} min:", flush=True)
    array = run_child("array", min(minutes), size, timeout(min(minutes)))
    print("streaming path:", flush=True)
    runs = [run_child("stream", m, size, timeout(m)) for m in minutes]

    total = {_key(r["minutes"]): round(r["python_peak_rss_mb"] + r["ffmpeg_peak_rss_mb"], 1)
             for r in runs}
    xs = [r["minutes"] for r in runs]
    increment = [r["python_peak_rss_mb"] - r["inputs_rss_mb"] for r in runs]
    figures = {
        "peak_rss_mb_by_minutes": total,
        "rss_mb_per_extra_minute": round(slope(xs, list(total.values())), 2),
        "slope_parts_mb_per_extra_minute": {
            "inputs": round(slope(xs, [r["inputs_rss_mb"] for r in runs]), 2),
            "rendering_and_encoding_python": round(slope(xs, increment), 2),
            "ffmpeg": round(slope(xs, [r["ffmpeg_peak_rss_mb"] for r in runs]), 2)},
        "python_peak_rss_mb_by_minutes": {_key(r["minutes"]): r["python_peak_rss_mb"]
                                          for r in runs},
        "ffmpeg_peak_rss_mb_by_minutes": {_key(r["minutes"]): r["ffmpeg_peak_rss_mb"]
                                          for r in runs},
        "inputs_rss_mb_by_minutes": {_key(r["minutes"]): r["inputs_rss_mb"] for r in runs},
        "render_increment_mb_by_minutes": {
            _key(r["minutes"]): round(r["python_peak_rss_mb"] - r["inputs_rss_mb"], 1)
            for r in runs},
        "frames_per_second": {_key(r["minutes"]): r["frames_per_second"] for r in runs},
        "wall_s_by_minutes": {_key(r["minutes"]): r["wall_s"] for r in runs},
        "array_path": {
            "minutes": array["minutes"],
            "peak_rss_mb": round(array["python_peak_rss_mb"] + array["ffmpeg_peak_rss_mb"], 1),
            "python_peak_rss_mb": array["python_peak_rss_mb"],
            "inputs_rss_mb": array["inputs_rss_mb"],
            "frames_per_second": array["frames_per_second"],
            "frames_mb_per_second": round(FPS * 2 * size[0] * size[1] * 3 / 2**20, 2),
            "frames_mb_per_second_demo_size": round(FPS * 2 * DEMO_SIZE[0] * DEMO_SIZE[1] * 3
                                                    / 2**20, 2),
            "streaming_peak_rss_mb_same_length": total.get(_key(array["minutes"])),
        },
        "render_size": {"panel_width": size[0], "panel_height": size[1],
                        "video_width": 2 * size[0], "video_height": size[1], "panels": 2,
                        "demo_panel_size": list(DEMO_SIZE)},
        "rate_probe_frames_per_second": probe,
        "skipped": skipped,
        "notes": notes + [
            "MiB (2**20 bytes); peak = Python process (VmHWM after a reset once the inputs "
            "exist) + the largest ffmpeg peak (VmHWM polled every 20 ms): an upper bound of "
            "both at once",
            f"music: click track, {SR} Hz float32 mono, held as the demo holds the song "
            f"({SR * 4 * 60 / 2**20:.1f} MiB a minute, in inputs_rss_mb_by_minutes)",
            "dances: two real AIST++ takes (data_stubs/aistpp_real) at 30 fps, looped",
        ],
        "settings": {"fps": FPS, "minutes": minutes, "quick": args.quick,
                     "budget_s": args.budget_s, "backend": _backend()},
        "load_average_1min": [round(load_before, 2), round(os.getloadavg()[0], 2)],
    }
    path = write_result("memory", figures)
    print(path)
    for k, v in figures.items():
        print(f"  {k}: {v}")


def _backend() -> str:
    out = subprocess.run([sys.executable, "-c", "from mrdlib import render; "
                          "print(render.backend())"], capture_output=True, text=True, cwd=ROOT)
    return out.stdout.strip().splitlines()[-1] if out.stdout.strip() else "unknown"


if __name__ == "__main__":
    if len(sys.argv) == 4 and sys.argv[1] == "--child-render":
        w, h = (int(v) for v in sys.argv[3].split("x"))
        print(json.dumps(measure_render_command(float(sys.argv[2]) * 60, w, h)))
    elif len(sys.argv) == 5 and sys.argv[1] == "--child":
        w, h = (int(v) for v in sys.argv[4].split("x"))
        print(json.dumps(measure(sys.argv[2], float(sys.argv[3]) * 60, w, h)))
    else:
        main()
