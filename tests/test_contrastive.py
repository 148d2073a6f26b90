"""Tests of mrdlib.contrastive on random tensors and a toy paired world (no audio, no synth)."""
from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from mrdlib.contrastive import (
    INIT_LOGIT_SCALE,
    MAX_LOGIT_SCALE,
    RVQVAE,
    AdaptiveLayer,
    ContrastiveConfig,
    ContrastiveModel,
    EMACodebook,
    MotionEncoder,
    MotionEncoderConfig,
    MusicEncoder,
    MusicEncoderConfig,
    ResidualVQ,
    RVQConfig,
    clamp_logit_scale,
    diagonal_score,
    embed_motion,
    embed_music,
    info_nce,
    log_power_spectrogram,
    partner_ranks,
    pretrain_rvq,
    raw_motion_features,
    raw_music_features,
    retrieval_metrics,
    retrieve,
    similarity_matrix,
    train_contrastive,
    translation_invariant,
)
from mrdlib.contrastive.motion_encoder import Resnet1D
from mrdlib.contrastive.train import CHECKPOINT_STATE
from mrdlib.data.windows import WindowSet
from mrdlib.errors import DataError, ModelError

torch.set_num_threads(1)

W = 16  # frames per toy window
SMALL_MOTION = MotionEncoderConfig(width=16, channels=16, embed_dim=8, dropout=0.0)
SMALL_MUSIC = MusicEncoderConfig(width=16, head_dim=16, embed_dim=8, dropout=0.0, resnet_width=4)


def small_config(**train) -> ContrastiveConfig:
    return ContrastiveConfig(window_s=W / 30, stride_s=W / 30, motion=SMALL_MOTION,
                             music=SMALL_MUSIC,
                             train=ContrastiveConfig().train.__class__(
                                 **{"epochs": 4, "batch_size": 16, "lr": 3e-3, "threads": 1,
                                    **train}))


def toy_windows(n=64, seed=0) -> WindowSet:
    """Paired windows whose music and motion share a per-window latent (and nothing else)."""
    world = np.random.default_rng(1234)                     # the same world for every seed
    to_music, to_motion = world.normal(size=(4, 35)), world.normal(size=(4, 151))
    rng = np.random.default_rng(seed)
    z = rng.normal(size=(n, 4))
    t = np.linspace(0, 1, W)
    wave = np.sin(2 * np.pi * (1 + np.abs(z[:, :1])) * t[None])            # (n, W)
    music = (z @ to_music)[:, None, :] * wave[..., None]
    motion = (z @ to_motion)[:, None, :] * wave[..., None]
    music = music + 0.1 * rng.normal(size=music.shape)
    motion = motion + 0.1 * rng.normal(size=motion.shape)
    return WindowSet(motion.astype(np.float32), music.astype(np.float32),
                     np.zeros((n, W, 3), np.float32), np.arange(n) // 4, np.arange(n) // 4,
                     (np.arange(n) % 4) * W, tuple(f"s{i}" for i in range(n // 4)))


def unit(x):
    return torch.nn.functional.normalize(x, dim=-1)


# ---- InfoNCE, Eq. (1) --------------------------------------------------------------------------

def info_nce_by_hand(m, d, scale):
    """Eq. (1) written term by term (sums over j in the denominators)."""
    n, total = len(m), 0.0
    s = [[float(m[i] @ d[j]) * math.exp(scale) for j in range(n)] for i in range(n)]
    for i in range(n):
        total -= math.log(math.exp(s[i][i]) / sum(math.exp(s[i][j]) for j in range(n)))
        total -= math.log(math.exp(s[i][i]) / sum(math.exp(s[j][i]) for j in range(n)))
    return total / (2 * n)


@settings(max_examples=20, deadline=None)
@given(st.integers(2, 6), st.floats(0.0, 3.0), st.integers(0, 10_000))
def test_info_nce_matches_the_equation(n, scale, seed):
    g = torch.Generator().manual_seed(seed)
    m, d = unit(torch.randn(n, 5, generator=g)), unit(torch.randn(n, 5, generator=g))
    got = float(info_nce(m, d, torch.tensor(scale)))
    assert got == pytest.approx(info_nce_by_hand(m.double(), d.double(), scale), rel=1e-5, abs=1e-6)
    # symmetric
    assert got == pytest.approx(float(info_nce(d, m, torch.tensor(scale))), rel=1e-5, abs=1e-6)


def test_info_nce_limits():
    e = unit(torch.randn(8, 16))
    same = e[:1].repeat(8, 1)                                   # no information: loss = log N
    assert float(info_nce(same, same, torch.tensor(1.0))) == pytest.approx(math.log(8), rel=1e-5)
    eye = torch.eye(8)                                          # perfect pairs, sharp temperature
    assert float(info_nce(eye, eye, torch.tensor(MAX_LOGIT_SCALE))) < 1e-3


def test_same_music_windows_are_not_negatives():
    g = torch.Generator().manual_seed(0)
    m, d = unit(torch.randn(4, 5, generator=g)), unit(torch.randn(4, 5, generator=g))
    scale = torch.tensor(1.5)
    distinct = torch.arange(4)
    assert float(info_nce(m, d, scale, distinct)) == pytest.approx(float(info_nce(m, d, scale)))
    # windows 0 and 1 share music: the loss must equal Eq. (1) with (0,1) and (1,0) left out
    same = torch.tensor([7, 7, 8, 9])
    logits = scale.exp() * m @ d.T
    keep = ~torch.eye(4, dtype=torch.bool) & (same[:, None] == same[None, :])
    ref_rows = [-(logits[i, i] - torch.logsumexp(logits[i][~keep[i]], 0)) for i in range(4)]
    ref_cols = [-(logits[i, i] - torch.logsumexp(logits[:, i][~keep[:, i]], 0)) for i in range(4)]
    ref = (torch.stack(ref_rows).mean() + torch.stack(ref_cols).mean()) / 2
    assert float(info_nce(m, d, scale, same)) == pytest.approx(float(ref), rel=1e-5)
    assert float(info_nce(m, d, scale, same)) != pytest.approx(float(info_nce(m, d, scale)))


def test_logit_scale_initial_value_and_clamp():
    model = ContrastiveModel(small_config())
    assert model.logit_scale.item() == pytest.approx(math.log(1 / 0.07))
    assert INIT_LOGIT_SCALE == pytest.approx(math.log(1 / 0.07))
    p = torch.nn.Parameter(torch.tensor(9.0))
    clamp_logit_scale(p)
    assert p.item() == pytest.approx(math.log(100))
    p.data.fill_(-2.0)
    clamp_logit_scale(p)
    assert p.item() == 0.0


# ---- encoders ----------------------------------------------------------------------------------

def test_motion_encoder_shapes_and_unit_norm():
    enc = MotionEncoder(SMALL_MOTION).eval()
    x = torch.randn(3, 24, 151)
    assert enc.encode_tokens(x).shape == (3, 6, 16)
    e = enc(x)
    assert e.shape == (3, 8)
    assert torch.allclose(e.norm(dim=-1), torch.ones(3), atol=1e-5)
    with pytest.raises(DataError, match="divisible by 4"):
        enc.encode_tokens(torch.randn(2, 22, 151))
    with pytest.raises(DataError, match="151"):
        enc(torch.randn(2, 24, 150))


def test_momask_shape_dilations_and_downsampling():
    res = Resnet1D(8, depth=3, growth=3, dropout=0.0)
    assert [b.conv_dilated.dilation[0] for b in res] == [9, 3, 1]
    enc = MotionEncoder(MotionEncoderConfig.paper())
    strided = [m for m in enc.backbone.modules()
               if isinstance(m, torch.nn.Conv1d) and m.stride[0] == 2]
    assert len(strided) == 2 and all(m.kernel_size[0] == 4 for m in strided)
    assert enc.downsample == 4 and enc.config.width == enc.config.channels == 512


@settings(max_examples=10, deadline=None)
@given(st.floats(-5, 5), st.floats(-5, 5))
def test_motion_embedding_is_translation_invariant(dx, dz):
    enc = MotionEncoder(SMALL_MOTION).eval()
    x = torch.randn(2, 16, 151)
    shifted = x.clone()
    shifted[..., 4] += dx
    shifted[..., 6] += dz
    assert torch.allclose(enc(x), enc(shifted), atol=1e-5)
    assert torch.allclose(translation_invariant(x)[..., 5], x[..., 5])       # height kept


def test_translation_invariant_is_root_velocity():
    x = torch.zeros(1, 5, 151)
    x[0, :, 4] = torch.tensor([0.0, 1.0, 3.0, 6.0, 10.0])
    assert translation_invariant(x)[0, :, 4].tolist() == [1.0, 1.0, 2.0, 3.0, 4.0]


def test_music_encoders_both_kinds():
    feat = MusicEncoder(SMALL_MUSIC).eval()
    assert feat(torch.randn(2, 16, 35)).shape == (2, 8)
    with pytest.raises(DataError, match="35"):
        feat(torch.randn(2, 16000))
    spec = MusicEncoder(MusicEncoderConfig(kind="spectrogram", resnet_width=4, head_dim=16,
                                           embed_dim=8)).eval()
    e = spec(torch.randn(2, 16000))
    assert e.shape == (2, 8) and torch.allclose(e.norm(dim=-1), torch.ones(2), atol=1e-5)
    with pytest.raises(DataError, match="audio"):
        spec(torch.randn(2, 16, 35))
    with pytest.raises(DataError, match="kind"):
        MusicEncoderConfig(kind="jukebox")


def test_log_power_spectrogram_matches_a_manual_dft():
    torch.manual_seed(0)
    audio = torch.randn(1, 4000, dtype=torch.float64)
    spec = log_power_spectrogram(audio)
    assert spec.shape == (1, 257, 4000 // 353 + 1)
    frame = 3                                       # centred frame k starts at k*hop - 256
    padded = torch.nn.functional.pad(audio, (256, 256), mode="reflect")
    seg = padded[0, frame * 353: frame * 353 + 512]
    power = torch.fft.rfft(seg * torch.hann_window(512, dtype=torch.float64)).abs() ** 2
    assert torch.allclose(spec[0, :, frame], torch.log(power.clamp_min(1e-10)), atol=1e-6)


def test_adaptive_layer_is_residual():
    layer = AdaptiveLayer(6, 4)
    torch.nn.init.zeros_(layer.block[-1].weight)
    torch.nn.init.zeros_(layer.block[-1].bias)
    x = torch.randn(3, 6)
    assert torch.allclose(layer(x), layer.out(x))


# ---- residual VQ ------------------------------------------------------------------------------

def test_ema_codebook_moves_codes_towards_assigned_mean_and_resets_dead_codes():
    cb = EMACodebook(4, 2, decay=0.5, dead_threshold=0.3)
    cb.codes.copy_(torch.tensor([[0.0, 0.0], [10.0, 10.0], [20.0, 0.0], [0.0, 20.0]]))
    cb.code_sum.copy_(cb.codes)
    z = torch.tensor([[1.0, 1.0]] * 8)
    idx = cb.nearest(z)
    assert idx.tolist() == [0] * 8
    n_reset = cb.update(z, idx)
    assert torch.allclose(cb.codes[0], torch.tensor([8 * 0.5 / (0.5 + 4)] * 2))   # EMA mean pull
    assert n_reset == 0
    cb.update(z, idx)                                             # unused codes: usage 0.25 < 0.3
    assert all(torch.allclose(cb.codes[k], z[0]) for k in (1, 2, 3))


def test_residual_vq_straight_through_and_residual_gets_smaller():
    torch.manual_seed(0)
    z = torch.randn(4, 8, 10, requires_grad=True)
    rvq = ResidualVQ(8, RVQConfig(n_quantizers=3, codebook_size=16, quantizer_dropout=0.0))
    rvq.train()
    for _ in range(20):                                           # let the EMA codebooks fit
        rvq(z.detach())
    rvq.eval()
    errors = []
    for q in range(1, 4):
        part = ResidualVQ(8, RVQConfig(n_quantizers=q, codebook_size=16)).eval()
        part.codebooks = torch.nn.ModuleList(list(rvq.codebooks)[:q])
        z_hat, idx, _ = part(z)
        errors.append((z_hat - z).pow(2).mean().item())
        assert idx.shape == (4, 10, q)
    assert errors[0] > errors[1] > errors[2]
    z_hat, _, commit = rvq(z)
    z_hat.sum().backward()
    assert torch.allclose(z.grad, torch.ones_like(z))             # straight-through estimator
    assert commit.item() > 0


def test_rvq_pretraining_reduces_reconstruction_loss():
    cfg = small_config().replace(rvq={"epochs": 6, "batch_size": 16, "lr": 3e-3,
                                      "codebook_size": 8})
    model = ContrastiveModel(cfg)
    ws = toy_windows(32)
    model.fit_input_stats(ws.music, ws.motion)
    losses = pretrain_rvq(model, ws.motion, progress=False)
    assert len(losses) == 6 and losses[-1] < losses[0]
    vae = RVQVAE(model.motion_encoder, cfg.rvq)
    total, parts = vae(torch.as_tensor(ws.motion[:4]))
    assert set(parts) == {"recon", "commit"} and total.item() > 0


# ---- retrieval and similarity -------------------------------------------------------------------

def test_retrieve_matches_brute_force_and_excludes_groups():
    rng = np.random.default_rng(0)
    q = rng.normal(size=(5, 4)).astype(np.float32)
    b = rng.normal(size=(12, 4)).astype(np.float32)
    idx, scores = retrieve(q, b, k=3)
    assert (idx == np.argsort(-(q @ b.T), axis=1)[:, :3]).all()
    assert np.allclose(scores, np.sort(q @ b.T, axis=1)[:, ::-1][:, :3])
    qg, bg = np.arange(5) % 3, np.arange(12) % 3
    idx, _ = retrieve(q, b, k=4, exclude=(qg, bg))
    assert (bg[idx] != qg[:, None]).all()
    with pytest.raises(DataError, match="k"):
        retrieve(q, b, k=13)
    with pytest.raises(DataError, match="exclude"):
        retrieve(q, b, k=2, exclude=np.zeros((5, 3), bool))


def test_retrieval_metrics_and_ranks():
    sims = np.eye(6)
    m = retrieval_metrics(sims)
    assert (m.recall_at_1, m.median_rank, m.n_candidates, m.chance_at_1) == (1.0, 1.0, 6, 1 / 6)
    sims = 0.5 * np.eye(6)
    sims[0, 1] = sims[1, 0] = 1.0                      # queries 0 and 1 prefer each other's partner
    assert partner_ranks(sims).tolist() == [2, 2, 1, 1, 1, 1]
    assert retrieval_metrics(sims).recall_at_1 == pytest.approx(4 / 6)


@settings(max_examples=20, deadline=None)
@given(st.floats(0.1, 10), st.floats(-5, 5), st.integers(0, 1000))
def test_diagonal_score_is_affine_invariant(a, b, seed):
    s = np.random.default_rng(seed).normal(size=(8, 8)) + 3 * np.eye(8)
    assert diagonal_score(a * s + b) == pytest.approx(diagonal_score(s), rel=1e-6)
    assert diagonal_score(s) > 1.0


def test_raw_features_are_centred_unit_envelopes():
    rng = np.random.default_rng(1)
    music, motion = rng.normal(size=(3, 16, 35)), rng.normal(size=(3, 16, 151))
    for r in (raw_music_features(music), raw_motion_features(motion)):
        assert r.shape == (3, 16)
        assert np.allclose(r.mean(1), 0, atol=1e-9) and np.allclose(np.linalg.norm(r, axis=1), 1)
    sims = similarity_matrix(music, motion, learned=False)
    assert sims.shape == (3, 3) and np.all(np.abs(sims) <= 1 + 1e-9)
    with pytest.raises(DataError, match="model"):
        similarity_matrix(music, motion, learned=True)


# ---- training ----------------------------------------------------------------------------------

def test_training_learns_the_toy_pairing_and_is_deterministic():
    train, test = toy_windows(96, seed=0), toy_windows(32, seed=1)
    cfg = small_config(epochs=16, lr=1e-3)
    r1 = train_contrastive(cfg, train, val_windows=test, progress=False)
    r2 = train_contrastive(cfg, train, val_windows=test, progress=False)
    e1, e2 = embed_motion(r1.model, test), embed_motion(r2.model, test)
    assert np.array_equal(e1, e2) and np.array_equal(embed_music(r1.model, test),
                                                     embed_music(r2.model, test))
    h = r1.history
    assert h["epoch"] == list(range(1, 17)) and h["loss"][-1] < h["loss"][0]
    assert all(0.01 <= t <= 1.0 for t in h["temperature"])
    assert h["temperature"][-1] < h["temperature"][0] - 1e-3         # learnt: it sharpens
    learned = retrieval_metrics(similarity_matrix(test, None, r1.model)).recall_at_1
    assert learned > 3 * (1 / len(test))                          # far above chance
    assert learned == h["val_recall_at_1"][-1]
    r3 = train_contrastive(small_config(epochs=2, seed=1), train, progress=False)
    r1_short = train_contrastive(small_config(epochs=2), train, progress=False)
    e1 = embed_motion(r1_short.model, test)
    assert not np.array_equal(embed_motion(r3.model, test), e1)   # the seed matters


def test_resume_equals_uninterrupted_training(tmp_path):
    train = toy_windows(48)
    full = train_contrastive(small_config(epochs=4), train, progress=False)
    train_contrastive(small_config(epochs=2), train, checkpoint_dir=tmp_path, progress=False)
    # the 2-epoch run's checkpoint continues under the 4-epoch config: rewrite its epoch budget
    import json
    state = json.loads((tmp_path / CHECKPOINT_STATE).read_text())
    state["config"]["train"]["epochs"] = 4
    (tmp_path / CHECKPOINT_STATE).write_text(json.dumps(state))
    resumed = train_contrastive(small_config(epochs=4), train, checkpoint_dir=tmp_path, resume=True,
                                progress=False)
    assert np.array_equal(embed_motion(full.model, train), embed_motion(resumed.model, train))
    assert resumed.history["epoch"] == [1, 2, 3, 4]
    with pytest.raises(ModelError, match="another config"):
        train_contrastive(small_config(epochs=4, lr=1e-2), train, checkpoint_dir=tmp_path,
                          resume=True, progress=False)


def test_training_rejects_mismatched_windows():
    with pytest.raises(DataError, match="frames"):
        train_contrastive(small_config().replace(window_s=1.0), toy_windows(8), progress=False)


def test_save_load_round_trip_and_corruption(tmp_path):
    ws = toy_windows(8)
    model = ContrastiveModel(small_config()).fit_input_stats(ws.music, ws.motion).eval()
    model.save(tmp_path / "m", meta={"note": "x"})
    loaded = ContrastiveModel.load(tmp_path / "m")
    assert loaded.meta == {"note": "x"} and loaded.config == model.config
    assert np.array_equal(embed_music(model, ws), embed_music(loaded, ws))
    assert np.array_equal(embed_motion(model, ws), embed_motion(loaded, ws))
    (tmp_path / "m" / "model.safetensors").write_bytes(b"not a safetensors file")
    with pytest.raises(ModelError, match="could not read"):
        ContrastiveModel.load(tmp_path / "m")
    with pytest.raises(ModelError, match="found nothing"):
        ContrastiveModel.load(tmp_path / "missing")


def test_config_round_trip_and_profiles():
    for cfg in (ContrastiveConfig.tiny(), ContrastiveConfig.paper()):
        assert ContrastiveConfig.from_dict(cfg.to_dict()) == cfg
    paper = ContrastiveConfig.paper()
    assert paper.music.kind == "spectrogram" and paper.rvq.n_quantizers == 6
    assert paper.rvq.codebook_size == 512 and paper.rvq.commitment == 0.02
    assert ContrastiveConfig.tiny().window_frames() % 4 == 0


def test_spectrogram_variant_trains_end_to_end():
    ws = toy_windows(16)
    audio = np.random.default_rng(0).normal(size=(16, 8000)).astype(np.float32)
    ws = WindowSet(ws.motion, ws.music, ws.beats, ws.seq, ws.music_id, ws.start, ws.names, ws.fps,
                   audio)
    cfg = small_config(epochs=1, batch_size=8).replace(music={"kind": "spectrogram"})
    r = train_contrastive(cfg, ws, progress=False)
    assert embed_music(r.model, ws).shape == (16, 8) and r.model.music_input == "spectrogram"
    no_audio = ws.subset(np.arange(16))
    no_audio = WindowSet(*[getattr(no_audio, f) for f in ("motion", "music", "beats", "seq",
                                                          "music_id", "start", "names", "fps")])
    with pytest.raises(DataError, match="audio"):
        train_contrastive(cfg, no_audio, progress=False)
