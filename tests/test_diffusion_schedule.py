"""Schedule, forward process and samplers (mrdlib.diffusion.schedule / sample)."""
import math

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from mrdlib.diffusion import (
    Conditioning,
    Schedule,
    cosine_betas,
    ddim_step,
    ddim_timesteps,
    guided_x0,
    sample_loop,
)


def test_cosine_schedule_matches_closed_form():
    T, s = 50, 0.008
    ab = Schedule.cosine(T).alphas_cumprod
    f = lambda t: math.cos((t / T + s) / (1 + s) * math.pi / 2) ** 2  # noqa: E731
    for t in (0, 10, 25, 48):
        assert abs(ab[t].item() - f(t + 1) / f(0)) < 1e-9
    b = cosine_betas(T)
    assert (b > 0).all() and (b <= 0.999).all() and (ab[1:] < ab[:-1]).all()


def test_q_sample_marginal_statistics():
    sch = Schedule.cosine(50)
    g = torch.Generator().manual_seed(0)
    x0 = torch.full((20000, 1, 1), 0.7)
    t = torch.full((20000,), 30)
    xt = sch.q_sample(x0, t, torch.randn(x0.shape, generator=g))
    ab = sch.alphas_cumprod[30].item()
    assert abs(xt.mean().item() - math.sqrt(ab) * 0.7) < 0.02
    assert abs(xt.var().item() - (1 - ab)) < 0.02


@settings(max_examples=20, deadline=None)
@given(st.integers(0, 49), st.integers(0, 1000))
def test_noise_from_x0_inverts_q_sample(t, seed):
    sch = Schedule.cosine(50)
    g = torch.Generator().manual_seed(seed)
    x0, eps = torch.randn(2, 5, 3, generator=g), torch.randn(2, 5, 3, generator=g)
    tt = torch.full((2,), t)
    assert torch.allclose(sch.noise_from_x0(sch.q_sample(x0, tt, eps), tt, x0), eps, atol=1e-3)


def test_ddim_eta0_with_oracle_recovers_x0_and_is_deterministic():
    sch = Schedule.cosine(50)
    x0 = torch.rand(3, 8, 4) * 2 - 1
    xT = torch.randn(3, 8, 4, generator=torch.Generator().manual_seed(1))
    ts = ddim_timesteps(50, 10)
    run = lambda seed: sample_loop(lambda x, t, i: x0, xT, sch, ts, eta=0.0,  # noqa: E731
                                   generator=torch.Generator().manual_seed(seed), progress=False)
    a, b = run(0), run(123)
    assert torch.equal(a, b)                       # eta 0 consumes no randomness
    assert torch.allclose(a, x0, atol=1e-5)        # last step lands on the predicted x0
    c = sample_loop(lambda x, t, i: x0 * 0.5, xT, sch, ts, eta=1.0,
                    generator=torch.Generator().manual_seed(0), progress=False)
    d = sample_loop(lambda x, t, i: x0 * 0.5, xT, sch, ts, eta=1.0,
                    generator=torch.Generator().manual_seed(1), progress=False)
    # oracle x0 fixed: stochastic steps still end on it
    assert torch.allclose(c, d, atol=1e-5)
    e = ddim_step(sch, xT, x0, 30, 20, 1.0, torch.randn(xT.shape))
    f = ddim_step(sch, xT, x0, 30, 20, 1.0, torch.randn(xT.shape))
    assert not torch.allclose(e, f)                # eta 1 steps are stochastic


def test_ddpm_with_oracle_ends_at_x0():
    sch = Schedule.cosine(20)
    x0 = torch.rand(2, 6, 3) * 2 - 1
    xT = torch.randn(2, 6, 3)
    out = sample_loop(lambda x, t, i: x0, xT, sch, list(range(20))[::-1], method="ddpm",
                      generator=torch.Generator().manual_seed(0), progress=False)
    assert torch.allclose(out, x0, atol=1e-5)


def test_ddim_timesteps_strength():
    """Strength 1 spans [0, T-1]; strength s < 1 keeps the number of steps and spans
    [0, round(s (T-1))] (SDEdit starts part-way but still takes every step it was given)."""
    assert ddim_timesteps(100, 10) == [99, 88, 77, 66, 55, 44, 33, 22, 11, 0]
    assert ddim_timesteps(100, 10, strength=0.5) == [50, 44, 39, 33, 28, 22, 17, 11, 6, 0]
    assert ddim_timesteps(50, 4, strength=0.3) == [15, 10, 5, 0]
    assert ddim_timesteps(50, 1, strength=0.3) == [15]      # one step: from t_s straight to x0
    # fewer distinct integers than steps: each timestep once, still descending
    assert ddim_timesteps(50, 10, strength=0.04) == [2, 1, 0]
    with pytest.raises(ValueError, match="strength"):
        ddim_timesteps(50, 4, strength=0.0)


def test_guidance_batches_both_passes_in_one_call():
    calls = []

    def fake(x, t, memory, film):
        calls.append(x.shape[0])
        return film[:, None, :1].expand(-1, x.shape[1], x.shape[2]) * torch.ones_like(x)

    x = torch.zeros(3, 4, 2)
    t = torch.zeros(3, dtype=torch.long)
    c = Conditioning(torch.zeros(3, 1, 5), torch.full((3, 5), 2.0))
    u = Conditioning(torch.zeros(3, 1, 5), torch.full((3, 5), 0.5))
    out = guided_x0(fake, x, t, c, u, 3.0)
    assert calls == [6]
    assert torch.allclose(out, torch.full_like(out, 0.5 + 3.0 * 1.5))
    calls.clear()
    assert (torch.allclose(guided_x0(fake, x, t, c, u, 1.0), torch.full_like(out, 2.0))
            and calls == [3])
