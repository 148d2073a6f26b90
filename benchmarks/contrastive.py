"""Benchmark of the contrastive music/motion model (paper Sec. 3.1) in the tiny profile.

Trains the course model from scratch on the tiny synthetic world and measures held-out
music -> motion retrieval against chance and against the raw-feature baseline, and the diagonal
score of the similarity matrices (Figure 3). Writes ``benchmarks/results/contrastive.json``.

    python benchmarks/contrastive.py [--profile tiny]
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")   # before torch loads OpenMP (_machine.py)

HERE = Path(__file__).resolve().parent


def machine() -> dict:
    import torch
    return {"platform": platform.platform(), "cpu_count": os.cpu_count(),
            "python": platform.python_version(), "torch": torch.__version__,
            "torch_threads_training": None}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--profile", default="tiny")
    ap.add_argument("--out", default=str(HERE / "results" / "contrastive.json"))
    args = ap.parse_args(argv)
    os.environ.setdefault("MRD_PROGRESS", "0")
    # A private cache: the figures must include training from scratch.
    os.environ["MRD_CACHE"] = tempfile.mkdtemp(prefix="mrd-bench-contrastive-")

    from mrdlib import profiles
    from mrdlib.contrastive import (
        ContrastiveConfig,
        diagonal_score,
        retrieval_metrics,
        similarity_matrix,
        train_contrastive,
    )
    from mrdlib.course import zoo
    from mrdlib.io_utils import atomic_write_text

    config = profiles.config_for(ContrastiveConfig, args.profile)
    t0 = time.perf_counter()
    data = zoo.contrastive_data(args.profile, config)
    data_seconds = time.perf_counter() - t0
    t0 = time.perf_counter()
    result = train_contrastive(config, data.train, val_windows=data.val, progress=False)
    train_seconds = time.perf_counter() - t0
    model, test = result.model, data.test

    learned = similarity_matrix(test, None, model, learned=True)
    raw = similarity_matrix(test, None, learned=False)
    m_learned, m_raw = retrieval_metrics(learned), retrieval_metrics(raw)
    figures = {
        "profile": args.profile,
        "train_seconds": round(train_seconds, 2),
        "data_seconds": round(data_seconds, 2),
        "n_train_windows": len(data.train),
        "epochs": config.train.epochs,
        "n_candidates": m_learned.n_candidates,
        "recall_at_1": m_learned.recall_at_1,
        "recall_at_5": m_learned.recall_at_5,
        "recall_at_10": m_learned.recall_at_10,
        "median_rank": m_learned.median_rank,
        "chance_at_1": m_learned.chance_at_1,
        "raw_recall_at_1": m_raw.recall_at_1,
        "raw_recall_at_5": m_raw.recall_at_5,
        "diagonal_score_learned": round(diagonal_score(learned), 4),
        "diagonal_score_raw": round(diagonal_score(raw), 4),
        "final_temperature": round(result.history["temperature"][-1], 5),
        "val_recall_at_1_curve": result.history["val_recall_at_1"],
        "machine": {**machine(), "torch_threads_training": config.train.threads},
    }
    os.makedirs(os.path.dirname(args.out), exist_ok=True)
    atomic_write_text(args.out, json.dumps(figures, indent=1) + "\n")
    print(json.dumps({k: v for k, v in figures.items()
                      if k not in ("machine", "val_recall_at_1_curve")}, indent=1))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
