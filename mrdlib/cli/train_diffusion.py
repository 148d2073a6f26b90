"""``mrd train diffusion``: train stage 2 (wired into ``mrdlib.cli`` by
``add_train_diffusion_parser``).

    mrd train diffusion --profile tiny                      # the synthetic world, CPU
    accelerate launch -m mrdlib train diffusion --profile paper --data DIR --contrastive C --out OUT

With ``--data`` an AIST++ folder is read (``mrdlib.data.aistpp.AISTDataset``, train split); the
contrastive model then comes from ``--contrastive`` (a folder saved by ``mrd train contrastive``).
"""
from __future__ import annotations

import argparse
import dataclasses
import os

from ..errors import DataError
from .args import check_out_folder, positive_int


def add_train_diffusion_parser(train_subparsers) -> argparse.ArgumentParser:
    p = train_subparsers.add_parser("diffusion", help="train the stage-2 diffusion model")
    p.add_argument("--profile", default=None, help="tiny (default) or paper")
    p.add_argument("--data", default=None, help="AIST++ folder (default: the synthetic world)")
    p.add_argument("--contrastive", default=None,
                   help="saved contrastive model folder (with --data)")
    p.add_argument("--out", default=None,
                   help="output folder (default: <cache>/runs/diffusion-<profile>)")
    p.add_argument("--steps", type=positive_int, default=None,
                   help="training steps (default: the profile's)")
    p.add_argument("--no-retrieval", action="store_true", help="train the diffusion-only baseline")
    p.add_argument("--resume", action="store_true", help="continue from the checkpoint in --out")
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=cmd_train_diffusion)
    return p


def _aist_items(root: str, split: str):
    from ..data.aistpp import paired_items
    return paired_items(root, split)


def cmd_train_diffusion(args) -> int:
    from .. import profiles
    from ..contrastive import ContrastiveModel
    from ..course import zoo
    from ..data.windows import paired_windows
    from ..diffusion.data import contrastive_music_embedder, training_data
    from ..diffusion.model import seeded_model
    from ..diffusion.train import train

    if args.out:
        check_out_folder(args.out)           # before the training, which takes a while
    prof = profiles.resolve(args.profile)
    name = prof.name
    if args.data:
        if not args.contrastive:
            raise DataError("--data needs --contrastive FOLDER (a contrastive model trained on "
                            "that data)")
        cm = ContrastiveModel.load(args.contrastive)
        windows = paired_windows(_aist_items(args.data, "train"), cm.config.window_s,
                                 cm.config.stride_s,
                                 with_audio=cm.config.music.kind == "spectrogram")
    else:
        cm = zoo.contrastive(prof)
        windows = zoo.contrastive_data(prof).train
    cfg = zoo.diffusion_config(prof, cm, windows.window, retrieval=not args.no_retrieval)
    tcfg = prof.diffusion_train
    if args.steps is not None:
        tcfg = dataclasses.replace(tcfg, steps=args.steps)
    data, norm, mu, sd = training_data(windows, cm, cfg.fusion.n_candidates,
                                       retrieval=cfg.retrieval)
    model = seeded_model(tcfg.seed, cfg, norm, music_mean=mu, music_std=sd).attach(
        cm.motion_encoder, contrastive_music_embedder(cm))
    out = args.out or os.path.join(zoo.cache_dir(), "runs", f"diffusion-{name}")
    from accelerate import Accelerator
    acc = Accelerator()
    train(model, data, tcfg, out_dir=out, resume=args.resume, accelerator=acc,
          progress=not args.no_progress)
    print(f"diffusion model ({'diffusion-only' if args.no_retrieval else 'retrieval'}) "
          f"written to {out}")
    return 0
