"""Stage 2 stated with exact values where a one-line slip would otherwise pass every test (each
test names the mutation it kills): the condition ablation's masks, the candidates' rank order,
the SDEdit start, classifier-free guidance's two branches, the chunk hand-over of ``refine``,
the fusion's token layout, and the foot-contact goals, pins and masks
(mrdlib.diffusion.refine / fusion / contact)."""
from __future__ import annotations

import importlib

import numpy as np
import pytest
import torch
from diffusion_helpers import W, random_conds, random_motion, tiny_model

from mrdlib.diffusion import CONDITIONS, FusionConfig, PairwiseFusion, generate, refine
from mrdlib.diffusion.contact import (
    ANKLE_HEIGHT,
    PLANT_HEIGHT,
    _foot_goals,
    pin_field,
    planted_mask,
)
from mrdlib.diffusion.layers import sinusoidal_embedding
from mrdlib.diffusion.longform import guidance_ramp
from mrdlib.diffusion.refine import condition_pair
from mrdlib.diffusion.sample import ddim_timesteps, sample_loop
from mrdlib.windows import slices_of, starts_covering

refine_module = importlib.import_module("mrdlib.diffusion.refine")
TIGHT = dict(rtol=0, atol=1e-6)


def lively_model(seed=0, **changes):
    """``tiny_model`` whose conditions matter: the candidate projection and the denoiser's output
    layer are zero-initialised by design (a fresh model ignores candidates and, preconditioned,
    every condition), so they get seeded random weights here; otherwise a test that a condition
    or a branch is used could never fail."""
    m = tiny_model(seed, **changes)
    g = torch.Generator().manual_seed(seed + 100)
    with torch.no_grad():
        for p in (m.fusion.proj["candidates"].weight, m.denoiser.output.weight,
                  m.denoiser.output.bias):
            p.copy_(0.3 * torch.randn(p.shape, generator=g))
    return m.eval()


def _close(a, b, **tol):
    torch.testing.assert_close(a, b, **(tol or TIGHT))


def _inputs(T, n_cands=2, seed=0):
    rng = np.random.default_rng(seed)
    mo = random_motion(T, seed)
    music = rng.normal(size=(T, 35)).astype(np.float32)
    music[:, -1] = np.arange(T) % 15 == 0
    cands = np.stack([random_motion(T, seed + 10 + k).to_vector() for k in range(n_cands)], 1)
    return mo, music, cands


# ---- the condition ablation (refine.condition_pair) -----------------------------------------
@pytest.mark.parametrize("nulled", [(), ("music",), ("beats", "candidates")])
def test_condition_pair_nulls_exactly_the_named_conditions(nulled):
    """Kills ``in nulled`` -> ``not in nulled`` (refine.py, the drop masks): the conditional
    branch is the model called with only ``nulled`` dropped, the unconditional one has every
    condition dropped."""
    m = lively_model()
    conds = random_conds(3, seed=5)
    cond, uncond = condition_pair(m, conds, nulled)
    only = m.condition(conds, {c: torch.full((3,), c in nulled) for c in CONDITIONS})
    _close(cond.memory, only.memory)
    _close(cond.film, only.film)
    null = m.null_condition(conds)
    _close(uncond.memory, null.memory)
    _close(uncond.film, null.film)
    # not vacuous: the full conditional branch differs from the unconditional one
    assert (m.condition(conds).memory - null.memory).abs().max() > 1e-2


def test_nulling_music_equals_the_model_without_music():
    """nulled=("music",) is the model called with music missing (its learned null) and every
    other condition kept; it differs from the full condition."""
    m = lively_model()
    conds = random_conds(2, seed=6)
    cond, _ = condition_pair(m, conds, ("music",))
    _close(cond.memory, m.condition({**conds, "music": None}).memory)
    assert (cond.memory - m.condition(conds).memory).abs().max() > 1e-2


# ---- candidates: the best K, best first -----------------------------------------------------
def test_refine_feeds_the_best_k_candidates_best_first(monkeypatch):
    """Kills reversing (or shifting) the rank slice ``[:, :, :K]`` in refine: given K + 1 ranked
    candidates per frame, the encoder receives exactly candidates 0..K-1 in that order, and the
    (K+1)-th changes nothing."""
    m = lively_model()
    K = m.cfg.fusion.n_candidates
    T = 30
    mo, music, cands = _inputs(T, n_cands=K + 1)
    seen = []
    real = m.encode_candidates
    monkeypatch.setattr(m, "encode_candidates", lambda c: seen.append(c.clone()) or real(c))
    out = refine(mo, music, cands, m, eta=0.0, steps=3, strength=0.5)
    starts = starts_covering(T, W, W // 2)
    assert len(seen) == 1 and seen[0].shape == (len(starts), K, W, 151)
    for k in range(K):
        np.testing.assert_array_equal(seen[0][:, k].numpy(), slices_of(cands[:, k], starts, W))
    best_k = refine(mo, music, cands[:, :K], m, eta=0.0, steps=3, strength=0.5)
    np.testing.assert_array_equal(out.rotations, best_k.rotations)
    other = refine(mo, music, cands[:, [0, 2]], m, eta=0.0, steps=3, strength=0.5)
    assert np.abs(other.rotations - out.rotations).max() > 1e-3     # ~1e-2: the second counts


# ---- SDEdit: the noise level actually used --------------------------------------------------
def _spy_sample_loop(monkeypatch):
    seen = {}

    def spy(x0_fn, x_T, schedule, timesteps, **kw):
        seen.update(x_T=x_T.clone(), ts=list(timesteps))
        return sample_loop(x0_fn, x_T, schedule, timesteps, **kw)

    monkeypatch.setattr(refine_module, "sample_loop", spy)
    return seen


def test_sdedit_starts_from_x_start_noised_to_the_first_timestep(monkeypatch):
    """Kills ``q_sample`` at ``ts[-1]`` instead of ``ts[0]`` (refine.generate): strength 0.5 over
    T = 20 steps starts at t_s = 10, so x_T = sqrt(abar_10) x_start + sqrt(1 - abar_10) noise,
    with noise the generator's first draw."""
    m = lively_model()
    seen = _spy_sample_loop(monkeypatch)
    B = 2
    x_start = torch.rand(B, W, 151, generator=torch.Generator().manual_seed(9)) * 2 - 1
    generate(m, random_conds(B), steps=5, eta=0.0, seed=3, x_start=x_start, strength=0.5)
    assert seen["ts"] == [10, 8, 5, 2, 0]
    noise = torch.randn((B, W, 151), generator=torch.Generator().manual_seed(3))
    abar = float(m.schedule.alphas_cumprod[10])
    assert 0.2 < 1 - abar < 0.9                      # a real part-way noise level, not t = 0
    _close(seen["x_T"], abar ** 0.5 * x_start + (1 - abar) ** 0.5 * noise)


def test_strength_one_starts_from_pure_noise(monkeypatch):
    m = lively_model()
    seen = _spy_sample_loop(monkeypatch)
    generate(m, random_conds(2), steps=5, eta=0.0, seed=4)
    assert seen["ts"][0] == 19
    assert torch.equal(seen["x_T"],
                       torch.randn((2, W, 151), generator=torch.Generator().manual_seed(4)))


# ---- classifier-free guidance: which branch gets the weight ---------------------------------
@pytest.mark.parametrize("eta,guidance_start", [(0.0, None), (0.7, 0.5)])
def test_generate_is_the_guided_sampler_written_out(eta, guidance_start):
    """Kills swapping cond/uncond in refine.generate's ``guided_x0`` call, dropping the weight,
    or swapping the ramp's arguments: generate equals DDIM run by hand with
    x0 = x0(uncond) + w_i (x0(cond) - x0(uncond)), the two branches predicted separately."""
    m = lively_model()
    conds = random_conds(2, seed=8)
    w = 2.5
    x = generate(m, conds, steps=4, eta=eta, guidance=w, guidance_start=guidance_start, seed=1)
    cond, uncond = m.condition(conds), m.null_condition(conds)
    ts = ddim_timesteps(m.cfg.n_train_steps, 4)

    def x0_fn(x_t, t, i):
        wi = w if guidance_start is None else guidance_ramp(i, len(ts), w, guidance_start)
        c = m.predict_x0(x_t, t, cond.memory, cond.film)
        u = m.predict_x0(x_t, t, uncond.memory, uncond.film)
        return u + wi * (c - u)

    gen = torch.Generator().manual_seed(1)
    with torch.no_grad():
        want = sample_loop(x0_fn, torch.randn((2, W, 151), generator=gen), m.schedule, ts,
                           eta=eta, generator=gen)
    _close(x, want, rtol=0, atol=1e-5)
    cond_only = generate(m, conds, steps=4, eta=eta, guidance=1.0, seed=1)
    assert (x - cond_only).abs().max() > 1e-3            # the guidance weight matters here


# ---- refine in chunks: the hand-over window -------------------------------------------------
def test_each_chunk_starts_with_the_previous_chunks_last_clean_window(monkeypatch):
    """Kills ``known = x[-1]`` -> ``x[0]`` and off-by-ones in the chunk bounds: with 7 windows and
    chunk_windows=3 the chunks are windows [0, 3), [2, 5), [4, 7); each chunk's music is those
    windows' music, and its first output window is exactly the previous chunk's last one (held at
    the known clean window, re-noised to every step's level, at the end noise-free)."""
    m = lively_model()
    T = 60
    mo, music, cands = _inputs(T)
    starts = starts_covering(T, W, W // 2)
    assert len(starts) == 7
    calls = []
    real = refine_module.generate

    def spy(model, conds, **kw):
        out = real(model, conds, **kw)
        calls.append((conds["music"].clone(), out.clone()))
        return out

    monkeypatch.setattr(refine_module, "generate", spy)
    refine(mo, music, cands, m, eta=0.0, steps=3, strength=0.5, chunk_windows=3)
    assert len(calls) == 3
    for (mus, _), (lo, b) in zip(calls, [(0, 3), (2, 5), (4, 7)]):
        np.testing.assert_array_equal(mus.numpy(), slices_of(music, starts[lo:b], W))
    for (_, prev), (_, out) in zip(calls, calls[1:]):
        _close(out[0], prev[-1], rtol=0, atol=1e-6)
        assert (out[1] - prev[-1]).abs().max() > 1e-3


def test_refine_moves_with_the_dancer():
    """Kills dropping the drift-free frame (or adding the drift back twice): the same dance
    shifted 25 m / -40 m gives the same refinement shifted by as much (the start, clamped to the
    training range, is taken in the drift-free frame)."""
    m = lively_model()
    mo, music, cands = _inputs(40)
    shift = np.array([25.0, 0.0, -40.0])
    a = refine(mo, music, cands, m, eta=0.0, steps=3, strength=0.4)
    b = refine(mo.copy(root=mo.root + shift), music, cands, m, eta=0.0, steps=3, strength=0.4)
    np.testing.assert_allclose(b.root, a.root + shift, rtol=0, atol=2e-4)
    np.testing.assert_allclose(b.rotations, a.rotations, rtol=0, atol=2e-3)


# ---- fusion: the tokens, exactly ------------------------------------------------------------
def test_fusion_tokens_are_content_plus_positions_plus_rank_plus_type():
    """Kills dropping the rank embedding, the candidate stride in the token positions, the
    per-token standardisation of the candidates, or a wrong type index: every token is
    projection + position + (rank) + type, written out."""
    cfg = FusionConfig.tiny()
    torch.manual_seed(0)
    f = PairwiseFusion(cfg).eval()
    torch.nn.init.normal_(f.proj["candidates"].weight)
    g = torch.Generator().manual_seed(2)
    B, T, K, S = 2, 16, cfg.n_candidates, cfg.candidate_stride
    N = T // S
    conds = {"music": torch.randn(B, T, cfg.music_dim, generator=g),
             "beats": torch.rand(B, T, cfg.beat_dim, generator=g),
             "candidates": 3 + 2 * torch.randn(B, K, N, cfg.candidate_dim, generator=g),
             "music_emb": torch.randn(B, cfg.emb_dim, generator=g)}
    with torch.no_grad():
        tok = f.tokens(conds)
        frame = sinusoidal_embedding(torch.arange(T), cfg.d)
        _close(tok["music"], f.proj["music"](conds["music"]) + frame + f.type_emb[0])
        _close(tok["beats"], f.proj["beats"](conds["beats"]) + frame + f.type_emb[1])
        c = conds["candidates"]
        std = (c - c.mean(-1, keepdim=True)) / (c.var(-1, unbiased=False, keepdim=True)
                                                + 1e-5).sqrt()
        want = (f.proj["candidates"](std) + frame[::S][None, None]
                + f.rank_emb[None, :, None] + f.type_emb[2])
        _close(tok["candidates"], want.reshape(B, K * N, cfg.d), rtol=0, atol=1e-5)
        _close(tok["music_emb"], f.proj["music_emb"](conds["music_emb"])[:, None]
               + f.type_emb[3])


# ---- foot contact: goals, pins, masks -------------------------------------------------------
A0 = np.array([[0.1, 0.08, 0.2]])
T0 = np.array([[0.1, 0.02, 0.35]])
PA = np.array([[0.10, 0.0, 0.0]])              # the ankle's full offset to its pin
PT = np.array([[0.03, -0.01, 0.20]])           # the toe's


@pytest.mark.parametrize("wa,wt,a_move,t_move", [
    (0.0, 1.0, PT, PT),                    # toe planted alone (heel up): carries the ankle
    (1.0, 0.0, PA, PA),                    # ankle planted alone: carries the toe
    (0.0, 0.25, 0.25 * PT, 0.25 * PT),     # toe easing in alone
    (0.5, 1.0, 0.5 * PA + 0.5 * PT, PT),   # toe planted, ankle half-way: a mean of the two
    (1.0, 1.0, PA, PT),                    # both planted: each at its own pin
])
def test_foot_goals_exact(wa, wt, a_move, t_move):
    """Kills the toe's weight used for the ankle (or max -> min) in ``_foot_goals``: with
    da = wa Pa and dt = wt Pt the goals are the hand-computed ones."""
    a, t = _foot_goals(A0, T0, wa * PA, np.array([[wa]]), wt * PT, np.array([[wt]]))
    np.testing.assert_allclose(a, A0 + a_move, rtol=0, atol=1e-12)
    np.testing.assert_allclose(t, T0 + t_move, rtol=0, atol=1e-12)


def test_pin_field_shares_a_short_gap_between_two_contacts():
    """Kills dropping the normalisation ``D[over] /= W[over]`` or carrying the ramp frame's own
    offset instead of the contact edge's: contacts [5, 9] and [12, 20], blend 3, a joint moving
    1 cm a frame along x. Pins: x = 0.07 and 0.16; the edges' offsets -0.02 (frame 9) and +0.04
    (frame 12); smoothstep weights 27/32, 1/2, 5/32 at 1, 2, 3 frames from a contact."""
    pos = np.zeros((30, 3))
    pos[:, 0] = np.arange(30) * 0.01
    D, w = pin_field(pos, [(5, 9), (12, 20)], blend=3)
    near, mid, far = 27 / 32, 0.5, 5 / 32
    for f, (w1, w2) in {10: (near, mid), 11: (mid, near)}.items():
        assert w[f] == 1.0
        assert D[f, 0] == pytest.approx((w1 * -0.02 + w2 * 0.04) / (w1 + w2), abs=1e-12)
    np.testing.assert_allclose(w[[2, 3, 4, 21, 22, 23]], [far, mid, near, near, mid, far])
    np.testing.assert_allclose(D[[2, 3, 4], 0], np.array([far, mid, near]) * (0.07 - 0.05))
    np.testing.assert_allclose(D[[21, 22, 23], 0], np.array([near, mid, far]) * (0.16 - 0.20))
    np.testing.assert_allclose(pos[5:10, 0] + D[5:10, 0], 0.07)
    np.testing.assert_allclose(pos[12:21, 0] + D[12:21, 0], 0.16)
    assert (D[[0, 1, 24, 29]] == 0).all() and (w[[0, 1, 24, 29]] == 0).all()
    assert (D[:, 1:] == 0).all()


def test_planted_mask_needs_both_frames_low_and_slow_with_the_ankle_raise():
    """Kills dropping ``low[:-1]`` or ``low[1:]``, the speed test, or the ankle raise applied to
    the wrong joints: one toe is low on frames 2-4; an ankle at
    ANKLE_HEIGHT + 4 cm is planted where a toe at that height is not; one planted-height ankle
    slides at 0.6 m/s. The toe comes down and lifts slowly (0.12 m/s), so only the height
    decides at its first and last low frame."""
    T = 7
    j = np.ones((T, 24, 3))
    j[:, 10, 1] = [0.2, 0.052, 0.048, 0.048, 0.048, 0.052, 0.2]   # left toe: low on frames 2-4
    j[:, 7, 1] = ANKLE_HEIGHT + PLANT_HEIGHT - 0.01           # left ankle: low for an ankle
    j[:, 11, 1] = ANKLE_HEIGHT + PLANT_HEIGHT - 0.01          # right toe, same height: not low
    j[:, 8, 1] = 0.01                                          # right ankle: low but sliding
    j[:, 8, 0] = np.arange(T) * 0.02                          # 0.6 m/s
    mask = planted_mask(j, 30.0, floor=0.0)                   # columns: FOOT_JOINTS (7, 8, 10, 11)
    np.testing.assert_array_equal(mask[:, 2], [0, 0, 0, 1, 1, 0, 0])
    np.testing.assert_array_equal(mask[:, 0], [0, 1, 1, 1, 1, 1, 1])
    assert not mask[:, 1].any() and not mask[:, 3].any()
