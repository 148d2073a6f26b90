"""Adan, the training loop, checkpoints and resume (mrdlib.diffusion.optim / train)."""
import json
import os

import numpy as np
import pytest
import torch
from diffusion_helpers import random_conds, random_data, tiny_model

from mrdlib.diffusion import Adan, TrainConfig, generate, load_model, train
from mrdlib.errors import ModelError


def _adan_reference(theta, grads, lr, b1, b2, b3, eps, wd):
    """Adan's update (Xie et al. 2022, Alg. 1, official beta convention) written out in numpy."""
    m = v = n = np.zeros_like(theta)
    g_prev = grads[0]
    out = []
    for k, g in enumerate(grads, start=1):
        d = g - g_prev
        m = b1 * m + (1 - b1) * g
        v = b2 * v + (1 - b2) * d
        n = b3 * n + (1 - b3) * (g + b2 * d) ** 2
        u = (m / (1 - b1 ** k) + b2 * v / (1 - b2 ** k)) / (np.sqrt(n / (1 - b3 ** k)) + eps)
        theta = (theta - lr * u) / (1 + lr * wd)
        g_prev = g
        out.append(theta.copy())
    return out


def test_adan_matches_its_update_formula_on_a_quadratic():
    A = np.array([[3.0, 0.5], [0.5, 1.0]])
    p = torch.nn.Parameter(torch.tensor([1.0, -2.0], dtype=torch.float64))
    opt = Adan([p], lr=0.1, betas=(0.9, 0.8, 0.95), eps=1e-8, weight_decay=0.05)
    grads, thetas = [], []
    for _ in range(6):
        opt.zero_grad()
        loss = 0.5 * p @ torch.as_tensor(A) @ p
        loss.backward()
        grads.append(p.grad.numpy().copy())
        opt.step()
        thetas.append(p.detach().numpy().copy())
    ref = _adan_reference(np.array([1.0, -2.0]), grads, 0.1, 0.9, 0.8, 0.95, 1e-8, 0.05)
    for a, b in zip(thetas, ref):
        np.testing.assert_allclose(a, b, rtol=1e-10)
    assert (0.5 * thetas[-1] @ A @ thetas[-1]
            < 0.5 * np.array([1.0, -2.0]) @ A @ np.array([1.0, -2.0]))


def test_adan_rejects_bad_betas():
    with pytest.raises(ValueError, match="betas"):
        Adan([torch.nn.Parameter(torch.zeros(1))], betas=(0.9, 1.2, 0.9))


def test_training_is_deterministic_and_reduces_loss():
    cfg = TrainConfig.tiny(steps=30, batch_size=4, lr=3e-3, ema_update_after=1)
    runs = []
    for _ in range(2):
        m = tiny_model(precondition=False)   # the bare network, so the loop's learning is visible
        runs.append(train(m, random_data(m), cfg, progress=False).history)
    assert [h["total"] for h in runs[0]] == [h["total"] for h in runs[1]]
    first = np.mean([h["simple"] for h in runs[0][:5]])
    last = np.mean([h["simple"] for h in runs[0][-5:]])
    assert last < first


def test_resume_continues_exactly(tmp_path):
    cfg = TrainConfig.tiny(steps=6, batch_size=4, ema_update_after=1)
    m = tiny_model()
    full = train(m, random_data(m), cfg, progress=False)
    m2 = tiny_model()
    train(m2, random_data(m2), TrainConfig.tiny(steps=3, batch_size=4, ema_update_after=1),
          out_dir=tmp_path, progress=False)
    m3 = tiny_model(seed=5)                      # different init: everything must come from disk
    resumed = train(m3, random_data(m3), cfg, out_dir=tmp_path, resume=True, progress=False)
    assert [h["step"] for h in resumed.history] == list(range(1, 7))
    np.testing.assert_allclose([h["total"] for h in resumed.history],
                               [h["total"] for h in full.history], rtol=1e-5)
    for (k, a), b in zip(full.model.state_dict().items(), resumed.model.state_dict().values()):
        assert torch.allclose(a, b, atol=1e-6), k


def test_checkpoint_round_trip_and_errors(tmp_path):
    m = tiny_model()
    res = train(m, random_data(m), TrainConfig.tiny(steps=2, batch_size=4), out_dir=tmp_path,
                progress=False)
    cfg = json.loads((tmp_path / "config.json").read_text())
    assert cfg["diffusion"]["window"] == m.cfg.window and "normalizer" in cfg
    loaded = load_model(tmp_path, candidate_encoder=m.candidate_encoder)
    a = generate(res.model, random_conds(2), eta=0.0)
    b = generate(loaded, random_conds(2), eta=0.0)
    assert torch.allclose(a, b, atol=1e-6)
    (tmp_path / "model.safetensors").write_bytes(b"not a safetensors file")
    with pytest.raises(ModelError, match="model.safetensors"):
        load_model(tmp_path)
    os.remove(tmp_path / "config.json")
    with pytest.raises(ModelError, match="config.json"):
        load_model(tmp_path)


def test_preconditioned_model_starts_as_the_linear_denoiser():
    import torch
    m = tiny_model(precondition=True)
    data = random_data(m)
    m.fit_motion_stats(data.motion)
    x0 = data.motion[:3]
    t = torch.tensor([0, 10, m.cfg.n_train_steps - 1])
    x_t = m.schedule.q_sample(x0, t, torch.randn(x0.shape))
    with torch.no_grad():
        out = m(x_t, t, conds=data.conds(torch.arange(3)))
    torch.testing.assert_close(out, m.linear_denoiser(x_t, t))      # zero-initialised residual
    # the filter: identity on clean input, the data mean at pure noise
    lin0 = m.linear_denoiser(x0, torch.full((3,), -1))
    torch.testing.assert_close(lin0, x0)
    abar = m.schedule.abar(t, x_t)
    assert float(abar[-1].max()) < 1e-3
    far = m.linear_denoiser(torch.zeros_like(x0), torch.full((3,), m.cfg.n_train_steps - 1))
    assert float((far - m.motion_mean).abs().max()) < 0.1


def test_seeded_model_ignores_the_global_generator():
    import torch

    from mrdlib.diffusion.model import seeded_model
    ref = tiny_model()
    torch.manual_seed(123)
    a = seeded_model(7, ref.cfg, ref.normalizer)
    torch.rand(1000)                                   # someone else used the generator
    b = seeded_model(7, ref.cfg, ref.normalizer)
    state = torch.get_rng_state()
    seeded_model(7, ref.cfg, ref.normalizer)
    assert torch.equal(state, torch.get_rng_state())   # and it is left as it was
    for (k, va), vb in zip(a.state_dict().items(), b.state_dict().values()):
        assert torch.equal(va, vb), k
