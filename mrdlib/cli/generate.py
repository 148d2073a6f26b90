"""``mrd demo`` and ``mrd generate`` (wired into ``mrdlib.cli``)."""
from __future__ import annotations

import argparse
import os
import time

from ..errors import MrdError

DEMO_EPILOG = """examples:
  mrd demo                          # a held-out synthetic song -> mrd_out/
  mrd demo --music song.mp3 --out my_demo
"""
GENERATE_EPILOG = """examples:
  mrd generate song.mp3 --out dance/            # stage 2 with the course models
  mrd generate song.wav --out dance/ --stage 1  # retrieval only (motion_mg)
  mrd generate song.flac --out dance/ --model mrd_out/model
"""


def add_pipeline_parsers(sub) -> None:
    d = sub.add_parser("demo", help="the main job: train/load the tiny models, dance to a "
                       "held-out song (or --music), write video, BVH, pickle, PNG and metrics",
                       epilog=DEMO_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    d.add_argument("--music", default=None, help="wav/mp3/flac/ogg of any length (default: a "
                   "held-out song of the synthetic world)")
    d.add_argument("--out", default="mrd_out", help="output folder (default mrd_out)")
    d.add_argument("--profile", default=None, help="tiny (default, MRD_PROFILE) or paper")
    d.add_argument("--seed", type=int, default=0)
    d.add_argument("--eval-songs", type=int, default=None,
                   help="held-out songs in the metrics table (default: all test songs)")
    d.set_defaults(func=cmd_demo)
    g = sub.add_parser("generate", help="a dance for a music file", epilog=GENERATE_EPILOG,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    g.add_argument("music", help="wav/mp3/flac/ogg of any length")
    g.add_argument("--out", required=True, help="output folder")
    g.add_argument("--stage", type=int, choices=(1, 2), default=2)
    g.add_argument("--model", default=None, help="a saved model folder (default: the course "
                   "models of the profile, cached or trained)")
    g.add_argument("--profile", default=None)
    g.add_argument("--seed", type=int, default=0)
    g.add_argument("--no-video", action="store_true", help="skip the MP4")
    g.set_defaults(func=cmd_generate)


def _check_out(folder: str) -> str:
    folder = os.path.abspath(folder)
    try:
        os.makedirs(folder, exist_ok=True)
    except OSError as e:
        raise MrdError(f"--out {folder}: cannot create the output folder ({e.strerror})") from None
    if not os.access(folder, os.W_OK):
        raise MrdError(f"--out {folder}: the output folder is not writable")
    return folder


def _load_music(path: str):
    """The decoded ``Music`` (missing/empty/corrupt/silent/too short -> a one-line error)."""
    from ..music import Music
    return Music.load(path)


def _pipeline(model: str | None, profile: str | None, log):
    from ..course.pipeline import MotionRAGDiff
    if model:
        log(f"loading the model folder {model}")
        return MotionRAGDiff.load(model, profile=profile)
    log("preparing the course models (cached after the first run; the first takes minutes)")
    return MotionRAGDiff.fit(profile=profile)


def cmd_generate(args) -> int:
    from ..course.demo import write_dance
    log = print
    out = _check_out(args.out)
    music = _load_music(args.music)
    pipe = _pipeline(args.model, args.profile, log)
    t0 = time.perf_counter()
    gen = pipe.generate(music, stage=args.stage, seed=args.seed)
    log(f"generated {len(gen.motion)} frames ({gen.duration:.1f} s of music) in "
        f"{time.perf_counter() - t0:.1f} s")
    files = write_dance(out, gen, video=not args.no_video, log=log)
    for k, v in files.items():
        log(f"  {k:15s} {v}")
    return 0


def cmd_demo(args) -> int:
    from ..course.demo import demo
    out = _check_out(args.out)
    result = demo(out, music=args.music, profile=args.profile, seed=args.seed,
                  eval_songs=args.eval_songs)
    print("\n" + result.table.to_markdown() + "\n")
    print(f"done in {result.seconds:.0f} s; wrote:")
    for k, v in result.files.items():
        print(f"  {k:15s} {v}")
    return 0
