"""``mrd evaluate``: the metrics table on an AIST++-format folder (wired into ``mrdlib.cli`` by
``add_evaluate_parser``).

    mrd evaluate                                     # the stub benchmark (data_stubs/aistpp)
    mrd evaluate --data AIST --generated "Stage 2=out/stage2" --out table/

The ground-truth pool is every motion of the folder (minus the ignore list), at 60 fps, full
length; the evaluation set is the test and val splits (Bailando's 40 dances on real AIST++). The
"Ground Truth" row is the real dances of the evaluation set; each ``--generated NAME=DIR`` adds a
row from AIST++-format pickles named like the evaluation sequences, cropped to the first 1,200
frames for FID/Div. BAS uses the music in ``<data>/wav`` (librosa beats), when present.
"""
from __future__ import annotations

import argparse
import os

from ..errors import DataError
from .args import check_out_folder, positive_int, write_error

EVAL_SPLITS = ("test", "val")
GENERATED_FRAMES = 1200          # Bailando: the first 1,200 frames at 60 fps
MUSIC_SR = 22050
#: The names of ``metrics.PROTOCOLS`` and ``metrics.BAS_VARIANTS``, spelled out so that the parser
#: (``mrd --help``) does not import the metrics (scipy); a test keeps them equal.
PROTOCOL_NAMES = ("bailando", "corrected", "lodge")
BAS_VARIANT_NAMES = ("bailando", "fact", "lodge")


def add_evaluate_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("evaluate", help="the metrics table (FID_k, FID_g, Div_k, Div_g, "
                                               "BAS, PFC) on an AIST++-format folder")
    p.add_argument("--data", default=None,
                   help="AIST++-format folder with motions/, splits/, wav/ (default: the stubs)")
    p.add_argument("--generated", action="append", default=[], metavar="NAME=DIR",
                   help="a method row: a folder of AIST++-format pickles (repeatable)")
    p.add_argument("--protocol", default="bailando", choices=PROTOCOL_NAMES)
    p.add_argument("--bas-variant", default="bailando", choices=BAS_VARIANT_NAMES)
    p.add_argument("--max-frames", type=positive_int, default=GENERATED_FRAMES,
                   help="frames of each generated dance used for FID/Div (default 1200)")
    p.add_argument("--out", default=None, help="folder to write table.md and table.json")
    p.set_defaults(func=cmd_evaluate)
    return p


def _data_root(data: str | None) -> str:
    if data is None:
        from . import default_data_dir
        data = default_data_dir()
    nested = os.path.join(data, "aistpp")
    return data if os.path.isdir(os.path.join(data, "motions")) else nested


def _eval_names(ds) -> list[str]:
    names = []
    for split in EVAL_SPLITS:
        try:
            names += ds.names(split)
        except DataError:          # a folder without that split file: use the others
            continue
    if not names:
        raise DataError(f"{ds.root}: expected splits/crossmodal_test.txt or _val.txt naming the "
                        "evaluation set, found none")
    return names


def _generated_row(spec: str, names: list[str]):
    from ..data import aistpp
    if "=" not in spec:
        raise DataError(f"--generated: expected NAME=DIR, found {spec!r}")
    label, folder = spec.split("=", 1)
    missing = [n for n in names if not os.path.isfile(os.path.join(folder, n + ".pkl"))]
    if missing:
        raise DataError(f"--generated {label}: expected one pickle per evaluation sequence in "
                        f"{folder}, missing {len(missing)} (e.g. {missing[0]}.pkl)")
    return label, [aistpp.load_motion(os.path.join(folder, n + ".pkl")).joints() for n in names]


def _beats(ds, names):
    from ..audio import load_audio
    from ..metrics.beats import music_beats
    paths = [ds.music_path(n) for n in names]
    if not all(os.path.isfile(p) for p in paths):
        return None
    cache = {}
    for p in paths:
        if p not in cache:
            cache[p] = music_beats(load_audio(p, MUSIC_SR), MUSIC_SR)
    return [cache[p] for p in paths]


def cmd_evaluate(args) -> int:
    from ..data.aistpp import FPS, AISTDataset
    from ..io_utils import atomic_write_text
    from ..metrics.evaluate import evaluate
    if args.out:
        check_out_folder(args.out)           # before the metrics, which take a while
    ds = AISTDataset(_data_root(args.data))
    names = _eval_names(ds)
    generated = [_generated_row(spec, names) for spec in args.generated]   # fail early
    pool = [ds.load(n).joints() for n in ds.all_names()]
    rows = {"Ground Truth": [ds.load(n).joints() for n in names], **dict(generated)}
    beats = _beats(ds, names)
    table = evaluate(rows, pool, music_beats=beats, fps=FPS, protocol=args.protocol,
                     bas_variant=args.bas_variant, max_frames=args.max_frames,
                     caption=f"{ds.root}: pool of {len(pool)} dances, evaluation set of "
                             f"{len(names)} ({'+'.join(EVAL_SPLITS)})"
                             + ("" if beats is not None else "; no music found, no BAS"))
    print(table.to_markdown())
    if args.out:
        for name, text in (("table.md", table.to_markdown()), ("table.json", table.to_json())):
            path = os.path.join(args.out, name)
            try:
                atomic_write_text(path, text + "\n")
            except OSError as e:
                raise write_error(e, path) from None
        print(f"wrote {os.path.join(args.out, 'table.md')} and table.json")
    return 0
