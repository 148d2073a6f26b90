"""``mrd train diffusion``: train stage 2 (wired into ``mrdlib.cli`` by
``add_train_diffusion_parser``).

    mrd train diffusion --profile tiny                      # the synthetic world, CPU
    mrd train diffusion --data DIR --contrastive C --out D --model-out M
    accelerate launch -m mrdlib train diffusion --profile paper --data DIR --contrastive C --out OUT

With ``--data`` a dataset is read in its own layout (AIST++ or FineDance, detected or named by
``--dataset``; its training split); the contrastive model then comes from ``--contrastive`` (a
folder saved by ``mrd train contrastive``). ``--model-out M`` then assembles the model folder
``mrd generate --model M`` reads (as ``mrd build-model`` does). ``--features DIR``: precomputed
music features beside the 35 librosa ones; the model's ``music_dim`` becomes 35 + D and is saved
in its config.
"""
from __future__ import annotations

import argparse
import dataclasses
import os

from ..errors import DataError
from .args import add_dataset_options, check_out_folder, positive_int

EPILOG = """examples:
  mrd train diffusion --data data_stubs/aistpp --contrastive runs/c --out runs/d --model-out runs/m
  mrd train diffusion --data FineDance --dataset finedance --contrastive runs/c --out runs/d
  mrd train diffusion --profile paper --data AIST --features AIST/jukebox_feats \\
      --contrastive runs/c --out runs/d --model-out runs/m
"""


def add_train_diffusion_parser(train_subparsers) -> argparse.ArgumentParser:
    p = train_subparsers.add_parser("diffusion", help="train the stage-2 diffusion model",
                                    epilog=EPILOG,
                                    formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--profile", default=None, help="tiny (default) or paper")
    add_dataset_options(p, "AIST++ or FineDance folder in its own layout (default: the "
                           "synthetic world)")
    p.add_argument("--contrastive", default=None,
                   help="saved contrastive model folder (with --data)")
    p.add_argument("--out", default=None,
                   help="output folder (default: <cache>/runs/diffusion-<profile>)")
    p.add_argument("--model-out", default=None, metavar="M",
                   help="also write the model folder for `mrd generate --model M` (with --data): "
                        "the graph of the training split, both models, a manifest of checksums")
    p.add_argument("--steps", type=positive_int, default=None,
                   help="training steps (default: the profile's)")
    p.add_argument("--batch-size", type=positive_int, default=None,
                   help="training batch size (default: the profile's)")
    p.add_argument("--no-retrieval", action="store_true", help="train the diffusion-only baseline")
    p.add_argument("--resume", action="store_true", help="continue from the checkpoint in --out")
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=cmd_train_diffusion)
    return p


def cmd_train_diffusion(args) -> int:
    from .. import profiles
    from ..contrastive import ContrastiveModel
    from ..course import zoo
    from ..data.windows import paired_windows
    from ..diffusion.data import contrastive_music_embedder, training_data
    from ..diffusion.model import seeded_model
    from ..diffusion.train import train

    features = getattr(args, "features", None)
    model_out = getattr(args, "model_out", None)
    for opt, value in (("--out", args.out), ("--model-out", model_out)):
        if value:
            check_out_folder(value, opt)     # before the training, which takes a while
    prof = profiles.resolve(args.profile)
    name = prof.name
    extra = 0
    ds = None
    if args.data:
        if not args.contrastive:
            raise DataError("--data needs --contrastive FOLDER (a contrastive model trained on "
                            "that data)")
        from ..data.layouts import open_dataset
        cm = ContrastiveModel.load(args.contrastive)
        if features:
            from ..data.features import require_audio_encoder
            require_audio_encoder(cm.music_input)
        ds = open_dataset(args.data, getattr(args, "dataset", None))
        items = ds.items("train")
        windows = paired_windows(items, cm.config.window_s, cm.config.stride_s,
                                 with_audio=cm.config.music.kind == "spectrogram")
        if features:
            from ..data.features import attach
            windows, extra = attach(windows, ds, items, features)
    else:
        for opt, value in (("--dataset", getattr(args, "dataset", None)), ("--features", features),
                           ("--model-out", model_out)):
            if value is not None:
                raise DataError(f"{opt}: expected --data DIR beside it (the course model of the "
                                f"synthetic world is cached, not assembled)")
        cm = zoo.contrastive(prof)
        windows = zoo.contrastive_data(prof).train
    cfg = zoo.diffusion_config(prof, cm, windows.window, retrieval=not args.no_retrieval)
    if extra:
        cfg = dataclasses.replace(cfg, fusion=dataclasses.replace(
            cfg.fusion, music_dim=windows.music.shape[-1]))
    tcfg = prof.diffusion_train
    changes = {k: v for k, v in (("steps", args.steps),
                                 ("batch_size", getattr(args, "batch_size", None)))
               if v is not None}
    if changes:
        tcfg = dataclasses.replace(tcfg, **changes)
    data, norm, mu, sd = training_data(windows, cm, cfg.fusion.n_candidates,
                                       retrieval=cfg.retrieval)
    model = seeded_model(tcfg.seed, cfg, norm, music_mean=mu, music_std=sd).attach(
        cm.motion_encoder, contrastive_music_embedder(cm))
    out = args.out or os.path.join(zoo.cache_dir(), "runs", f"diffusion-{name}")
    import torch
    from accelerate import Accelerator
    acc = Accelerator(cpu=not torch.cuda.is_available())    # no GPU: CPU processes, gloo
    train(model, data, tcfg, out_dir=out, resume=args.resume, accelerator=acc,
          progress=not args.no_progress)
    print(f"diffusion model ({'diffusion-only' if args.no_retrieval else 'retrieval'}, "
          f"music_dim {cfg.fusion.music_dim}) written to {out}")
    if model_out and acc.is_main_process:
        from .build_model import build_model_folder
        build_model_folder(cm, out, ds, model_out, profile=prof,
                           features=features, log=print)
    return 0
