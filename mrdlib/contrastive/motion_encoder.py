"""The motion encoder of the contrastive model (paper Sec. 3.1), in MoMask's RVQ-VAE encoder shape.

Credits: the layout follows MoMask's (Guo et al. 2024) ``Encoder`` / ``Resnet1D``; written here from
the description of that architecture, not copied.

Shapes: ``B`` batch, ``W`` window frames (30 fps), ``D`` = 151 motion features, ``C`` channels,
``E`` embedding size. Architecture::

    x (B, W, 151) --translation_invariant--> standardise --> (B, D, W)
      Conv1d(D, width, 3) -> ReLU
      down_t x [ Conv1d(width, width, 4, stride 2, pad 1) -> Resnet1D(dilations 9, 3, 1) ]
      Conv1d(width, C, 3)                                  -> tokens (B, W / 4, C)   [encode_tokens]
      time-mean (+ n_moments temporal moments) -> MLP -> L2-normalise -> (B, E)      [forward]

**Translation invariance.** The 151-D vector holds the absolute root position (metres). Two
identical dances performed one metre apart must embed the same, so the encoder replaces the
horizontal root position (x, z) by its per-frame velocity (metres per frame; the first frame
repeats the second's) and keeps the root height y (crouches and jumps are part of the dance).
Contacts and 6D rotations are kept as they are (the heading is not removed: AIST++ and the
synthetic dancers face the front).

**Tiny vs paper.** ``MotionEncoderConfig.paper()`` has MoMask's sizes (W = C = 512) and the plain
time-mean head. ``tiny()`` is 32 channels wide and lets the head also read 4 temporal Fourier
moments (``EmbeddingHead``): windows of one song differ mostly in *when* things happen, which a
plain mean forgets (same data and training: held-out recall@1 about 0.1 with the plain mean,
about 0.4 with the moments, on the 24-song world; see benchmarks/contrastive.py for the final).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import torch
import torch.nn as nn
import torch.nn.functional as F

from ..errors import DataError
from ..motion import MOTION_DIM, ROOT_SLICE

#: Horizontal root axes (y-up): their positions are replaced by velocities.
HORIZONTAL_ROOT_AXES = (ROOT_SLICE.start + 0, ROOT_SLICE.start + 2)


@dataclass(frozen=True)
class MotionEncoderConfig:
    """Sizes of the MoMask-shaped encoder. ``paper()``: MoMask's published sizes."""

    width: int = 64            # W in MoMask (channels of the residual stack)
    channels: int = 64         # C, the token size (output of the last conv)
    down_t: int = 2            # stride-2 blocks: 2 -> 4x temporal downsampling
    depth: int = 3             # residual blocks per Resnet1D
    dilation_growth: int = 3   # dilations growth**k for k = depth-1..0 -> 9, 3, 1
    dropout: float = 0.2       # MoMask's Resnet1D dropout
    embed_dim: int = 64        # E
    n_moments: int = 0         # temporal moments beside the time-mean (0: the paper's head)

    @classmethod
    def tiny(cls) -> "MotionEncoderConfig":
        # Narrower than MoMask and with temporal moments in the head: what trains in ~20 s on one
        # CPU core and still tells apart windows of one song (measured, benchmarks/contrastive.py).
        return cls(width=32, channels=32, embed_dim=64, dropout=0.1, n_moments=4)

    @classmethod
    def paper(cls) -> "MotionEncoderConfig":
        return cls(width=512, channels=512, embed_dim=512, dropout=0.2, n_moments=0)


def translation_invariant(x: torch.Tensor) -> torch.Tensor:
    """(B, W, 151) motion vectors -> (B, W, 151) with the horizontal root position replaced by its
    velocity in metres per frame (frame 0 repeats frame 1's velocity). Root height, contacts and
    rotations are unchanged."""
    out = x.clone()
    for a in HORIZONTAL_ROOT_AXES:
        pos = x[..., a]
        vel = pos[..., 1:] - pos[..., :-1]
        if vel.shape[-1] == 0:
            out[..., a] = 0.0
        else:
            out[..., a] = torch.cat([vel[..., :1], vel], dim=-1)
    return out


class ResConv1DBlock(nn.Module):
    """Pre-activation residual block: x + Dropout(Conv1x1(ReLU(Conv3_dilated(ReLU(x)))))."""

    def __init__(self, channels: int, dilation: int, dropout: float):
        super().__init__()
        self.conv_dilated = nn.Conv1d(channels, channels, 3, padding=dilation, dilation=dilation)
        self.conv_1x1 = nn.Conv1d(channels, channels, 1)
        self.dropout = nn.Dropout(dropout)

    def forward(self, x: torch.Tensor) -> torch.Tensor:  # (B, C, T) -> (B, C, T)
        h = self.conv_dilated(F.relu(x))
        h = self.conv_1x1(F.relu(h))
        return x + self.dropout(h)


class Resnet1D(nn.Sequential):
    """``depth`` pre-activation residual blocks with dilations growth**(depth-1), ..., 1
    (MoMask's reverse order: 9, 3, 1 for depth 3, growth 3)."""

    def __init__(self, channels: int, depth: int, growth: int, dropout: float):
        dilations = [growth ** k for k in reversed(range(depth))]
        super().__init__(*[ResConv1DBlock(channels, d, dropout) for d in dilations])


class ConvBackbone1D(nn.Module):
    """Conv1d(in, width, 3) -> ReLU -> down_t x [stride-2 Conv1d(4) -> Resnet1D]
    -> Conv1d(width, out, 3).

    (B, in_dim, T) -> (B, out_dim, T / 2**down_t). Shared by the motion encoder and the light music
    encoder so both modalities are read by the same kind of network."""

    def __init__(self, in_dim: int, width: int, out_dim: int, down_t: int, depth: int,
                 growth: int, dropout: float):
        super().__init__()
        layers = [nn.Conv1d(in_dim, width, 3, padding=1), nn.ReLU()]
        for _ in range(down_t):
            layers += [nn.Conv1d(width, width, 4, stride=2, padding=1),
                       Resnet1D(width, depth, growth, dropout)]
        layers.append(nn.Conv1d(width, out_dim, 3, padding=1))
        self.net = nn.Sequential(*layers)
        self.factor = 2 ** down_t

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)


class EmbeddingHead(nn.Module):
    """MLP over the time-mean of a latent sequence: (B, C, T') -> (B, E) (not yet normalised).

    ``n_moments = 0`` is the paper's head (MoMask latent, time-mean, MLP). The mean forgets *when*
    things happen inside the window; with ``n_moments = k > 0`` the MLP also reads the first k
    temporal Fourier moments, mean_t z_t cos(2 pi j t / T') and mean_t z_t sin(2 pi j t / T') for
    j = 1..k: the coarse order of events (where the accent falls in the window), still independent
    of the window length."""

    def __init__(self, channels: int, embed_dim: int, n_moments: int = 0):
        super().__init__()
        self.n_moments = n_moments
        d_in = channels * (1 + 2 * n_moments)
        self.mlp = nn.Sequential(nn.Linear(d_in, channels), nn.GELU(),
                                 nn.Linear(channels, embed_dim))

    def pool(self, z: torch.Tensor) -> torch.Tensor:
        """(B, C, T') -> (B, C * (1 + 2 n_moments)): time-mean, then the Fourier moments."""
        parts = [z.mean(dim=-1)]
        if self.n_moments:
            t = torch.arange(z.shape[-1], device=z.device, dtype=z.dtype) / z.shape[-1]
            for j in range(1, self.n_moments + 1):
                parts += [(z * torch.cos(2 * math.pi * j * t)).mean(-1),
                          (z * torch.sin(2 * math.pi * j * t)).mean(-1)]
        return torch.cat(parts, dim=-1)

    def forward(self, z: torch.Tensor) -> torch.Tensor:
        return self.mlp(self.pool(z))


class MotionEncoder(nn.Module):
    """Motion window (B, W, 151) unnormalised -> L2-normalised embedding (B, E).

    Input standardisation (mean/std per feature of the translation-invariant vector, fitted on the
    training windows by ``fit_input_stats``) is stored in buffers, so the encoder takes the raw
    151-D vectors that ``Motion.to_vector`` produces."""

    def __init__(self, config: MotionEncoderConfig = MotionEncoderConfig()):
        super().__init__()
        self.config = config
        c = config
        self.backbone = ConvBackbone1D(MOTION_DIM, c.width, c.channels, c.down_t, c.depth,
                                       c.dilation_growth, c.dropout)
        self.head = EmbeddingHead(c.channels, c.embed_dim, c.n_moments)
        self.register_buffer("in_mean", torch.zeros(MOTION_DIM))
        self.register_buffer("in_std", torch.ones(MOTION_DIM))

    @property
    def downsample(self) -> int:
        """Frames per token (4 for down_t = 2)."""
        return self.backbone.factor

    def fit_input_stats(self, motion) -> "MotionEncoder":
        """Fit the input standardisation on (N, W, 151) training windows (numpy or torch)."""
        x = translation_invariant(_check_motion(motion)).reshape(-1, MOTION_DIM).double()
        self.in_mean.copy_(x.mean(0).float())
        self.in_std.copy_(x.std(0).clamp_min(1e-4).float())
        return self

    def prepare(self, x) -> torch.Tensor:
        """(B, W, 151) raw -> (B, 151, W) standardised, translation-invariant network input."""
        x = _check_motion(x).to(self.in_mean.device)
        x = (translation_invariant(x) - self.in_mean) / self.in_std
        return x.transpose(1, 2)

    def encode_tokens(self, x) -> torch.Tensor:
        """(B, W, 151) raw motion -> (B, W / 4, C) latent tokens (the pre-quantisation latent; stage
        2 uses them as the frozen candidate encoding). W must be a multiple of 4."""
        x = _check_motion(x)
        if x.shape[1] % self.downsample:
            raise DataError(f"encode_tokens: expected a window length divisible by "
                            f"{self.downsample}, found {x.shape[1]} frames")
        return self.backbone(self.prepare(x)).transpose(1, 2)

    def forward(self, x) -> torch.Tensor:
        """(B, W, 151) raw motion -> (B, E) unit-norm embedding."""
        z = self.backbone(self.prepare(x))                    # (B, C, W/4)
        return F.normalize(self.head(z), dim=-1)


def _check_motion(x) -> torch.Tensor:
    x = torch.as_tensor(x, dtype=torch.float32)
    if x.ndim != 3 or x.shape[-1] != MOTION_DIM:
        raise DataError(f"motion windows: expected (B, W, {MOTION_DIM}) 151-D motion vectors, "
                        f"found shape {tuple(x.shape)}")
    if x.shape[1] < 4:
        raise DataError(f"motion windows: expected at least 4 frames per window, "
                        f"found {x.shape[1]}")
    return x
