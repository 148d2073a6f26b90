"""Residual vector quantisation (RVQ-VAE) pre-training of the motion encoder (paper Sec. 3.1:
the motion encoder is pre-trained as MoMask's residual VQ-VAE before contrastive fine-tuning).

Credits: MoMask (Guo et al. 2024) for the recipe (EMA codebooks, dead-code reset, quantizer dropout,
commitment 0.02, SmoothL1 reconstruction); written from that description.

Glossary: ``N`` latent vectors, ``C`` their size, ``K`` codes per codebook, ``Q`` quantizers.
Residual quantisation: r_0 = z; for q = 1..Q: e_q = nearest code of r_{q-1}; r_q = r_{q-1} - e_q;
z_hat = sum_q e_q. Codebooks are not trained by gradients but by exponential moving averages of
the vectors assigned to each code; a code nobody uses for a while ("dead") is moved onto a random
current input.
"""
from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn as nn
import torch.nn.functional as F

from ..motion import MOTION_DIM
from .motion_encoder import MotionEncoder, Resnet1D


@dataclass(frozen=True)
class RVQConfig:
    """RVQ-VAE pre-training. ``epochs = 0`` skips it (the tiny default)."""

    n_quantizers: int = 2
    codebook_size: int = 32
    decay: float = 0.99              # EMA decay of the codebooks
    commitment: float = 0.02         # beta in  L = L_rec + beta ||z - sg(z_hat)||^2
    quantizer_dropout: float = 0.2   # probability of training with a random prefix of quantizers
    dead_threshold: float = 1.0      # EMA usage below this -> code is reset
    epochs: int = 0
    lr: float = 2e-4
    batch_size: int = 64

    @classmethod
    def tiny(cls) -> "RVQConfig":
        return cls()

    @classmethod
    def paper(cls) -> "RVQConfig":
        return cls(n_quantizers=6, codebook_size=512, epochs=50, batch_size=256)


class EMACodebook(nn.Module):
    """One codebook of K codes of size C, updated by EMA (no gradient reaches it)."""

    def __init__(self, codebook_size: int, dim: int, decay: float, dead_threshold: float,
                 seed: int = 0):
        super().__init__()
        self.decay, self.dead_threshold = decay, dead_threshold
        g = torch.Generator().manual_seed(seed)
        self.register_buffer("codes", torch.randn(codebook_size, dim, generator=g))
        self.register_buffer("usage", torch.ones(codebook_size))         # EMA of assignment counts
        self.register_buffer("code_sum", self.codes.clone())              # EMA of assigned vectors
        self.register_buffer("n_updates", torch.zeros((), dtype=torch.long))

    def nearest(self, z: torch.Tensor) -> torch.Tensor:
        """(N, C) -> (N,) index of the nearest code (squared Euclidean distance)."""
        d = (z.pow(2).sum(1, keepdim=True) - 2 * z @ self.codes.T + self.codes.pow(2).sum(1)[None])
        return d.argmin(dim=1)

    @torch.no_grad()
    def update(self, z: torch.Tensor, idx: torch.Tensor) -> int:
        """EMA update with the vectors ``z`` (N, C) assigned to codes ``idx`` (N,); then reset dead
        codes onto random rows of ``z``. Returns the number of codes reset."""
        onehot = F.one_hot(idx, self.codes.shape[0]).type_as(z)          # (N, K)
        self.usage.mul_(self.decay).add_(onehot.sum(0), alpha=1 - self.decay)
        self.code_sum.mul_(self.decay).add_(onehot.T @ z, alpha=1 - self.decay)
        self.codes.copy_(self.code_sum / self.usage.clamp_min(1e-5)[:, None])
        self.n_updates += 1
        dead = self.usage < self.dead_threshold
        n_dead = int(dead.sum())
        if n_dead:
            g = torch.Generator().manual_seed(int(self.n_updates))      # deterministic resets
            pick = torch.randint(len(z), (n_dead,), generator=g)
            self.codes[dead] = z[pick]
            self.code_sum[dead] = z[pick]
            self.usage[dead] = 1.0
        return n_dead

    def forward(self, z: torch.Tensor):
        """(N, C) -> (quantised (N, C), indices (N,)); updates the codebook in training mode."""
        idx = self.nearest(z)
        if self.training:
            self.update(z.detach(), idx)
        return self.codes[idx], idx


class ResidualVQ(nn.Module):
    """Q codebooks applied to successive residuals. forward: (B, C, T) -> (z_hat, indices (B, T, Q),
    commitment loss), with the straight-through estimator z + sg(z_hat - z)."""

    def __init__(self, dim: int, config: RVQConfig = RVQConfig(), seed: int = 0):
        super().__init__()
        self.config = config
        self.codebooks = nn.ModuleList(
            EMACodebook(config.codebook_size, dim, config.decay, config.dead_threshold, seed + q)
            for q in range(config.n_quantizers))

    def forward(self, z: torch.Tensor, generator: torch.Generator | None = None):
        b, c, t = z.shape
        flat = z.transpose(1, 2).reshape(-1, c)                           # (B*T, C)
        n_active = len(self.codebooks)
        if self.training and self.config.quantizer_dropout > 0 and generator is not None:
            if torch.rand((), generator=generator) < self.config.quantizer_dropout:
                n_active = int(torch.randint(1, len(self.codebooks) + 1, (), generator=generator))
        residual, z_hat, indices, commit = flat, torch.zeros_like(flat), [], flat.new_zeros(())
        for codebook in self.codebooks[:n_active]:
            e, idx = codebook(residual.detach())
            commit = commit + F.mse_loss(residual, e.detach())           # ||r - sg(e)||^2
            residual = residual - e
            z_hat = z_hat + e
            indices.append(idx)
        z_hat = flat + (z_hat - flat).detach()                           # straight-through
        z_hat = z_hat.reshape(b, t, c).transpose(1, 2)
        return z_hat, torch.stack(indices, -1).reshape(b, t, -1), commit


class MotionDecoder(nn.Module):
    """Mirror of the encoder backbone: (B, C, W/4) -> (B, 151, W) standardised motion."""

    def __init__(self, enc: MotionEncoder):
        super().__init__()
        c = enc.config
        layers = [nn.Conv1d(c.channels, c.width, 3, padding=1), nn.ReLU()]
        for _ in range(c.down_t):
            layers += [Resnet1D(c.width, c.depth, c.dilation_growth, c.dropout),
                       nn.Upsample(scale_factor=2, mode="nearest"),
                       nn.Conv1d(c.width, c.width, 3, padding=1)]
        layers += [nn.Conv1d(c.width, c.width, 3, padding=1), nn.ReLU(),
                   nn.Conv1d(c.width, MOTION_DIM, 3, padding=1)]
        self.net = nn.Sequential(*layers)

    def forward(self, z: torch.Tensor) -> torch.Tensor:
        return self.net(z)


class RVQVAE(nn.Module):
    """Encoder backbone + ResidualVQ + decoder, for pre-training.

    ``vae(x)`` -> (total loss, parts)."""

    def __init__(self, encoder: MotionEncoder, config: RVQConfig = RVQConfig(), seed: int = 0):
        super().__init__()
        self.encoder, self.config = encoder, config
        self.quantizer = ResidualVQ(encoder.config.channels, config, seed)
        self.decoder = MotionDecoder(encoder)

    def forward(self, x: torch.Tensor, generator: torch.Generator | None = None):
        """x (B, W, 151) raw motion -> (total loss, {"recon", "commit"}).
        L = SmoothL1(x_hat, x) + beta * commitment (MoMask)."""
        target = self.encoder.prepare(x)                                  # (B, 151, W)
        z = self.encoder.backbone(target)                                 # (B, C, W/4)
        z_hat, _, commit = self.quantizer(z, generator)
        recon = F.smooth_l1_loss(self.decoder(z_hat), target)
        total = recon + self.config.commitment * commit
        return total, {"recon": float(recon.detach()), "commit": float(commit.detach())}
