"""``mrd demo`` and ``mrd generate`` (wired into ``mrdlib.cli``).

Both write their output set as a unit (``mrdlib.course.demo.output_set``): Ctrl-C, and SIGTERM
(which ``mrdlib.cli.main`` turns into KeyboardInterrupt), remove the temporary folder and leave
``--out`` as it was."""
from __future__ import annotations

import argparse
import contextlib
import os
import sys
import time

from ..errors import MrdError
from .args import FEATURES_HELP, non_negative_float, positive_int, set_size

OUT_HELP = """--out is written as a unit: into a temporary .NAME.tmp-* folder beside it, which
replaces it whole at the end, so an interrupted, killed or failed run leaves the previous output
as it was (and no new folder). --out must be new, empty, or the previous output of the same
command (listed in its .mrd-output.json); a folder holding anything else is refused, not emptied.
"""
DEMO_EPILOG = """examples:
  mrd demo                          # a held-out synthetic song -> mrd_out/
  mrd demo --music song.mp3 --out my_demo
""" + "\n" + OUT_HELP
GENERATE_EPILOG = """examples:
  mrd generate song.mp3 --out dance/            # stage 2 with the course models
  mrd generate song.wav --out dance/ --stage 1  # retrieval only (motion_mg)
  mrd generate song.flac --out dance/ --model mrd_out/model
  mrd generate mBR0.wav --out dance/ --model runs/m --features AIST/jukebox_feats

--model M: a model folder (recognised by its manifest.json of checksums) from `mrd demo`, `mrd
build-model` or `mrd train diffusion --model-out`. --features DIR: precomputed music features
(DIR/<music file stem>.npy, (T, D) at 30 fps, e.g. Jukebox's cached by EDGE or Lodge; mrdlib does
not run Jukebox), needed by and only by a model trained with them.
""" + "\n" + OUT_HELP


def add_pipeline_parsers(sub) -> None:
    d = sub.add_parser("demo", help="the main job: train/load the tiny models, dance to a "
                       "held-out song (or --music), write video, BVH, pickle, PNG and metrics",
                       epilog=DEMO_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    d.add_argument("--music", default=None, help="wav/mp3/flac/ogg of any length (default: a "
                   "held-out song of the synthetic world)")
    d.add_argument("--out", default="mrd_out", help="output folder, replaced whole (default "
                   "mrd_out; see below)")
    d.add_argument("--profile", default=None, help="tiny (default, MRD_PROFILE) or paper")
    d.add_argument("--seed", type=int, default=0)
    d.add_argument("--eval-songs", type=set_size, default=None,
                   help="held-out songs in the metrics table (default: all test songs)")
    d.add_argument("--no-video", action="store_true", help="skip the MP4")
    d.set_defaults(func=cmd_demo)
    g = sub.add_parser("generate", help="a dance for a music file", epilog=GENERATE_EPILOG,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    g.add_argument("music", help="wav/mp3/flac/ogg of any length")
    g.add_argument("--out", required=True, help="output folder, replaced whole (see below)")
    g.add_argument("--stage", type=int, choices=(1, 2), default=2)
    g.add_argument("--model", default=None, help="a saved model folder (default: the course "
                   "models of the profile, cached or trained)")
    g.add_argument("--features", default=None, metavar="DIR", help=FEATURES_HELP +
                   " (DIR/<music file stem>.npy; for a model trained with --features)")
    g.add_argument("--sample-steps", type=positive_int, default=None,
                   help="DDIM steps of stage 2 (default: the profile's)")
    g.add_argument("--energy-weight", type=non_negative_float, default=None, metavar="W",
                   help="stage 1's loudness term (default: the profile's, 0 = off): louder "
                   "passages pick livelier clips; 0.2 makes the dance follow a quiet intro and a "
                   "loud chorus, at some cost in beat alignment and foot contact")
    g.add_argument("--profile", default=None)
    g.add_argument("--seed", type=int, default=0)
    g.add_argument("--no-video", action="store_true", help="skip the MP4")
    g.set_defaults(func=cmd_generate)


def _check_out(folder: str, command: str, inputs: dict | None = None,
               folders: dict | None = None) -> str:
    """The absolute ``--out``, checked before any work and without creating anything: a folder
    that may be replaced (``check_output_folder``), writable, with a writable place beside it,
    holding none of the ``inputs`` and inside none of the input ``folders``
    (``check_inputs_outside``)."""
    from ..course.demo import check_inputs_outside, check_output_folder
    folder = os.path.abspath(folder)
    check_inputs_outside(folder, inputs or {}, folders)
    try:
        check_output_folder(folder, command)
    except MrdError as e:
        raise MrdError(f"--out {e}") from None
    if os.path.lexists(folder) and not os.access(folder, os.W_OK):
        raise MrdError(f"--out {folder}: the output folder is not writable")
    parent = os.path.dirname(folder)
    while not os.path.lexists(parent) and os.path.dirname(parent) != parent:
        parent = os.path.dirname(parent)
    if not os.path.isdir(parent):
        raise MrdError(f"--out {folder}: cannot create the output folder ({parent} is a file)")
    if not os.access(parent, os.W_OK):
        raise MrdError(f"--out {folder}: cannot write in {parent} (the output is made there "
                       f"beside it and renamed)")
    return folder


@contextlib.contextmanager
def passive_threads():
    """Run the block with ``OMP_WAIT_POLICY=PASSIVE`` (unless the user set a policy) when torch,
    whose OpenMP runtime reads it once as it loads, is not imported yet: idle worker threads then
    sleep instead of spinning after each parallel region. Same threads, same work split, same
    numbers; less CPU time (measured on 2 shared cores: 8.6 -> 4.8 CPU-s for 13 s of music, and
    no longer wall time). ``os.environ`` is restored afterwards."""
    if "torch" in sys.modules or "OMP_WAIT_POLICY" in os.environ:
        yield
        return
    os.environ["OMP_WAIT_POLICY"] = "PASSIVE"
    try:
        yield
    finally:
        os.environ.pop("OMP_WAIT_POLICY", None)


def _load_music(path: str):
    """The decoded ``Music`` (missing/empty/corrupt/silent/too short -> a one-line error)."""
    from ..music import Music
    return Music.load(path)


def _pipeline(model: str | None, profile: str | None, log, stage: int = 2):
    from ..course.pipeline import MotionRAGDiff
    if model:
        log(f"loading the model folder {model}")
        return MotionRAGDiff.load(model, profile=profile)
    log("loading the course models (the tiny ones ship with mrdlib; another profile trains "
        "into the cache on its first run, minutes)")
    # stage 1 never uses the diffusion model: it is not loaded
    return MotionRAGDiff.fit(profile=profile, lazy_diffusion=stage == 1)


def _with_features(music, args, pipe):
    """``music`` with the ``--features`` columns the model reads beside the librosa ones; a
    one-line error when the model and ``--features`` disagree."""
    from ..data.features import FeatureFolder, extra_width
    music_dim = getattr(pipe, "music_dim", None)     # a MotionRAGDiff knows it unloaded
    if music_dim is None:
        music_dim = pipe.diffusion.cfg.fusion.music_dim
    width = extra_width(music_dim)
    features = getattr(args, "features", None)
    where = f"--model {args.model}" if args.model else "the course model"
    if width > 0 and not features:
        raise MrdError(f"{where}: its diffusion model reads music_dim {music_dim} = 35 librosa + "
                       f"{width} precomputed features (trained with --features); expected "
                       f"--features DIR holding <music file stem>.npy, found none given")
    if not features:
        return music
    if width <= 0:
        raise MrdError(f"--features {features}: expected a model trained with precomputed "
                       f"features, found {where} reading the {music_dim} librosa features only")
    from ..music import Music
    stem = os.path.splitext(os.path.basename(args.music))[0]
    ff = FeatureFolder(features, width=width)
    extra = ff.load(stem, {"the music": music.n_frames})
    return Music.with_features(music, extra, source=ff.path(stem))


def _check_sample_steps(args, pipe) -> None:
    """``--sample-steps`` at most the diffusion model's T (checked before stage 1 runs); stage 1
    alone takes none."""
    steps = getattr(args, "sample_steps", None)
    if steps is None or args.stage == 1:
        return
    n_train = pipe.diffusion.cfg.n_train_steps
    if steps > n_train:
        where = f"--model {args.model}" if args.model else "the course model"
        raise MrdError(f"--sample-steps {steps}: expected at most the {n_train} diffusion steps "
                       f"(T) {where} was trained with, found {steps}")


def cmd_generate(args) -> int:
    with passive_threads():
        return _generate(args)


def _generate(args) -> int:
    from ..course.demo import output_set, public_path, write_dance
    log = print
    out = _check_out(args.out, "generate",
                     {"MUSIC": args.music, "--model": args.model, "--features": args.features},
                     {"--model": args.model, "--features": args.features})
    log(f"reading {args.music} (decoding, features, beats)")
    music = _load_music(args.music)
    pipe = _pipeline(args.model, args.profile, log, args.stage)
    _check_sample_steps(args, pipe)
    music = _with_features(music, args, pipe)
    t0 = time.perf_counter()
    options = {} if args.sample_steps is None else {"steps": args.sample_steps}
    stage1_config = None
    if args.energy_weight is not None:
        import dataclasses
        stage1_config = dataclasses.replace(pipe.profile.stage1, energy_weight=args.energy_weight)
    gen = pipe.generate(music, stage=args.stage, seed=args.seed, stage1_config=stage1_config,
                        **options)
    log(f"generated {len(gen.motion)} frames ({gen.duration:.1f} s of music) in "
        f"{time.perf_counter() - t0:.1f} s")
    from ..course.report import beat_line, energy_line, tempo_line
    log(tempo_line(music))
    log(beat_line(music, gen.motion))
    weight = (stage1_config or pipe.profile.stage1).energy_weight
    hint = "" if weight else "try --energy-weight 0.2 (stage 1's loudness term)"
    log(energy_line(music, gen.motion, hint))
    with output_set(out, "generate") as tmp:
        files = write_dance(tmp, gen, video=not args.no_video, log=log)
    for k, v in files.items():
        log(f"  {k:15s} {public_path(v, tmp, out)}")
    return 0


def cmd_demo(args) -> int:
    from ..course.demo import demo
    out = _check_out(args.out, "demo", {"--music": args.music})
    result = demo(out, music=args.music, profile=args.profile, seed=args.seed,
                  eval_songs=args.eval_songs, video=not args.no_video)
    print("\n" + result.table.to_markdown() + "\n")
    print(f"done in {result.seconds:.0f} s; wrote:")
    for k, v in result.files.items():
        print(f"  {k:15s} {v}")
    return 0
