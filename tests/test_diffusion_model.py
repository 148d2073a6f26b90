"""Fusion network, denoiser and losses (mrdlib.diffusion.fusion / denoiser / losses)."""
import numpy as np
import pytest
import torch
from diffusion_helpers import W, random_conds, random_motion, tiny_model

from mrdlib.diffusion import (
    CONDITIONS,
    condition_attention_matrix,
    diffusion_loss,
    generate,
    loss_contact,
    loss_pos,
    loss_simple,
    loss_vel,
)
from mrdlib.diffusion.layers import rotary
from mrdlib.diffusion.losses import joints_from_vector
from mrdlib.motion import MotionNormalizer


def test_denoiser_shapes_and_error():
    m = tiny_model()
    c = m.condition(random_conds(3))
    x0 = m(torch.randn(3, W, 151), torch.tensor([0, 5, 19]), c)
    assert x0.shape == (3, W, 151)
    with pytest.raises(ValueError, match="151"):
        m(torch.randn(3, W, 150), torch.zeros(3, dtype=torch.long), c)


def test_rotary_scores_depend_on_relative_position_only():
    q, k = torch.randn(1, 1, 1, 8), torch.randn(1, 1, 1, 8)
    score = lambda m, n: (rotary(q, torch.tensor([m])) * rotary(k, torch.tensor([n]))).sum()  # noqa: E731
    assert torch.allclose(score(3, 1), score(10, 8), atol=1e-5)
    assert not torch.allclose(score(3, 1), score(3, 2), atol=1e-3)


def test_candidate_branch_starts_closed_then_opens():
    m = tiny_model()
    c1, c2 = random_conds(2, seed=0), random_conds(2, seed=0)
    c2["candidates"] = torch.randn_like(c2["candidates"]) * 5
    assert torch.allclose(m.condition(c1).memory, m.condition(c2).memory)    # zero-initialised
    m.fusion.proj["candidates"].weight.data.normal_()
    assert not torch.allclose(m.condition(c1).memory, m.condition(c2).memory)


def test_pairwise_attention_skips_own_condition():
    m = tiny_model()
    out = m.fusion(random_conds(2), return_weights=True)
    total = out.memory.shape[1]
    for c in CONDITIONS:
        n_c = out.segments[c].stop - out.segments[c].start
        assert out.weights[c].shape[-1] == total - n_c
    mat = condition_attention_matrix(out)
    assert torch.allclose(mat.diagonal(), torch.zeros(4))
    assert torch.allclose(mat.sum(1), torch.ones(4), atol=1e-5)


def test_dropping_a_row_equals_a_missing_condition():
    m = tiny_model()
    conds = random_conds(2)
    drop = {"music": torch.tensor([True, False])}
    a = m.condition(conds, drop).memory
    b = m.condition({**conds, "music": None}).memory
    c = m.condition(conds).memory
    assert (torch.allclose(a[0], b[0]) and torch.allclose(a[1], c[1])
            and not torch.allclose(a[0], c[0]))


def test_baseline_ignores_candidates():
    m = tiny_model(retrieval=False)
    m.fusion.proj["candidates"].weight.data.normal_()
    c1, c2 = random_conds(2, 0), random_conds(2, 0)
    c2["candidates"] = c2["candidates"] + 3
    assert torch.allclose(m.condition(c1).memory, m.condition(c2).memory)


def test_fusion_runs_once_per_sampling_run():
    m = tiny_model()
    calls = []
    m.fusion.register_forward_hook(lambda mod, inp, out: calls.append(1))
    x = generate(m, random_conds(2), steps=5, eta=0.0)
    assert len(calls) == 1 and x.shape == (2, W, 151)


def test_sampling_eta0_is_deterministic_and_seeded():
    m = tiny_model()
    a = generate(m, random_conds(2), eta=0.0, seed=3)
    b = generate(m, random_conds(2), eta=0.0, seed=3)
    c = generate(m, random_conds(2), eta=0.0, seed=4)
    assert torch.equal(a, b) and not torch.allclose(a, c)


# ---- losses -----------------------------------------------------------------------------
def test_loss_simple_and_vel():
    x = torch.randn(2, 10, 151)
    assert loss_simple(x, x) == 0
    shifted = x.clone()
    shifted[..., 4:] += 0.3                     # constant offset: same frame differences
    assert loss_vel(shifted, x) < 1e-10 and loss_simple(shifted, x) > 0
    ramp = x.clone()
    ramp[..., 4:] += torch.arange(10.0)[None, :, None]
    assert abs(loss_vel(ramp, x).item() - 1.0) < 1e-5


def test_loss_pos_uses_fk_on_unnormalised_prediction():
    mo, mo2 = random_motion(12, 0), random_motion(12, 1)
    norm = MotionNormalizer().fit(np.concatenate([mo.to_vector(), mo2.to_vector()]))
    a = torch.as_tensor(norm.transform(mo.to_vector()))[None]
    b = torch.as_tensor(norm.transform(mo2.to_vector()))[None]
    expected = np.mean((mo.joints() - mo2.joints()) ** 2)           # independent numpy FK
    got = diffusion_loss(a, b, norm)["pos"].item()
    assert abs(got - expected) < 1e-4 * max(1.0, expected)
    assert abs(loss_pos(joints_from_vector(torch.as_tensor(mo.to_vector())[None]),
                        torch.as_tensor(mo.joints())[None].float()).item()) < 1e-6


def test_loss_contact_penalises_sliding_feet_under_predicted_contact():
    mo = random_motion(10, 0)
    joints = torch.as_tensor(mo.joints()).float()[None]
    sliding = joints.clone()
    sliding[:, :, :, 0] += torch.arange(10.0)[None, :, None] * 0.05   # whole body slides in x
    on, off = torch.ones(1, 10, 4), torch.full((1, 10, 4), 0.9)
    static = joints[:, :1].expand(-1, 10, -1, -1)
    assert loss_contact(static, on) == 0
    assert loss_contact(sliding, off) == 0
    base = loss_contact(joints, on).item()
    assert abs(loss_contact(sliding, on).item() - base) > 1e-6 and loss_contact(sliding, on) > 0


def test_total_loss_weights():
    m = tiny_model()
    x = torch.rand(2, W, 151) * 2 - 1
    y = torch.rand(2, W, 151) * 2 - 1
    terms = diffusion_loss(x, y, m.normalizer, m.cfg.loss_weights)
    w = m.cfg.loss_weights
    assert (w.simple, w.vel, w.pos, w.contact) == (0.636, 2.964, 0.646, 10.942)
    manual = sum(getattr(w, k) * terms[k] for k in ("simple", "vel", "pos", "contact"))
    assert torch.allclose(terms["total"], manual)
