"""The denoiser in EDGE's shape (paper Sec. 3.3; Tseng et al. 2023, Fig. 2):

    x_t (B, T, 151) --Linear--> (B, T, d)
    t --sinusoidal--> MLP --> FiLM vector f (B, d)  +  2 time tokens appended to the memory
    f <- f + Linear(pooled conditions)
    L x [ self-attention (rotary) | cross-attention to the memory | feed-forward ],
         each pre-LayerNorm, FiLM-modulated ``(1 + scale) * y + shift`` and residual
    --Linear--> x0_hat (B, T, 151)   (the network predicts the clean motion x_0)

``Denoiser.forward(x_t, t, memory, film)`` knows no betas and no music: ``memory`` (B, M, d) and
``film`` (B, d) come from the fusion network.
"""
from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from ..motion import MOTION_DIM
from .layers import Attention, FeedForward, film_modulate, sinusoidal_embedding


@dataclass(frozen=True)
class DenoiserConfig:
    d: int = 64                 # EDGE: 512
    layers: int = 2             # EDGE: 8
    heads: int = 4              # EDGE: 8
    ff: int = 128               # EDGE: 1024
    dropout: float = 0.0        # EDGE: 0.1
    motion_dim: int = MOTION_DIM

    @classmethod
    def tiny(cls) -> "DenoiserConfig":
        return cls()

    @classmethod
    def paper(cls) -> "DenoiserConfig":
        return cls(d=512, layers=8, heads=8, ff=1024, dropout=0.1)


class FiLM(nn.Module):
    """f (B, d) -> (scale, shift), each (B, d): Mish -> Linear(d, 2d) (EDGE's DenseFiLM)."""

    def __init__(self, d: int):
        super().__init__()
        self.net = nn.Sequential(nn.Mish(), nn.Linear(d, 2 * d))

    def forward(self, f):
        return self.net(f).chunk(2, dim=-1)


class DecoderLayer(nn.Module):
    """Self-attention, cross-attention, feed-forward; each ``x <- x + FiLM(block(LN(x)))``."""

    def __init__(self, cfg: DenoiserConfig):
        super().__init__()
        d = cfg.d
        self.norms = nn.ModuleList([nn.LayerNorm(d) for _ in range(3)])
        self.self_attn = Attention(d, cfg.heads, cfg.dropout, use_rotary=True)
        self.cross_attn = Attention(d, cfg.heads, cfg.dropout)
        self.ff = FeedForward(d, cfg.ff, cfg.dropout)
        self.films = nn.ModuleList([FiLM(d) for _ in range(3)])
        self.drop = nn.Dropout(cfg.dropout)

    def forward(self, x, memory, f):
        blocks = (lambda y: self.self_attn(y), lambda y: self.cross_attn(y, memory), self.ff)
        for norm, block, film in zip(self.norms, blocks, self.films):
            scale, shift = film(f)
            x = x + film_modulate(self.drop(block(norm(x))), scale, shift)
        return x


class Denoiser(nn.Module):
    """x0-predicting transformer. forward(x_t (B, T, D), t (B,) long, memory (B, M, d),
    film (B, d)) -> x0_hat (B, T, D)."""

    def __init__(self, cfg: DenoiserConfig):
        super().__init__()
        self.cfg = cfg
        d = cfg.d
        self.input = nn.Linear(cfg.motion_dim, d)
        self.time_mlp = nn.Sequential(nn.Linear(d, 4 * d), nn.Mish())
        self.to_film = nn.Linear(4 * d, d)
        self.to_time_tokens = nn.Linear(4 * d, 2 * d)
        self.cond_to_film = nn.Sequential(nn.LayerNorm(d), nn.Linear(d, d), nn.SiLU(),
                                          nn.Linear(d, d))
        self.layers = nn.ModuleList([DecoderLayer(cfg) for _ in range(cfg.layers)])
        self.norm_out = nn.LayerNorm(d)
        self.output = nn.Linear(d, cfg.motion_dim)

    def forward(self, x_t, t, memory, film):
        if x_t.dim() != 3 or x_t.shape[-1] != self.cfg.motion_dim:
            raise ValueError(f"Denoiser: expected x_t of shape (B, T, {self.cfg.motion_dim}), "
                             f"found {tuple(x_t.shape)}")
        B = x_t.shape[0]
        t_hidden = self.time_mlp(sinusoidal_embedding(t, self.cfg.d))              # (B, 4d)
        f = self.to_film(t_hidden) + self.cond_to_film(film)                       # (B, d)
        time_tokens = self.to_time_tokens(t_hidden).view(B, 2, self.cfg.d)         # (B, 2, d)
        memory = torch.cat([memory, time_tokens], dim=1)                           # (B, M + 2, d)
        x = self.input(x_t)
        for layer in self.layers:
            x = layer(x, memory, f)
        return self.output(self.norm_out(x))
