"""Stage 2's promises stated with exact values: the foot-contact loss, the weighted total, the
pairwise fusion of the four conditions, and condition dropout in training
(mrdlib.diffusion.losses / fusion / train)."""
import dataclasses
import math

import pytest
import torch
from diffusion_helpers import random_data, tiny_model

from mrdlib.diffusion import (
    CONDITIONS,
    FusionConfig,
    LossWeights,
    PairwiseFusion,
    condition_attention_matrix,
    diffusion_loss,
    loss_contact,
)
from mrdlib.diffusion.losses import CONTACT_THRESHOLD
from mrdlib.diffusion.train import sample_drops, training_step
from mrdlib.motion import joints_from_vector
from mrdlib.skeleton import FOOT_JOINTS

NON_FOOT = [j for j in range(24) if j not in FOOT_JOINTS]


# ---- L_contact ------------------------------------------------------------------------------
def _still(B=2, T=4):
    """(B, T, 24, 3) float64 joints that never move, (B, T, 4) contacts all off."""
    g = torch.Generator().manual_seed(0)
    pose = torch.randn(24, 3, generator=g, dtype=torch.float64)
    return pose.expand(B, T, 24, 3).clone(), torch.zeros(B, T, 4, dtype=torch.float64)


def test_loss_contact_ignores_non_foot_joints():
    """Only FOOT_JOINTS count: moving every other joint under full contact gives exactly 0."""
    joints, _ = _still()
    g = torch.Generator().manual_seed(1)
    joints[:, :, NON_FOOT] += torch.randn(2, 4, len(NON_FOOT), 3, generator=g,
                                          dtype=torch.float64)
    on = torch.ones(2, 4, 4, dtype=torch.float64)
    assert loss_contact(joints, on).item() == 0.0


@pytest.mark.parametrize("foot", range(4))
def test_loss_contact_exact_value_for_one_sliding_foot(foot):
    """Contact channel i pairs with FOOT_JOINTS[i]; the loss is the mean of squared masked
    velocities over B, T-1, 4 feet and 3 axes: one displacement (0.3, 0.4, 0) between frames 1
    and 2, contact at frame 1, B=2, T=4 -> (0.09 + 0.16) / (2 * 3 * 4 * 3)."""
    joints, contact = _still()
    joints[0, 2:, FOOT_JOINTS[foot]] += torch.tensor([0.3, 0.4, 0.0], dtype=torch.float64)
    contact[0, 1, foot] = 1.0
    assert loss_contact(joints, contact).item() == pytest.approx(0.25 / 72, rel=1e-12)
    other = torch.zeros_like(contact)
    other[0, 1, [f for f in range(4) if f != foot]] = 1.0     # the other feet's channels
    assert loss_contact(joints, other).item() == 0.0


def test_loss_contact_counts_only_the_velocity_leaving_a_contact_frame():
    """A contact at frame t penalises the t -> t+1 step only: motion t-1 -> t gives 0, and a
    contact at the last frame has no step to penalise."""
    joints, contact = _still()
    joints[:, 2:, FOOT_JOINTS[0], 0] += 0.5           # foot 0 moves between frames 1 and 2 only
    contact[:, 2, 0] = 1.0                            # contact at frame 2: arrived, then still
    assert loss_contact(joints, contact).item() == 0.0
    last, c_last = _still()
    last[:, 3:, FOOT_JOINTS[0], 0] += 0.5             # moves between frames 2 and 3 (the last)
    c_last[:, 3, 0] = 1.0                             # contact on the last frame
    assert loss_contact(last, c_last).item() == 0.0
    c_last[:, 2, 0] = 1.0                             # contact on frame 2 does see that step
    assert loss_contact(last, c_last).item() == pytest.approx(2 * 0.25 / 72, rel=1e-12)


def test_loss_contact_threshold_is_strict():
    """Contacts at or below CONTACT_THRESHOLD count nothing; just above counts fully."""
    joints, contact = _still()
    joints[:, 1:, FOOT_JOINTS[3], 1] += 0.5
    contact[:, 0, 3] = CONTACT_THRESHOLD
    assert loss_contact(joints, contact).item() == 0.0
    contact[:, 0, 3] = CONTACT_THRESHOLD - 0.2
    assert loss_contact(joints, contact).item() == 0.0
    contact[:, 0, 3] = CONTACT_THRESHOLD + 1e-3     # the mask is 0/1, not the contact value
    assert loss_contact(joints, contact).item() == pytest.approx(2 * 0.25 / 72, rel=1e-12)


def test_diffusion_loss_total_uses_the_given_weights():
    """total = the weighted sum of the four terms with the LossWeights passed in (not the
    defaults), each term computed as documented on the unnormalised prediction."""
    m = tiny_model()
    g = torch.Generator().manual_seed(3)
    x_hat = torch.rand(2, 16, 151, generator=g) * 2 - 1
    x = torch.rand(2, 16, 151, generator=g) * 2 - 1
    x_hat[:, ::2, :4] = 1.0                        # raw contact at its maximum on even frames
    w = LossWeights(simple=1.5, vel=0.25, pos=4.0, contact=8.0)
    terms = diffusion_loss(x_hat, x, m.normalizer, w)
    raw_hat, raw = m.normalizer.inverse_transform(x_hat), m.normalizer.inverse_transform(x)
    j_hat = joints_from_vector(raw_hat)
    expected = {
        "simple": torch.mean((x_hat - x) ** 2),
        "vel": torch.mean((torch.diff(x_hat[..., 4:], dim=1) - torch.diff(x[..., 4:], dim=1))
                          ** 2),
        "pos": torch.mean((j_hat - joints_from_vector(raw)) ** 2),
        "contact": loss_contact(j_hat, raw_hat[..., :4]),
    }
    for k, v in expected.items():
        torch.testing.assert_close(terms[k], v, rtol=1e-5, atol=1e-8, msg=k)
    assert terms["contact"] > 0
    manual = sum(getattr(w, k) * expected[k] for k in expected)
    torch.testing.assert_close(terms["total"], manual, rtol=1e-5, atol=1e-8)
    d = LossWeights()
    default = sum(getattr(d, k) * expected[k] for k in expected)
    assert abs(terms["total"].item() - default.item()) > 1e-3


# ---- pairwise fusion ------------------------------------------------------------------------
B, T = 2, 16


def _fusion(layers=1):
    """A seeded tiny fusion. The candidate projection is zero-initialised by design (training
    starts as plain EDGE, blind to candidate content), so it gets random weights here: otherwise
    the candidates' content could never change anything and their tests would be vacuous."""
    torch.manual_seed(0)
    f = PairwiseFusion(dataclasses.replace(FusionConfig.tiny(), layers=layers)).eval()
    torch.manual_seed(1)
    torch.nn.init.normal_(f.proj["candidates"].weight)
    return f


def _inputs(seed):
    cfg = FusionConfig.tiny()
    g = torch.Generator().manual_seed(seed)
    return {"music": torch.randn(B, T, cfg.music_dim, generator=g),
            "beats": torch.rand(B, T, cfg.beat_dim, generator=g),
            "candidates": torch.randn(B, cfg.n_candidates, T // cfg.candidate_stride,
                                      cfg.candidate_dim, generator=g),
            "music_emb": torch.randn(B, cfg.emb_dim, generator=g)}


def _all(value):
    return torch.full((B,), value, dtype=torch.bool)


TOL = 1e-3


@pytest.mark.parametrize("c", CONDITIONS)
def test_each_condition_reaches_every_segment_of_the_memory(c):
    """Changing only condition c changes the memory, its own tokens and, through the pairwise
    attention, every other condition's tokens."""
    f = _fusion()
    a, b = _inputs(0), _inputs(0)
    b[c] = _inputs(1)[c]
    with torch.no_grad():
        oa, ob = f(a), f(b)
    for o in CONDITIONS:
        s = oa.segments[o]
        diff = (oa.memory[:, s] - ob.memory[:, s]).abs().max().item()
        assert diff > TOL, (c, o, diff)


@pytest.mark.parametrize("c", CONDITIONS)
def test_dropping_a_condition_changes_memory_and_hides_its_content(c):
    """drop[c] = True replaces c by its null: memory changes vs not dropping, per row only, and
    the dropped condition's content no longer matters (bit for bit)."""
    f = _fusion()
    a, b = _inputs(0), _inputs(0)
    b[c] = _inputs(1)[c]
    with torch.no_grad():
        kept = f(a).memory
        dropped = f(a, {c: _all(True)}).memory
        dropped_b = f(b, {c: _all(True)}).memory
        none = f(a, {o: _all(False) for o in CONDITIONS}).memory
        row = f(a, {c: torch.tensor([True, False])}).memory
    assert (dropped - kept).abs().max().item() > TOL
    assert torch.equal(dropped, dropped_b)
    assert torch.equal(none, kept)
    assert torch.equal(row[0], dropped[0]) and torch.equal(row[1], kept[1])


@pytest.mark.parametrize("layers", [1, 2])
def test_attention_never_looks_at_its_own_condition(layers):
    """Each condition's queries attend over the other conditions' tokens only (the last layer's
    weights): they span M - N_c keys, the condition matrix has a zero diagonal, rows sum to 1."""
    f = _fusion(layers=layers)
    with torch.no_grad():
        out = f(_inputs(0), return_weights=True)
    M = out.memory.shape[1]
    for c in CONDITIONS:
        n_c = out.segments[c].stop - out.segments[c].start
        assert out.weights[c].shape == (B, f.cfg.heads, n_c, M - n_c)
        torch.testing.assert_close(out.weights[c].sum(-1), torch.ones(B, f.cfg.heads, n_c))
    mat = condition_attention_matrix(out)
    assert torch.equal(mat.diagonal(), torch.zeros(4))
    torch.testing.assert_close(mat.sum(1), torch.ones(4), atol=1e-5, rtol=0)
    assert bool((mat + torch.eye(4) > 0).all())          # every other condition gets some weight


def test_one_fusion_layer_is_the_documented_pairwise_update():
    """memory = LN_out([h_c + Attn_c(LN_q(h_c), LN_kv(others)) then + FF_c(LN_ff(.))]_c),
    recomputed from the module's own parts (others = every condition but c, in order)."""
    f = _fusion(layers=1)
    conds = _inputs(0)
    with torch.no_grad():
        h = f.tokens(conds)
        kv = {c: f.norm_kv[0](h[c]) for c in CONDITIONS}
        new = []
        for c in CONDITIONS:
            others = torch.cat([kv[o] for o in CONDITIONS if o != c], dim=1)
            x = h[c] + f.attn[0][c](f.norm_q[0][c](h[c]), others)
            new.append(x + f.ff[0][c](f.norm_ff[0][c](x)))
        expected = f.norm_out(torch.cat(new, dim=1))
        got = f(conds)
    torch.testing.assert_close(got.memory, expected, rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(got.pooled, expected.mean(1), rtol=1e-5, atol=1e-6)


# ---- condition dropout in training ----------------------------------------------------------
@pytest.mark.parametrize("p", [0.1, 0.25, 0.6])
def test_sample_drops_rate_and_independence(p):
    """Each condition is dropped independently with probability p: the empirical rate is within
    5 binomial standard deviations of p and each pair co-occurs at about p^2."""
    n = 40_000
    drops = sample_drops(n, p, torch.Generator().manual_seed(0))
    assert set(drops) == set(CONDITIONS)
    sd = math.sqrt(p * (1 - p) / n)
    for c, d in drops.items():
        assert d.shape == (n,) and d.dtype == torch.bool
        assert abs(d.float().mean().item() - p) < 5 * sd, c
    sd2 = math.sqrt(p * p * (1 - p * p) / n)
    for i, a in enumerate(CONDITIONS):
        for b in CONDITIONS[i + 1:]:
            both = (drops[a] & drops[b]).float().mean().item()
            assert abs(both - p * p) < 5 * sd2, (a, b, both)


def test_sample_drops_extremes():
    """p = 0 drops nothing, p = 1 drops everything."""
    g = torch.Generator().manual_seed(0)
    assert all(not d.any() for d in sample_drops(1000, 0.0, g).values())
    assert all(d.all() for d in sample_drops(1000, 1.0, g).values())


def _captured_step(cond_drop, seed=7, precondition=True):
    """Run one training_step, capturing the drop masks the fusion network receives, and the
    masks sample_drops gives under the same generator state (training_step draws t, then the
    noise, then the drops from ``gen``)."""
    m = tiny_model(cond_drop=cond_drop, precondition=precondition)
    data = random_data(m)
    m.fit_motion_stats(data.motion)
    seen = []
    fusion_forward = m.fusion.forward

    def spy(conds, drop=None, return_weights=False):
        seen.append(drop)
        return fusion_forward(conds, drop, return_weights)

    m.fusion.forward = spy
    idx = torch.arange(len(data))
    terms = training_step(m, data, idx, torch.Generator().manual_seed(seed))
    ref = torch.Generator().manual_seed(seed)
    torch.randint(0, m.cfg.n_train_steps, (len(idx),), generator=ref)
    torch.randn(data.motion[idx].shape, generator=ref)
    expected = sample_drops(len(idx), cond_drop, ref)
    assert len(seen) == 1
    return m, seen[0], expected, terms


def test_training_step_passes_the_sampled_drops_to_the_fusion():
    """training_step drops each condition at cfg.cond_drop: the fusion sees exactly
    sample_drops(B, cfg.cond_drop, gen)."""
    _, drop, expected, _ = _captured_step(0.5)
    assert drop is not None and set(drop) == set(CONDITIONS)
    for c in CONDITIONS:
        assert torch.equal(drop[c].cpu(), expected[c]), c
    assert any(d.any() for d in drop.values()) and not all(d.all() for d in drop.values())


@pytest.mark.parametrize("cond_drop", [0.0, 1.0])
def test_training_step_drop_extremes(cond_drop):
    """cond_drop = 0 trains every row with every real condition; cond_drop = 1 only the nulls."""
    _, drop, _, _ = _captured_step(cond_drop)
    flat = torch.cat([(drop or {}).get(c, torch.zeros(12, dtype=torch.bool)) for c in CONDITIONS])
    assert bool((flat == bool(cond_drop)).all())


def test_the_nulls_are_trained_only_with_cond_drop():
    """With cond_drop > 0 the loss sends gradient into every learned null token; with
    cond_drop = 0 none reaches them (the bare network, so gradients flow from the first step)."""
    for cond_drop, trained in ((0.5, True), (0.0, False)):
        m, _, _, terms = _captured_step(cond_drop, precondition=False)
        terms["total"].backward()
        g = m.fusion.null.grad
        norms = torch.zeros(len(CONDITIONS)) if g is None else g.norm(dim=1)
        if trained:
            assert bool((norms > 1e-8).all()), norms
        else:
            assert bool((norms == 0).all()), norms


def test_trained_model_predicts_differently_under_the_null_condition():
    """A preconditioned model starts blind to its conditions (zero-initialised residual); after
    a few training steps with cond_drop > 0 its x0 prediction under the all-null condition
    differs from the one under the real conditions."""
    m = tiny_model(cond_drop=0.25)
    data = random_data(m)
    m.fit_motion_stats(data.motion)
    conds = data.conds(torch.arange(3))
    x0 = data.motion[:3]
    t = torch.tensor([2, 8, 15])
    x_t = m.schedule.q_sample(x0, t, torch.randn(x0.shape, generator=torch.Generator()
                                                 .manual_seed(0)))

    def gap():
        with torch.no_grad():
            return (m(x_t, t, m.condition(conds)) - m(x_t, t, m.null_condition(conds))).abs().max()

    assert gap().item() == 0.0
    gen = torch.Generator().manual_seed(0)
    for _ in range(3):                              # plain gradient steps (no optimiser import)
        m.zero_grad(set_to_none=True)
        training_step(m, data, torch.arange(len(data)), gen)["total"].backward()
        with torch.no_grad():
            for p in m.parameters():
                if p.grad is not None:
                    p -= 0.2 * p.grad
    assert gap().item() > 1e-5                      # ~3e-4 here; float noise is ~1e-7
