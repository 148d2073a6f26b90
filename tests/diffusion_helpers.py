"""Tiny random stand-ins shared by tests/test_diffusion_*.py (no other module needed)."""
from __future__ import annotations

import numpy as np
import torch
from torch import nn

from mrdlib.diffusion import (
    DenoiserConfig,
    DiffusionConfig,
    DiffusionModel,
    FusionConfig,
    TrainingData,
)
from mrdlib.motion import Motion, MotionNormalizer

torch.set_num_threads(1)   # the test machine is shared; one thread is the fastest here
W = 16


class ConvEncoder(nn.Module):
    """Stand-in for the frozen contrastive motion encoder: (B, W, 151) -> (B, W/4, C)."""

    def __init__(self, C=8):
        super().__init__()
        torch.manual_seed(0)
        self.conv = nn.Conv1d(151, C, 4, stride=4)

    def encode_tokens(self, x):
        return self.conv(x.transpose(1, 2)).transpose(1, 2)


def tiny_config(**changes) -> DiffusionConfig:
    fusion = FusionConfig(d=16, heads=2, layers=1, ff=32, candidate_dim=8, n_candidates=2,
                          emb_dim=4)
    den = DenoiserConfig(d=16, layers=1, heads=2, ff=32)
    kw = dict(window=W, n_train_steps=20, sample_steps=5, fusion=fusion, denoiser=den)
    kw.update(changes)
    return DiffusionConfig(**kw)


def random_motion(T, seed=0) -> Motion:
    rng = np.random.default_rng(seed)
    rot = 0.3 * np.cumsum(rng.normal(scale=0.05, size=(T, 24, 3)), axis=0)
    root = np.cumsum(rng.normal(scale=0.01, size=(T, 3)), axis=0) + [0, 0.9, 0]
    return Motion(rot, root, 30)


def tiny_model(seed=0, **changes) -> DiffusionModel:
    torch.manual_seed(seed)
    vec = np.concatenate([random_motion(64, s).to_vector() for s in range(3)])
    norm = MotionNormalizer().fit(vec)
    model = DiffusionModel(tiny_config(**changes), norm, music_mean=np.zeros(35),
                           music_std=np.ones(35))
    return model.attach(ConvEncoder(), lambda m: np.ones((len(m), 4), np.float32) / 2)


def random_conds(B, seed=0, model=None):
    g = torch.Generator().manual_seed(seed)
    return {"music": torch.randn(B, W, 35, generator=g), "beats": torch.rand(B, W, 3, generator=g),
            "candidates": torch.randn(B, 2, W // 4, 8, generator=g),
            "music_emb": torch.randn(B, 4, generator=g)}


def random_data(model, N=12, seed=0) -> TrainingData:
    vec = np.stack([random_motion(W, seed + i).to_vector() for i in range(N)])
    c = random_conds(N, seed)
    return TrainingData(torch.as_tensor(model.normalizer.transform(vec)).float(), c["music"],
                        c["beats"], c["candidates"], c["music_emb"], np.arange(N))
