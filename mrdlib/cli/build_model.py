"""``mrd build-model``: assemble the model folder ``mrd generate --model`` reads from what
``mrd train contrastive`` and ``mrd train diffusion`` wrote.

    mrd build-model --contrastive runs/c --diffusion runs/d --data DIR --out runs/model

The folder holds the contrastive model, the diffusion model, the motion graph built and pruned
from the dataset's training split (AIST++ train split; FineDance: every track outside Lodge's 20
test tracks), and a ``manifest.json`` with its checksum (files' checksums, versions, profile,
the database's fingerprint, the dataset and the music features the diffusion model reads). Library:
``build_model_folder(contrastive, diffusion, dataset, out)``.
"""
from __future__ import annotations

import argparse
import os

from ..errors import ModelError
from .args import add_dataset_options, check_out_folder

EPILOG = """examples:
  mrd build-model --contrastive runs/c --diffusion runs/d --data data_stubs/aistpp --out runs/m
  mrd build-model --contrastive runs/c --diffusion runs/d --data FineDance --dataset finedance \\
      --out runs/m
  mrd generate song.wav --model runs/m --out dance/

--out is replaced only when it is missing, empty or a model folder holding just what its
manifest.json lists.
"""


def add_build_model_parser(sub) -> None:
    p = sub.add_parser("build-model", help="assemble a model folder (graph + both models + "
                       "checksummed manifest) for `mrd generate --model`", epilog=EPILOG,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--contrastive", required=True, help="folder of `mrd train contrastive`")
    p.add_argument("--diffusion", required=True, help="folder (--out) of `mrd train diffusion`")
    add_dataset_options(p, "the AIST++ or FineDance folder the models were trained on (the "
                           "graph is built from its training split)", features=False)
    p.add_argument("--out", required=True, help="the model folder to write")
    p.add_argument("--profile", default=None, help="tiny or paper (default: the profile the "
                   "contrastive model was trained with)")
    p.set_defaults(func=cmd_build_model)


def build_model_folder(contrastive, diffusion, dataset, out, *, profile=None,
                       features: str | None = None, log=None) -> str:
    """Write the model folder ``out`` (see the module doc); returns its absolute path.

    contrastive: a ContrastiveModel or its folder; diffusion: the folder ``mrd train diffusion``
    wrote; dataset: a ``mrdlib.data.layouts.Dataset`` or a dataset folder (layout detected);
    profile: name or Profile (default: the contrastive model's, else tiny)."""
    from .. import profiles
    from ..contrastive import ContrastiveModel
    from ..course.manifest import annotate_manifest
    from ..course.pipeline import MotionRAGDiff
    from ..course.zoo import database_fingerprint, graph_database
    from ..data.features import extra_width
    from ..data.layouts import Dataset, open_dataset
    from ..diffusion.data import contrastive_music_embedder
    from ..diffusion.train import load_model
    from ..graph.stage1 import Embedder, build_graph
    log = log or (lambda *_: None)
    cm = contrastive if isinstance(contrastive, ContrastiveModel) else \
        ContrastiveModel.load(contrastive)
    dm = load_model(diffusion, candidate_encoder=cm.motion_encoder,
                    music_embedder=contrastive_music_embedder(cm))
    fusion = dm.cfg.fusion
    if (fusion.candidate_dim, fusion.emb_dim) != (cm.config.motion.channels, cm.embed_dim):
        raise ModelError(f"{diffusion}: expected a diffusion model trained with this contrastive "
                         f"model (motion tokens {cm.config.motion.channels}, embedding "
                         f"{cm.embed_dim}), found one made for {fusion.candidate_dim} and "
                         f"{fusion.emb_dim}")
    ds = dataset if isinstance(dataset, Dataset) else open_dataset(dataset)
    prof = profiles.resolve(profile if profile is not None
                            else getattr(cm, "meta", {}).get("profile"))
    names = ds.names("train")
    log(f"building the motion graph from {len(names)} {ds.label} training sequences")
    motions = graph_database([ds.load(n) for n in names])
    graph = build_graph(motions, Embedder.from_contrastive(cm), config=prof.graph)
    pipe = MotionRAGDiff(cm, graph, dm, prof, database_fingerprint(motions))
    folder = pipe.save(out)
    annotate_manifest(folder, dataset={"name": ds.name, "root": os.path.abspath(ds.root),
                                       "train_sequences": len(names)},
                      music_features={"librosa": fusion.music_dim - extra_width(fusion.music_dim),
                                      "external": extra_width(fusion.music_dim),
                                      "folder": None if not features
                                      else os.path.abspath(features)})
    log(f"model folder written to {folder} (graph: {graph_size(graph)})")
    return folder


def graph_size(graph) -> str:
    return f"{len(graph)} clips, {len(graph.edges)} edges, {graph.kept_fraction:.0%} kept"


def cmd_build_model(args) -> int:
    from ..data.layouts import open_dataset
    check_out_folder(args.out)
    if args.data is None:
        from ..errors import DataError
        raise DataError("--data: expected the dataset folder the models were trained on (the "
                        "graph is built from its training split)")
    ds = open_dataset(args.data, args.dataset)
    build_model_folder(args.contrastive, args.diffusion, ds, args.out, profile=args.profile,
                       log=print)
    return 0
