"""Benchmark of the whole system: the cached ``mrd demo`` and a 10-minute song through both stages.

    python benchmarks/pipeline.py [--quick] [--minutes 1 5 10 30] [--size 160x120] [--memory-only]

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

With the video (issue 17, "memory bounded"): for each length of ``--minutes`` (default 1 5 10
30) a fresh child process runs what ``mrd generate SONG --out DIR --stage 2`` runs (``mrdlib.cli.
main``, video on, the course models from the zoo cache) on the same synthetic song of that length
(written to a wav by the parent). ``mrd generate`` has no size option: the child gives the
library's ``render.iter_panels`` a small panel size (``--size``, default 160 x 120: 30 minutes is
54,000 frames at ~40-50 frames/s on llvmpipe; the memory that grows with the song does not
depend on it). It writes:

- ``peak_rss_mb_by_minutes``: peak RSS (MiB) of that child over the whole command (the largest
  of its stage peaks below) plus the peak of its ffmpeg grandchild (VmHWM polled from ``/proc``,
  ``memory._FfmpegPeaks``; ``ru_maxrss`` of children would report the forking Python's size):
  an upper bound of both at once; ``rss_mb_per_extra_minute``: the least-squares slope of it
  against the minutes, ``rss_mb_per_extra_minute_target``: 10 (issue 17);
- ``python_peak_rss_mb_by_minutes``, ``ffmpeg_peak_rss_mb_by_minutes``: the two parts;
- ``stage_peak_rss_mb_by_minutes``: the child's peak in each part of the command (VmHWM reset
  through ``/proc/self/clear_refs`` at each boundary): ``load`` (imports, decoding the wav),
  ``fit`` (the course models, the graph), ``generate`` (both stages), ``exports`` (BVH, pickles,
  contact sheet), ``video`` (rendering + encoding, Python side), ``publish`` (the output set);
  ``slope_by_stage_mb_per_extra_minute``: the slope of each;
- ``video_wall_s_by_minutes`` (the child, start to exit), ``stage_seconds_by_minutes``,
  ``video_frames_per_second``; ``video_render_size``: the panel size used.

Timings are single runs on a shared machine (``load_average_1min`` before and after says how
shared). ``--quick`` uses a 60 s song instead of 10 minutes, skips the demo, and measures the
video memory at 0.1, 0.2 and 0.4 minutes at 96 x 72 (a smoke run; it prints, writes nothing).
``--memory-only`` runs only the video-memory part and updates those keys of the stored JSON;
``--memory-only --no-video`` runs the same children with ``--no-video`` (the cheap probe of the
load, fit, generate and exports stages: it prints the figures and writes nothing).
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
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")   # before torch loads OpenMP (_machine.py)
sys.path.insert(0, ROOT)
sys.path.insert(0, HERE)

from _machine import write_result  # noqa: E402

SONG_STYLE, SONG_SEED = "JS", 9001
GB = 1e9
MIB = 2 ** 20
PEAK_RSS_TARGET_GB = 3.0
RSS_PER_MINUTE_TARGET_MB = 10.0          # issue 17: MiB of peak RSS per extra minute of music
VIDEO_MINUTES = (1.0, 5.0, 10.0, 30.0)
VIDEO_SIZE = (160, 120)                  # panel size of the video children (mrd: 320 x 240)
QUICK_MINUTES = (0.1, 0.2, 0.4)
QUICK_SIZE = (96, 72)
STAGES = ("load", "fit", "generate", "exports", "video", "publish")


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


# ---- the whole command with the video, one fresh process per length --------------------------

class _StagePeaks:
    """Peak RSS of this process in each part of a command: at each boundary the peak since the
    previous one (VmHWM) is kept and VmHWM is reset to the current RSS (``/proc/self/
    clear_refs``); where the reset is refused, each stage's figure is the peak so far."""

    def __init__(self):
        import memory
        self._status_kb, self._reset = memory._status_kb, memory._reset_peak
        self.peaks_kb, self.rss_kb, self.seconds = {}, {}, {}
        self.reset_ok = self._reset()
        self._t = time.perf_counter()

    def mark(self, stage: str) -> None:
        """``stage`` has just ended."""
        now = time.perf_counter()
        self.peaks_kb[stage] = max(self.peaks_kb.get(stage, 0), self._status_kb("VmHWM"))
        self.rss_kb[stage] = self._status_kb("VmRSS")
        self.seconds[stage] = self.seconds.get(stage, 0.0) + now - self._t
        self._reset()
        self._t = time.perf_counter()

    def wrap(self, fn, stage: str, before: str | None = None):
        """``fn`` marking ``before`` (if given) when called and ``stage`` when it returns."""
        import functools

        @functools.wraps(fn)
        def wrapped(*a, **k):
            if before:
                self.mark(before)
            out = fn(*a, **k)
            self.mark(stage)
            return out
        return wrapped


def video_worker(wav: str, out_dir: str, out_json: str, size: str, video_on: bool = True) -> None:
    """In a fresh process: ``mrd generate WAV --out OUT_DIR --stage 2`` (video on) through
    ``mrdlib.cli.main``, the panels drawn at ``size`` (WxH); its memory figures to OUT_JSON.
    ``video_on=False`` adds ``--no-video`` (the cheap probe: ``exports`` ends with the files)."""
    import memory
    watch = memory._FfmpegPeaks()            # before anything may start a process
    stages = _StagePeaks()
    pw, ph = (int(v) for v in size.lower().split("x"))
    from mrdlib import render
    from mrdlib.cli import generate as cli_generate
    from mrdlib.cli import main as mrd_main
    from mrdlib.course import demo as course_demo
    from mrdlib.course.pipeline import MotionRAGDiff

    iter_panels, iter_frames = render.iter_panels, render.iter_frames

    def small_panels(motions, titles=None, width=None, height=None, **k):
        return iter_panels(motions, titles, width or pw, height or ph, **k)

    def small_frames(joints, width=None, height=None, **k):
        return iter_frames(joints, width or pw, height or ph, **k)

    # write_dance looks these up on mrdlib.render when it runs
    render.iter_panels, render.iter_frames = small_panels, small_frames
    render.write_video = stages.wrap(render.write_video, "video", before="exports")
    if not video_on:                         # no write_video call: the files end "exports"
        course_demo.write_dance = stages.wrap(course_demo.write_dance, "exports")
    cli_generate._load_music = stages.wrap(cli_generate._load_music, "load")
    cli_generate._pipeline = stages.wrap(cli_generate._pipeline, "fit")
    MotionRAGDiff.generate = stages.wrap(MotionRAGDiff.generate, "generate")
    t0 = time.perf_counter()
    rc = mrd_main(["generate", wav, "--out", out_dir, "--stage", "2"]
                  + ([] if video_on else ["--no-video"]))
    wall = time.perf_counter() - t0
    stages.mark("publish")
    if rc != 0:
        raise SystemExit(f"mrd generate exited {rc}")
    time.sleep(0.1)                          # the poller's last read of ffmpeg
    video = os.path.join(out_dir, "dance.mp4")
    if not os.path.exists(video):
        found = [f for f in os.listdir(out_dir) if f.endswith(".mp4")]
        video = os.path.join(out_dir, found[0]) if found else None
    info = render.video_info(video) if video else {}
    import torch
    figures = {"wall_s_command": wall, "rc": rc, "peak_reset": stages.reset_ok,
               "stage_peak_kb": stages.peaks_kb, "stage_rss_kb": stages.rss_kb,
               "stage_seconds": stages.seconds,
               "ffmpeg_peak_kb": max(watch.peaks_kb, default=0),
               "ffmpeg_processes": len(watch.peaks_kb),
               "ru_maxrss_self": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss,
               "video": os.path.basename(video) if video else None, "video_info": info,
               "video_mb": round(os.path.getsize(video) / MIB, 2) if video else None,
               "outputs": sorted(os.listdir(out_dir)), "panel_size": [pw, ph],
               "torch_threads": torch.get_num_threads()}
    with open(out_json, "w") as fh:
        json.dump(figures, fh)


def run_video_worker(wav: str, work: str, size: tuple, timeout: float | None = None,
                     video: bool = True) -> dict:
    """One fresh child running ``mrd generate`` with the video (or ``--no-video``) on ``wav``:
    its figures, and ``wall_s`` (the child, start to exit)."""
    out_dir, out_json = os.path.join(work, "out"), os.path.join(work, "video_worker.json")
    env = dict(os.environ, MRD_PROGRESS="0")
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, os.path.abspath(__file__), "--video-worker", wav,
                           out_dir, out_json, f"{size[0]}x{size[1]}"]
                          + ([] if video else ["--no-video"]), cwd=ROOT, env=env,
                          stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                          timeout=timeout)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(f"the video child failed ({proc.returncode}):\n{proc.stdout[-3000:]}")
    with open(out_json) as fh:
        figs = json.load(fh)
    figs["wall_s"] = wall
    return figs


def slope(xs: list, ys: list) -> float:
    """The least-squares slope of ``ys`` against ``xs`` (0 for fewer than two distinct x)."""
    n = len(xs)
    if n < 2:
        return 0.0
    mx, my = sum(xs) / n, sum(ys) / n
    sxx = sum((x - mx) ** 2 for x in xs)
    return sum((x - mx) * (y - my) for x, y in zip(xs, ys)) / sxx if sxx else 0.0


def _key(minutes: float) -> str:
    return f"{minutes:g}"


#: A child whose ``fit`` stage takes longer retrained a course model (the cache was stale, e.g.
#: the source changed under it): its peak is the training's, so that length is measured again.
RETRAINED_FIT_S = 60.0


def prepare_models() -> float:
    """Load (or train) the course models in a child first, so the measured children find them
    cached; its wall seconds."""
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", "from mrdlib.course.pipeline import MotionRAGDiff; "
                    "MotionRAGDiff.fit()"], check=True, cwd=ROOT,
                   env=dict(os.environ, MRD_PROGRESS="0"))
    return time.perf_counter() - t0


def video_memory(minutes, size: tuple, work: str, log=print, video: bool = True) -> dict:
    """The ``peak_rss_mb_by_minutes`` family of figures (see the module docstring); with
    ``video=False`` the same children run ``--no-video`` (a probe: not the stored figure)."""
    import shutil
    prepare_s = prepare_models()
    log(f"  course models ready in {prepare_s:.0f} s", flush=True)
    runs, retrained = {}, {}
    for m in minutes:
        wav = write_song(os.path.join(work, f"song_{_key(m)}min.wav"), m * 60.0)
        for attempt in range(2):
            sub = os.path.join(work, f"video_{_key(m)}min")
            os.makedirs(sub)
            r = run_video_worker(wav, sub, size, video=video)
            shutil.rmtree(sub, ignore_errors=True)   # 30 minutes of outputs: do not pile them up
            fit_s = r["stage_seconds"].get("fit", 0.0)
            if fit_s <= RETRAINED_FIT_S:
                break
            retrained.setdefault(_key(m), []).append(round(fit_s, 1))
            log(f"  {m:g} min: the child retrained a model ({fit_s:.0f} s); measuring again",
                flush=True)
        os.remove(wav)
        stage_mb = {k: round(v / 1024, 1) for k, v in r["stage_peak_kb"].items()}
        py_mb = max(stage_mb.values())
        ff_mb = round(r["ffmpeg_peak_kb"] / 1024, 1)
        r.update(minutes=m, python_mb=py_mb, ffmpeg_mb=ff_mb, stage_mb=stage_mb,
                 total_mb=round(py_mb + ff_mb, 1))
        runs[_key(m)] = r
        what = f"with video at {size[0]}x{size[1]}" if video else "without video"
        log(f"  {m:g} min {what}: peak {py_mb} + ffmpeg {ff_mb} MiB "
            f"(stages {stage_mb}), {r['wall_s']:.0f} s", flush=True)
    xs = [r["minutes"] for r in runs.values()]
    frames = {k: int(round(r["minutes"] * 60 * 30)) for k, r in runs.items()}
    return {
        "peak_rss_mb_by_minutes": {k: r["total_mb"] for k, r in runs.items()},
        "rss_mb_per_extra_minute": round(slope(xs, [r["total_mb"] for r in runs.values()]), 2),
        "rss_mb_per_extra_minute_target": RSS_PER_MINUTE_TARGET_MB,
        "python_peak_rss_mb_by_minutes": {k: r["python_mb"] for k, r in runs.items()},
        "ffmpeg_peak_rss_mb_by_minutes": {k: r["ffmpeg_mb"] for k, r in runs.items()},
        "stage_peak_rss_mb_by_minutes": {k: r["stage_mb"] for k, r in runs.items()},
        "slope_by_stage_mb_per_extra_minute": {
            s: round(slope(xs, [r["stage_mb"].get(s, 0.0) for r in runs.values()]), 2)
            for s in STAGES},
        "video_wall_s_by_minutes": {k: round(r["wall_s"], 1) for k, r in runs.items()},
        "stage_seconds_by_minutes": {k: {s: round(v, 1) for s, v in r["stage_seconds"].items()}
                                     for k, r in runs.items()},
        "video_frames_per_second": {k: round(frames[k] / r["stage_seconds"]["video"], 1)
                                    for k, r in runs.items() if r["stage_seconds"].get("video")},
        "video_render_size": {"panel_width": size[0], "panel_height": size[1],
                              "video_width": 2 * size[0], "video_height": size[1],
                              "mrd_panel_size": [320, 240]},
        "video_check": {k: {"frames": frames[k], "info": r["video_info"], "mp4_mb": r["video_mb"],
                            "outputs": r["outputs"]} for k, r in runs.items()},
        "video_memory_settings": {
            "command": "mrd generate SONG --out DIR --stage 2 (video on), via mrdlib.cli.main "
                       "in a fresh process per length",
            "song": {"style": SONG_STYLE, "seed": SONG_SEED},
            "minutes": list(minutes), "peak_reset": all(r["peak_reset"] for r in runs.values()),
            "prepare_models_seconds": round(prepare_s, 1),
            "retrained_fit_seconds_discarded": retrained,
            "torch_threads": sorted({r["torch_threads"] for r in runs.values()}),
            "units": "MiB (2**20 bytes); peak = the child's largest stage peak (VmHWM) + the "
                     "largest ffmpeg peak (VmHWM polled every 20 ms): an upper bound of both"},
    }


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
    p.add_argument("--quick", action="store_true",
                   help="a 60 s song, no demo, the video memory at 0.1 0.2 0.4 minutes at 96x72 "
                   "(smoke run; writes nothing)")
    p.add_argument("--minutes", type=float, nargs="+", default=None,
                   help="song lengths of the video-memory children (default 1 5 10 30)")
    p.add_argument("--size", default=None, help="panel size WxH of the video-memory children "
                   "(default 160x120; 96x72 with --quick)")
    p.add_argument("--memory-only", action="store_true",
                   help="only the video-memory children (updates their keys in the stored JSON)")
    p.add_argument("--no-memory", action="store_true", help="skip the video-memory children")
    p.add_argument("--no-video", action="store_true",
                   help="with --memory-only: the children run `mrd generate --no-video` (a cheap "
                   "probe of the other stages; prints, writes nothing)")
    p.add_argument("--worker", nargs=2, metavar=("WAV", "OUT_JSON"), help=argparse.SUPPRESS)
    p.add_argument("--video-worker", nargs=4, metavar=("WAV", "OUT_DIR", "OUT_JSON", "WxH"),
                   help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.worker:
        worker(*args.worker)
        return 0
    if args.video_worker:
        video_worker(*args.video_worker, video_on=not args.no_video)
        return 0
    minutes = args.minutes or list(QUICK_MINUTES if args.quick else VIDEO_MINUTES)
    size = (tuple(int(v) for v in args.size.lower().split("x")) if args.size
            else QUICK_SIZE if args.quick else VIDEO_SIZE)
    load_before = os.getloadavg()[0]
    if args.no_video and not args.memory_only:
        p.error("--no-video goes with --memory-only")
    if args.memory_only:
        with tempfile.TemporaryDirectory(prefix="mrd-bench-pipeline-") as work:
            figures = video_memory(minutes, size, work, video=not args.no_video)
        figures["load_average_1min_video"] = [round(load_before, 2),
                                              round(os.getloadavg()[0], 2)]
        print(json.dumps(figures, indent=2))
        if not args.quick and not args.no_video:
            stored = os.path.join(HERE, "results", "pipeline.json")
            old = {}
            if os.path.exists(stored):
                with open(stored) as fh:
                    old = json.load(fh)
                old.pop("machine", None)
            print("wrote", write_result("pipeline", {**old, **figures}))
        return 0
    seconds = 60.0 if args.quick else 600.0
    with tempfile.TemporaryDirectory(prefix="mrd-bench-pipeline-") as work:
        wav = write_song(os.path.join(work, "song.wav"), seconds)
        figs, peak_gb = run_worker(wav, work)
        os.remove(wav)
        demo, ready = (None, None) if args.quick else demo_seconds(work)
        load_video = os.getloadavg()[0]
        memory = None if args.no_memory else video_memory(minutes, size, work)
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
        "load_average_1min": [round(load_before, 2), round(load_video, 2)],
    }
    if memory is not None:
        figures.update(memory)
        figures["load_average_1min_video"] = [round(load_video, 2), round(os.getloadavg()[0], 2)]
    if args.quick:
        print(json.dumps(figures, indent=2))
        return 0
    print(json.dumps(figures, indent=2))
    print("wrote", write_result("pipeline", figures))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
