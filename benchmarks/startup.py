"""Benchmark of the fixed cost of the ``mrd`` command: the CPU time every run pays whatever the
song (interpreter, imports, loading the cached course models and motion graph, JIT code, the
renderer's start-up).

    python benchmarks/startup.py [--quick] [--lengths 3 13] [--repeats 3]

Every measurement is a fresh ``python -m mrdlib ...`` process (what the ``mrd`` script runs); its
CPU time is the user + system time of that child and of what it waited for (ffmpeg), read from
``os.wait4``. Each command runs ``--repeats`` times and the least is kept (the machine is shared:
other processes only ever add time). The songs are synthesised in a temporary folder (a 120 BPM
click track over a bass line, 22,050 Hz mono, 16-bit wav). One unmeasured ``mrd generate`` first
makes sure the course models are in the cache (``$MRD_CACHE``), so no training is timed.

The cost of a run is modelled as ``cost(L) = fixed + slope * L`` for L seconds of music; with two
lengths the line goes through both points. Writes ``benchmarks/results/startup.json``:

- ``help_cpu_s``: ``mrd --help`` (target ``targets.help_cpu_s``, 0.5 CPU-s);
- ``generate_fixed_cpu_s``: the intercept of ``mrd generate --no-video`` (stage 2, the default;
  target ``targets.generate_fixed_cpu_s``, 3 CPU-s), ``generate_fixed_cpu_s_stage1`` of
  ``--stage 1 --no-video``, ``generate_fixed_cpu_s_video`` of stage 2 with the MP4;
- ``slope_cpu_s_per_music_s``: the per-second slopes of the three;
- ``cpu_s``: every measured command by length (the least of the repeats, and all of them),
  ``peak_rss_mb``: the child's peak resident size;
- ``import_floor_cpu_s``: a fresh ``python -c "import ..."`` of the libraries alone, under the
  process settings ``mrd`` itself uses (fewer GC passes, none at exit), least of the repeats:
  ``torch`` (the models), ``librosa`` (``librosa.onset`` and ``librosa.feature``, the music
  features), both together, and ``pyrender`` (the contact sheet); what no change to mrdlib can
  take off ``mrd generate`` while it computes librosa's features and runs torch models in one
  process. ``target_under_import_floor``: whether the fixed-cost target is below the floor of
  torch + librosa;
- ``targets_hold``: whether each figure is under its target;
- ``machine``, ``load_average_1min`` (before, after).
"""
from __future__ import annotations

import argparse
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

SR = 22050
TARGETS = {"help_cpu_s": 0.5, "generate_fixed_cpu_s": 3.0}
#: The generate variants: name -> extra arguments.
VARIANTS = {"stage2": ["--no-video"], "stage1": ["--stage", "1", "--no-video"], "video": []}


def synth_song(path: str, seconds: float) -> str:
    """A 120 BPM click track over a two-note bass line, ``seconds`` long, as a 16-bit wav."""
    import numpy as np
    import soundfile as sf

    n = int(round(seconds * SR))
    t = np.arange(n) / SR
    y = 0.15 * np.sin(2 * np.pi * np.where((t // 2.0) % 2 == 0, 55.0, 82.4) * t)
    click = np.sin(2 * np.pi * 1000.0 * t[:int(0.02 * SR)]) * np.exp(-t[:int(0.02 * SR)] / 0.004)
    for start in np.arange(0.0, seconds, 0.5):
        i = int(round(start * SR))
        seg = click[:max(0, min(click.size, n - i))]
        y[i:i + seg.size] += 0.5 * seg
    sf.write(path, y.astype(np.float32), SR, subtype="PCM_16")
    return path


def child_cpu(args: list, env: dict) -> dict:
    """Run ``python -m mrdlib ARGS`` in a fresh process; its CPU seconds (user + sys, its own
    waited-for children included), peak RSS and exit status."""
    with tempfile.TemporaryFile() as err:
        p = subprocess.Popen([sys.executable, "-m", "mrdlib", *args], cwd=ROOT, env=env,
                             stdout=subprocess.DEVNULL, stderr=err)
        t0 = time.perf_counter()
        _, status, ru = os.wait4(p.pid, 0)
        wall = time.perf_counter() - t0
        p.returncode = os.waitstatus_to_exitcode(status)
        if p.returncode not in (0,):
            err.seek(0)
            tail = err.read().decode(errors="replace")[-2000:]
            raise RuntimeError(f"mrd {' '.join(args)} exited {p.returncode}:\n{tail}")
    return {"cpu_s": ru.ru_utime + ru.ru_stime, "user_s": ru.ru_utime, "sys_s": ru.ru_stime,
            "wall_s": wall, "peak_rss_mb": ru.ru_maxrss / 1024}


def least(args: list, env: dict, repeats: int) -> dict:
    """``child_cpu`` ``repeats`` times: the run of least CPU time, and every CPU time."""
    runs = [child_cpu(args, env) for _ in range(repeats)]
    best = min(runs, key=lambda r: r["cpu_s"])
    return {**{k: round(v, 3) for k, v in best.items()}, "all_cpu_s": [round(r["cpu_s"], 3)
                                                                       for r in runs]}


#: The import floors: name -> the modules a bare interpreter imports.
FLOORS = {"torch": "torch", "librosa": "librosa.onset, librosa.feature",
          "torch + librosa": "torch, librosa.onset, librosa.feature", "pyrender": "pyrender"}


#: What ``mrdlib.cli.main`` does to the process before a command runs (heap thresholds, fewer
#: GC passes, no GC walk at exit), so a floor is measured under the same conditions.
CLI_PROCESS_SETTINGS = ("import gc; from mrdlib.cli import GC_THRESHOLD, bound_heap_growth, "
                        "cheap_exit; bound_heap_growth(); cheap_exit(); "
                        "gc.set_threshold(GC_THRESHOLD, *gc.get_threshold()[1:]); ")


def import_cpu(modules: str, env: dict, repeats: int) -> float:
    """Least CPU seconds of a fresh ``python -c "import MODULES"`` (under the CLI's process
    settings, ``CLI_PROCESS_SETTINGS``) over ``repeats`` runs."""
    best = float("inf")
    env = {**env, "PYOPENGL_PLATFORM": env.get("PYOPENGL_PLATFORM", "egl")}
    code = CLI_PROCESS_SETTINGS + f"import {modules}"
    for _ in range(repeats):
        p = subprocess.Popen([sys.executable, "-c", code], cwd=ROOT, env=env,
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        _, status, ru = os.wait4(p.pid, 0)
        if os.waitstatus_to_exitcode(status) != 0:
            raise RuntimeError(f"python -c 'import {modules}' failed")
        best = min(best, ru.ru_utime + ru.ru_stime)
    return round(best, 3)


def line(lengths: list, costs: list) -> tuple:
    """(intercept, slope) of the least-squares line through (length, cost)."""
    import numpy as np
    slope, fixed = np.polyfit(np.asarray(lengths, float), np.asarray(costs, float), 1)
    return float(fixed), float(slope)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="one run of each command")
    ap.add_argument("--lengths", type=float, nargs="+", default=[3.0, 13.0],
                    help="seconds of music (at least two; default 3 13)")
    ap.add_argument("--repeats", type=int, default=3, help="runs of each command (least kept)")
    ap.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    args = ap.parse_args()
    if len(set(args.lengths)) < 2:
        ap.error("--lengths: expected two different lengths at least")
    repeats = 1 if args.quick else max(1, args.repeats)
    from _machine import write_result

    env = {**os.environ, "MRD_PROGRESS": "0"}
    load_before = os.getloadavg()[0]
    cpu = {}
    with tempfile.TemporaryDirectory(prefix="mrd-startup-") as work:
        songs = {L: synth_song(os.path.join(work, f"song_{L:g}s.wav"), L) for L in args.lengths}
        out = os.path.join(work, "out")
        # warm: the course models in the cache, numba's code on disk (not measured)
        child_cpu(["generate", songs[args.lengths[0]], "--out", out, "--no-video"], env)
        cpu["help"] = least(["--help"], env, repeats)
        print(f"mrd --help: {cpu['help']['cpu_s']:.2f} CPU-s", flush=True)
        for name in args.variants:
            cpu[name] = {}
            for L in args.lengths:
                r = least(["generate", songs[L], "--out", out, *VARIANTS[name]], env, repeats)
                cpu[name][f"{L:g}"] = r
                print(f"mrd generate {name} {L:g} s: {r['cpu_s']:.2f} CPU-s "
                      f"(user {r['user_s']:.2f}, sys {r['sys_s']:.2f}; peak "
                      f"{r['peak_rss_mb']:.0f} MiB)", flush=True)
    fixed, slope = {}, {}
    for name in args.variants:
        fixed[name], slope[name] = line(args.lengths, [cpu[name][f"{L:g}"]["cpu_s"]
                                                       for L in args.lengths])
        print(f"{name}: fixed {fixed[name]:.2f} CPU-s + {slope[name]:.3f} CPU-s per second of "
              f"music", flush=True)
    figures = {"help_cpu_s": cpu["help"]["cpu_s"]}
    keys = {"stage2": "generate_fixed_cpu_s", "stage1": "generate_fixed_cpu_s_stage1",
            "video": "generate_fixed_cpu_s_video"}
    for name in args.variants:
        figures[keys[name]] = round(fixed[name], 3)
    figures["slope_cpu_s_per_music_s"] = {name: round(slope[name], 4) for name in args.variants}
    floors = {name: import_cpu(mods, env, repeats) for name, mods in FLOORS.items()}
    print("import floors (CPU-s): " + ", ".join(f"{k} {v:.2f}" for k, v in floors.items()),
          flush=True)
    figures["import_floor_cpu_s"] = floors
    figures["target_under_import_floor"] = TARGETS["generate_fixed_cpu_s"] < floors[
        "torch + librosa"]
    figures["targets"] = dict(TARGETS)
    figures["targets_hold"] = {k: figures[k] < v for k, v in TARGETS.items() if k in figures}
    figures["cpu_s"] = cpu
    figures["peak_rss_mb"] = {name: {L: r["peak_rss_mb"] for L, r in cpu[name].items()}
                              for name in args.variants}
    figures["settings"] = {"lengths_s": args.lengths, "repeats": repeats, "quick": args.quick,
                           "command": f"{os.path.basename(sys.executable)} -m mrdlib",
                           "cache": os.environ.get("MRD_CACHE", "~/.cache/mrdlib")}
    figures["load_average_1min"] = [round(load_before, 2), round(os.getloadavg()[0], 2)]
    path = write_result("startup", figures)
    print(f"targets hold: {figures['targets_hold']}; wrote {path}")


if __name__ == "__main__":
    main()
