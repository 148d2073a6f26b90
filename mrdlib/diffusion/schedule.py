"""The diffusion process (paper Sec. 3.3, DDPM of Ho et al. 2020 with the cosine schedule of
Nichol & Dhariwal 2021, as EDGE uses it).

Symbols (paper / DDPM -> code)::

    beta_t                 betas[t]                 noise added at step t
    alpha_t = 1 - beta_t   alphas[t]
    abar_t = prod alpha_s  alphas_cumprod[t]
    x_0, x_t               x0, x_t                  clean / noised motion (B, T, D), normalised
    eps                    noise                    standard normal, like x0

Forward process ``q(x_t | x_0) = N(sqrt(abar_t) x_0, (1 - abar_t) I)`` (DDPM Eq. 4). Timesteps are
integers 0..n_steps-1 (t = 0 is the least noisy). This module knows no network and no music.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import torch


def cosine_betas(n_steps: int, s: float = 0.008, max_beta: float = 0.999) -> torch.Tensor:
    """Cosine schedule: ``abar(t) = cos^2(((t/T) + s) / (1 + s) * pi/2)``,
    ``beta_t = 1 - abar(t+1)/abar(t)`` clipped to ``max_beta`` (Nichol & Dhariwal Eq. 17).
    (T,) float64."""
    if n_steps < 1:
        raise ValueError(f"cosine_betas: n_steps must be >= 1, found {n_steps}")
    t = torch.arange(n_steps + 1, dtype=torch.float64) / n_steps
    abar = torch.cos((t + s) / (1 + s) * math.pi / 2) ** 2
    return (1 - abar[1:] / abar[:-1]).clamp(max=max_beta)


def _gather(a: torch.Tensor, t: torch.Tensor, like: torch.Tensor) -> torch.Tensor:
    """a[t] reshaped to broadcast over ``like`` (B, ...)."""
    return a.to(like.device)[t].to(like.dtype).view(-1, *([1] * (like.dim() - 1)))


@dataclass(frozen=True)
class Schedule:
    """Precomputed cosine-schedule constants for ``n_steps`` training steps (float64 tensors)."""

    betas: torch.Tensor

    @classmethod
    def cosine(cls, n_steps: int) -> "Schedule":
        return cls(cosine_betas(n_steps))

    @property
    def n_steps(self) -> int:
        return len(self.betas)

    @property
    def alphas_cumprod(self) -> torch.Tensor:
        return torch.cumprod(1 - self.betas, dim=0)

    def abar(self, t: torch.Tensor, like: torch.Tensor) -> torch.Tensor:
        """abar_t broadcast over ``like``; t = -1 means 'clean' (abar = 1)."""
        ac = torch.cat([self.alphas_cumprod, torch.ones(1, dtype=torch.float64)])  # index -1 -> 1
        return _gather(ac, t, like)

    def q_sample(self, x0: torch.Tensor, t: torch.Tensor, noise: torch.Tensor) -> torch.Tensor:
        """x_t = sqrt(abar_t) x_0 + sqrt(1 - abar_t) eps   # DDPM Eq. (4)

        The paper's forward process."""
        abar = self.abar(t, x0)
        return abar.sqrt() * x0 + (1 - abar).sqrt() * noise

    def noise_from_x0(self, x_t: torch.Tensor, t: torch.Tensor, x0: torch.Tensor) -> torch.Tensor:
        """eps = (x_t - sqrt(abar_t) x_0) / sqrt(1 - abar_t)   # Eq. (4) solved for eps."""
        abar = self.abar(t, x_t)
        return (x_t - abar.sqrt() * x0) / (1 - abar).sqrt()

    def q_posterior(self, x0: torch.Tensor, x_t: torch.Tensor, t: torch.Tensor):
        """Mean and variance of q(x_{t-1} | x_t, x_0)   # DDPM Eqs. (6)-(7).

        mean = sqrt(abar_{t-1}) beta_t / (1 - abar_t) x_0
               + sqrt(alpha_t) (1 - abar_{t-1}) / (1 - abar_t) x_t
        var  = beta_t (1 - abar_{t-1}) / (1 - abar_t)
        """
        beta = _gather(self.betas, t, x_t)
        abar, abar_prev = self.abar(t, x_t), self.abar(t - 1, x_t)
        mean = ((abar_prev.sqrt() * beta / (1 - abar)) * x0
                + ((1 - beta).sqrt() * (1 - abar_prev) / (1 - abar)) * x_t)
        var = beta * (1 - abar_prev) / (1 - abar)
        return mean, var
