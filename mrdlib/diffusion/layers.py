"""Building blocks shared by the denoiser and the fusion network (paper Sec. 3.3; EDGE's shapes).

- ``sinusoidal_embedding``: the transformer's sin/cos code of a scalar (timestep or frame index).
- ``rotary``: rotary position embedding (Su et al. 2021) applied to queries and keys.
- ``Attention``: multi-head attention that can hand back its weights (notebook 07 draws them).
- ``FeedForward``, ``film_modulate``: EDGE's FF block and FiLM ``(1 + scale) * y + shift``.

Shapes: ``B`` batch, ``N``/``M`` query/key tokens, ``d`` width, ``H`` heads.
Credit: the layer layout follows EDGE (Tseng et al. 2023, ``model/model.py``); code written anew.
"""
from __future__ import annotations

import math

import torch
from torch import nn


def sinusoidal_embedding(x: torch.Tensor, dim: int, max_period: float = 10000.0) -> torch.Tensor:
    """(...,) scalars -> (..., dim) ``[sin(x w_i), cos(x w_i)]``,
    ``w_i = max_period^(-i / (dim/2))``."""
    half = dim // 2
    freqs = torch.exp(-math.log(max_period)
                      * torch.arange(half, device=x.device, dtype=torch.float32) / half)
    angles = x.float()[..., None] * freqs
    emb = torch.cat([angles.sin(), angles.cos()], dim=-1)
    if dim % 2:
        emb = torch.cat([emb, torch.zeros_like(emb[..., :1])], dim=-1)
    return emb


def _rotate_half(x: torch.Tensor) -> torch.Tensor:
    x1, x2 = x.chunk(2, dim=-1)
    return torch.cat([-x2, x1], dim=-1)


def rotary(x: torch.Tensor, positions: torch.Tensor, base: float = 10000.0) -> torch.Tensor:
    """Rotate (B, H, N, dh) queries or keys by angle ``pos * base^(-2i/dh)`` per channel pair, so
    ``q_m . k_n`` depends only on ``m - n`` (relative positions, EDGE's self-attention)."""
    dh = x.shape[-1]
    inv = base ** (-torch.arange(0, dh, 2, device=x.device, dtype=torch.float32) / dh)
    ang = positions.float()[:, None] * inv                       # (N, dh/2)
    ang = torch.cat([ang, ang], dim=-1)                          # (N, dh)
    return x * ang.cos().to(x.dtype) + _rotate_half(x) * ang.sin().to(x.dtype)


class Attention(nn.Module):
    """Multi-head attention ``softmax(Q K^T / sqrt(dh)) V`` with optional rotary positions.

    forward(x (B, N, d), context (B, M, d) or None) -> (B, N, d); with ``return_weights=True`` also
    the (B, H, N, M) attention weights.
    """

    def __init__(self, d: int, heads: int, dropout: float = 0.0, use_rotary: bool = False):
        super().__init__()
        if d % heads:
            raise ValueError(f"Attention: width d={d} must be divisible by heads={heads}")
        self.heads, self.use_rotary = heads, use_rotary
        self.to_q = nn.Linear(d, d)
        self.to_kv = nn.Linear(d, 2 * d)
        self.out = nn.Linear(d, d)
        self.dropout = nn.Dropout(dropout)

    def forward(self, x, context=None, return_weights: bool = False):
        context = x if context is None else context
        B, N, d = x.shape
        H = self.heads
        q = self.to_q(x).view(B, N, H, d // H).transpose(1, 2)               # (B, H, N, dh)
        k, v = self.to_kv(context).view(B, context.shape[1], 2, H, d // H).permute(2, 0, 3, 1, 4)
        if self.use_rotary:
            q = rotary(q, torch.arange(N, device=x.device))
            k = rotary(k, torch.arange(k.shape[2], device=x.device))
        if not return_weights:  # fused kernel, same maths
            p = self.dropout.p if self.training else 0.0
            y = nn.functional.scaled_dot_product_attention(q, k, v, dropout_p=p)
            return self.out(y.transpose(1, 2).reshape(B, N, d))
        w = torch.softmax(q @ k.transpose(-1, -2) / math.sqrt(d // H), dim=-1)  # (B, H, N, M)
        y = (self.dropout(w) @ v).transpose(1, 2).reshape(B, N, d)
        return self.out(y), w


class FeedForward(nn.Sequential):
    """Linear(d, ff) -> GELU -> Dropout -> Linear(ff, d)."""

    def __init__(self, d: int, ff: int, dropout: float = 0.0):
        super().__init__(nn.Linear(d, ff), nn.GELU(), nn.Dropout(dropout), nn.Linear(ff, d))


def film_modulate(y: torch.Tensor, scale: torch.Tensor, shift: torch.Tensor) -> torch.Tensor:
    """FiLM: ``(1 + scale) * y + shift``; y (B, N, d), scale/shift (B, d)."""
    return (1 + scale[:, None]) * y + shift[:, None]
