"""``mrd train contrastive``: train the contrastive music/motion model (paper Sec. 3.1).

    mrd train contrastive                          the course model into the cache (tiny profile)
    mrd train contrastive --profile paper --data DIR --out runs/contrastive [--resume]
    accelerate launch -m mrdlib train contrastive --profile paper --data DIR --out runs/c

``--data`` is an AIST++-format folder (``motions/*.pkl``, ``wav/*.wav``, ``splits/``), the real
dataset or ``data_stubs/aistpp``. Without it the profile's synthetic world is used and the model
goes to the course cache, exactly as ``mrdlib.course.zoo.contrastive`` would train it.
"""
from __future__ import annotations

import os

from .args import check_out_folder, positive_int


def add_train_contrastive_parser(subparsers) -> None:
    """Register ``contrastive`` under the ``mrd train`` sub-commands."""
    p = subparsers.add_parser("contrastive", help="the contrastive music/motion model (Sec. 3.1)")
    p.add_argument("--profile", default=None, help="tiny (default, or $MRD_PROFILE) or paper")
    p.add_argument("--data", default=None,
                   help="AIST++-format folder; default: the synthetic world")
    p.add_argument("--out", default=None,
                   help="output folder (with --data; default runs/contrastive-PROFILE)")
    p.add_argument("--epochs", type=positive_int, default=None,
                   help="override the profile's epochs")
    p.add_argument("--resume", action="store_true", help="continue from OUT/checkpoints")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_train_contrastive)


def _aistpp_items(root: str, split: str):
    from ..data.aistpp import paired_items
    return paired_items(root, split)


def cmd_train_contrastive(args) -> int:
    from .. import profiles
    from ..contrastive import retrieval_metrics, similarity_matrix, train_contrastive
    from ..course import zoo
    from ..data.windows import paired_windows

    if args.out:
        check_out_folder(args.out)           # before the training, which takes a while
    prof = profiles.resolve(args.profile)
    name = prof.name
    config = prof.contrastive
    if args.epochs is not None:
        config = config.replace(train={"epochs": args.epochs})
    progress = False if args.no_progress else None
    if args.data is None:
        model = zoo.contrastive(prof, config=config, progress=progress)
        test = zoo.contrastive_data(prof, config).test
        where = "the course cache " + str(zoo.cache_dir())
    else:
        with_audio = config.music.kind == "spectrogram"
        train = paired_windows(_aistpp_items(args.data, "train"), config.window_s, config.stride_s,
                               with_audio=with_audio)
        val = paired_windows(_aistpp_items(args.data, "val"), config.window_s, config.window_s,
                             with_audio=with_audio).one_per_music()
        test = paired_windows(_aistpp_items(args.data, "test"), config.window_s, config.window_s,
                              with_audio=with_audio).one_per_music()
        out = args.out or os.path.join("runs", f"contrastive-{name}")
        result = train_contrastive(config, train, val_windows=val, progress=progress,
                                   checkpoint_dir=os.path.join(out, "checkpoints"),
                                   resume=args.resume)
        model = result.model
        from accelerate import PartialState
        if PartialState().is_main_process:
            model.save(out, meta={"history": result.history, "profile": name,
                                  "data": os.path.abspath(args.data)})
        where = out
    m = retrieval_metrics(similarity_matrix(test, None, model))
    print(f"contrastive model ({name}) in {where}")
    print(f"held-out music->motion: recall@1 {m.recall_at_1:.3f} recall@5 {m.recall_at_5:.3f} "
          f"(chance@1 {m.chance_at_1:.3f}, {m.n_candidates} candidates)")
    return 0
