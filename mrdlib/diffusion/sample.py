"""Samplers: DDPM ancestral steps, DDIM steps (eta 0 = deterministic, eta 1 = DDPM-like), and
classifier-free guidance with the conditional and unconditional passes in one batch.

Like diffusers' schedulers, the sampler knows no music and no network internals: it sees a
function ``x0_fn(x_t, t, i) -> x0_hat`` (the denoiser already bound to its conditions) and the
``Schedule``. The whole reverse process is the four-line loop in ``sample_loop``.

DDIM (Song et al. 2021, Eq. 12), symbols -> code::

    x_t, x_0 (predicted)         x_t, x0
    alpha_t (DDIM's), abar here  abar, abar_prev
    sigma_t(eta)                 sigma
    eps_theta(x_t)               eps (recovered from the x0 prediction)
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import torch

from .schedule import Schedule


@dataclass(frozen=True)
class Conditioning:
    """What the denoiser needs from the conditions: cross-attention ``memory`` (B, M, d) and the
    pooled ``film`` vector (B, d) (computed once per sample by the fusion network)."""

    memory: torch.Tensor
    film: torch.Tensor

    @staticmethod
    def cat(a: "Conditioning", b: "Conditioning") -> "Conditioning":
        return Conditioning(torch.cat([a.memory, b.memory]), torch.cat([a.film, b.film]))

    def repeat_rows(self, idx: torch.Tensor) -> "Conditioning":
        return Conditioning(self.memory[idx], self.film[idx])


def ddim_timesteps(n_train: int, n_sample: int, strength: float = 1.0) -> list[int]:
    """Descending timesteps for ``n_sample`` DDIM steps over a model trained with ``n_train``.

    The steps are spread evenly over [0, t_s], t_s = round(strength (n_train - 1)): strength 1
    starts from pure noise (t_s = T - 1); strength s < 1 starts part-way (SDEdit) and still takes
    ``n_sample`` steps (fewer only where [0, t_s] holds fewer distinct integers). Both ends are
    kept: the first step is at t_s, the last at 0 (a single step is at t_s)."""
    from ..errors import DataError  # a ValueError: one line for the CLI
    if not (1 <= n_sample <= n_train):
        raise DataError(f"steps: expected 1 to {n_train} DDIM steps (the model's T), found "
                        f"{n_sample}")
    if not (0 < strength <= 1):
        raise DataError(f"strength: expected a value in (0, 1], found {strength}")
    t_start = int(round(strength * (n_train - 1)))
    ts = torch.linspace(t_start, 0, n_sample).round().long().unique().tolist()
    return sorted(ts, reverse=True)           # one step: t_s itself (x0 predicted from x_{t_s})


def ddim_step(schedule: Schedule, x_t, x0, t: int, t_prev: int, eta: float, noise=None):
    """One DDIM step x_t -> x_{t_prev} (t_prev = -1 means the clean end)   # DDIM Eq. (12).

    x_prev = sqrt(abar_prev) x0 + sqrt(1 - abar_prev - sigma^2) eps + sigma z,
    sigma = eta sqrt((1 - abar_prev) / (1 - abar)) sqrt(1 - abar / abar_prev).
    """
    tt = torch.full((x_t.shape[0],), t, dtype=torch.long, device=x_t.device)
    abar, abar_prev = schedule.abar(tt, x_t), schedule.abar(tt * 0 + t_prev, x_t)
    eps = schedule.noise_from_x0(x_t, tt, x0)
    sigma = eta * ((1 - abar_prev) / (1 - abar)).sqrt() * (1 - abar / abar_prev).sqrt()
    x_prev = abar_prev.sqrt() * x0 + (1 - abar_prev - sigma ** 2).clamp(min=0).sqrt() * eps
    if eta > 0 and noise is not None:
        x_prev = x_prev + sigma * noise
    return x_prev


def ddpm_step(schedule: Schedule, x_t, x0, t: int, noise=None):
    """One ancestral DDPM step: x_{t-1} ~ q(x_{t-1} | x_t, x0_hat)   # DDPM Eqs. (6)-(7)."""
    tt = torch.full((x_t.shape[0],), t, dtype=torch.long, device=x_t.device)
    mean, var = schedule.q_posterior(x0, x_t, tt)
    if t == 0 or noise is None:
        return mean
    return mean + var.sqrt() * noise


def guided_x0(denoiser, x_t, t, cond: Conditioning, uncond: Conditioning, weight: float):
    """Classifier-free guidance (Ho & Salimans 2022) on the x0 prediction, both passes batched:
    ``x0 = x0_uncond + w (x0_cond - x0_uncond)``; w = 1 is purely conditional (one pass)."""
    if weight == 1.0:
        return denoiser(x_t, t, cond.memory, cond.film)
    both = denoiser(torch.cat([x_t, x_t]), torch.cat([t, t]),
                    torch.cat([cond.memory, uncond.memory]), torch.cat([cond.film, uncond.film]))
    x0_c, x0_u = both.chunk(2)
    return x0_u + weight * (x0_c - x0_u)


def sample_loop(x0_fn: Callable, x_T: torch.Tensor, schedule: Schedule, timesteps: list[int], *,
                method: str = "ddim", eta: float = 0.0, generator: torch.Generator | None = None,
                after_step: Callable | None = None, clamp: float | None = 1.0, progress=None):
    """Run the reverse process from ``x_T`` (B, T, D) along descending ``timesteps``.

    ``x0_fn(x_t, t (B,) long, i) -> x0_hat``; x0_hat is clamped to [-clamp, clamp] (the data
    range). ``after_step(x, i)`` may edit the new sample (the long-form overlap constraint).
    method ``"ddpm"`` uses ancestral steps (timesteps must then be consecutive).
    """
    from ..progress import track
    if method not in ("ddim", "ddpm"):
        raise ValueError(f"sample_loop: method must be 'ddim' or 'ddpm', found {method!r}")
    x = x_T
    nexts = list(timesteps[1:]) + [-1]
    for i in track(range(len(timesteps)), progress, desc="denoising", leave=False):
        t, t_prev = timesteps[i], nexts[i]
        x0 = x0_fn(x, torch.full((x.shape[0],), t, dtype=torch.long, device=x.device), i)
        if clamp is not None:
            x0 = x0.clamp(-clamp, clamp)
        stochastic = (method == "ddpm" or eta > 0) and t_prev >= 0
        z = torch.randn(x.shape, generator=generator, device=x.device) if stochastic else None
        x = (ddpm_step(schedule, x, x0, t, z) if method == "ddpm"
             else ddim_step(schedule, x, x0, t, t_prev, eta, z))
        if after_step is not None:
            x = after_step(x, i)
    return x
