"""``mrd train contrastive``: train the contrastive music/motion model (paper Sec. 3.1).

    mrd train contrastive                          the course model into the cache (tiny profile)
    mrd train contrastive --data AIST --out runs/c               AIST++ layout (detected)
    mrd train contrastive --data FINEDANCE --dataset finedance --out runs/c
    accelerate launch -m mrdlib train contrastive --profile paper --data DIR --out runs/c

``--data`` is a dataset in its own layout: AIST++ (``motions/*.pkl``, ``wav/*.wav``,
``splits/``; train split, val split for the curve, test split for the recall printed) or
FineDance (``motion/*.npy``, ``music_wav/*.wav``; every track outside Lodge's 20 test tracks
trains, the test tracks are held out). Without it the profile's synthetic world is used and the
model goes to the course cache, exactly as ``mrdlib.course.zoo.contrastive`` would train it.
``--features DIR`` (precomputed music features) is checked against the data here so that a bad
folder fails before training; the contrastive model itself reads the audio (paper profile), the
features enter stage 2 only (``mrdlib.data.features``).
"""
from __future__ import annotations

import os
from pathlib import Path

from ..errors import DataError
from .args import add_dataset_options, check_out_folder, non_negative_int, positive_int

EPILOG = """examples:
  mrd train contrastive --data data_stubs/aistpp --out runs/c
  mrd train contrastive --data FineDance --dataset finedance --out runs/c --epochs 30
  mrd train contrastive --profile paper --data AIST --features AIST/jukebox_feats --out runs/c
"""


def add_train_contrastive_parser(subparsers) -> None:
    """Register ``contrastive`` under the ``mrd train`` sub-commands."""
    import argparse
    p = subparsers.add_parser("contrastive", help="the contrastive music/motion model (Sec. 3.1)",
                              epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--profile", default=None, help="tiny (default, or $MRD_PROFILE) or paper")
    add_dataset_options(p, "AIST++ or FineDance folder in its own layout; default: the "
                           "synthetic world")
    p.add_argument("--out", default=None,
                   help="output folder (with --data; default runs/contrastive-PROFILE)")
    p.add_argument("--epochs", type=positive_int, default=None,
                   help="override the profile's epochs")
    p.add_argument("--batch-size", type=positive_int, default=None,
                   help="override the profile's batch size")
    p.add_argument("--rvq-epochs", type=non_negative_int, default=None,
                   help="override the RVQ-VAE pre-training epochs of the motion encoder (0: none)")
    p.add_argument("--max-windows", type=positive_int, default=None,
                   help="train on the first N training windows only (a quick check of a setup)")
    p.add_argument("--resume", action="store_true", help="continue from OUT/checkpoints")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_train_contrastive)


def _windows(items, config, stride_s, one_per_music: bool):
    from ..data.windows import paired_windows
    ws = paired_windows(items, config.window_s, stride_s,
                        with_audio=config.music.kind == "spectrogram")
    return ws.one_per_music() if one_per_music else ws


def cmd_train_contrastive(args) -> int:
    from .. import profiles
    from ..contrastive import retrieval_metrics, similarity_matrix, train_contrastive
    from ..course import zoo

    if args.out:
        check_out_folder(args.out)           # before the training, which takes a while
    prof = profiles.resolve(args.profile)
    name = prof.name
    config = prof.contrastive
    changes = {k: v for k, v in (("epochs", args.epochs), ("batch_size", args.batch_size))
               if v is not None}
    if changes:
        config = config.replace(train=changes)
    if args.rvq_epochs is not None:
        config = config.replace(rvq={"epochs": args.rvq_epochs})
    progress = False if args.no_progress else None
    if args.data is None:
        for opt in ("dataset", "features", "max_windows"):
            if getattr(args, opt, None) is not None:
                raise DataError(f"--{opt.replace('_', '-')}: expected --data DIR beside it (the "
                                f"synthetic world takes no {opt.replace('_', ' ')})")
        model = zoo.contrastive(prof, config=config, progress=progress)
        test = zoo.contrastive_data(prof, config).test
        got = zoo.OBTAINED[-1] if zoo.OBTAINED else {}
        if got.get("folder") is not None and Path(got["folder"]).parent == zoo.SHIPPED_DIR:
            where = (f"{got['folder']}: the shipped course model, not trained (set "
                     f"{zoo.COURSE_MODELS_ENV}=train to train it into {zoo.cache_dir()})")
        else:
            where = "the course cache " + str(zoo.cache_dir())
    else:
        from ..data.layouts import open_dataset
        ds = open_dataset(args.data, args.dataset)
        if args.features:
            from ..data.features import require_audio_encoder
            require_audio_encoder(config.music.kind)
        train_items = ds.items("train")
        if args.features:               # stage 2 will read them: fail now, not after training
            from ..data.features import FeatureFolder, item_lengths
            ff = FeatureFolder(args.features)
            for it in train_items:
                ff.load(ds.feature_keys(it.name), item_lengths(it))
        train = _windows(train_items, config, config.stride_s, False)
        if args.max_windows is not None and args.max_windows < len(train):
            import numpy as np
            train = train.subset(np.arange(args.max_windows))
        val_items = ds.items("val") if ds.names("val") else None
        val = None if val_items is None else _windows(val_items, config, config.window_s, True)
        test = _windows(ds.items("test"), config, config.window_s, True)
        out = args.out or os.path.join("runs", f"contrastive-{name}")
        result = train_contrastive(config, train, val_windows=val, progress=progress,
                                   checkpoint_dir=os.path.join(out, "checkpoints"),
                                   resume=args.resume)
        model = result.model
        from accelerate import PartialState
        if PartialState().is_main_process:
            model.save(out, meta={"history": result.history, "profile": name,
                                  "dataset": ds.name, "data": os.path.abspath(ds.root),
                                  "features": None if not args.features
                                  else os.path.abspath(args.features)})
        where = f"{out} ({ds.label}, {len(train)} training windows)"
    m = retrieval_metrics(similarity_matrix(test, None, model))
    print(f"contrastive model ({name}) in {where}")
    print(f"held-out music->motion: recall@1 {m.recall_at_1:.3f} recall@5 {m.recall_at_5:.3f} "
          f"(chance@1 {m.chance_at_1:.3f}, {m.n_candidates} candidates)")
    return 0
