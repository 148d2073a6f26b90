"""Adan, the adaptive Nesterov momentum optimiser EDGE trains with (Xie et al. 2022, Alg. 1).

Betas follow the official PyTorch code's convention (``beta`` = weight of the *old* average,
defaults 0.98, 0.92, 0.99); the paper writes one minus these (0.02, 0.08, 0.01), as does
lucidrains' ``adan-pytorch``. With g_k the gradient at step k (g_0 := g_1, so the first
difference is zero)::

    m_k = b1 m_{k-1} + (1 - b1) g_k                                   # first moment
    v_k = b2 v_{k-1} + (1 - b2) (g_k - g_{k-1})                       # gradient-difference moment
    n_k = b3 n_{k-1} + (1 - b3) [g_k + b2 (g_k - g_{k-1})]^2          # second moment (Nesterov)
    u_k = (m_k / c1 + b2 v_k / c2) / (sqrt(n_k / c3) + eps),  c_i = 1 - b_i^k   (bias correction)
    theta_{k+1} = (theta_k - lr u_k) / (1 + lr wd)                    # proximal weight decay
"""
from __future__ import annotations

import torch


class Adan(torch.optim.Optimizer):
    """Adan. ``lr`` 4e-4 and ``weight_decay`` 0.02 are EDGE's settings."""

    def __init__(self, params, lr: float = 4e-4, betas=(0.98, 0.92, 0.99), eps: float = 1e-8,
                 weight_decay: float = 0.02):
        if lr <= 0:
            raise ValueError(f"Adan: lr must be > 0, found {lr}")
        if not all(0 <= b < 1 for b in betas) or len(betas) != 3:
            raise ValueError(f"Adan: betas must be three numbers in [0, 1), found {betas}")
        super().__init__(params, dict(lr=lr, betas=tuple(betas), eps=eps,
                                      weight_decay=weight_decay))

    @torch.no_grad()
    def step(self, closure=None):
        loss = None
        if closure is not None:
            with torch.enable_grad():
                loss = closure()
        for group in self.param_groups:
            b1, b2, b3 = group["betas"]
            lr, eps, wd = group["lr"], group["eps"], group["weight_decay"]
            for p in group["params"]:
                if p.grad is None:
                    continue
                g = p.grad
                st = self.state[p]
                if not st:
                    st["step"] = 0
                    st["m"] = torch.zeros_like(p)
                    st["v"] = torch.zeros_like(p)
                    st["n"] = torch.zeros_like(p)
                    st["g_prev"] = g.clone()
                st["step"] += 1
                k = st["step"]
                diff = g - st["g_prev"]
                st["m"].mul_(b1).add_(g, alpha=1 - b1)
                st["v"].mul_(b2).add_(diff, alpha=1 - b2)
                st["n"].mul_(b3).addcmul_(g + b2 * diff, g + b2 * diff, value=1 - b3)
                c1, c2, c3 = 1 - b1 ** k, 1 - b2 ** k, 1 - b3 ** k
                update = (st["m"] / c1 + b2 * st["v"] / c2) / ((st["n"] / c3).sqrt() + eps)
                p.sub_(lr * update).div_(1 + lr * wd)
                st["g_prev"].copy_(g)
        return loss
