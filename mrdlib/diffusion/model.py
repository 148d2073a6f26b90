"""The stage-2 model: pairwise fusion + EDGE denoiser + cosine schedule + normalisers, with its
configuration (``DiffusionConfig.tiny()`` / ``.paper()``) saved beside every checkpoint.

``DiffusionModel`` binds the pieces but keeps them apart: ``condition`` runs the fusion once per
sample and returns a ``Conditioning``; ``forward(x_t, t, cond)`` is one denoiser call; the
samplers in ``sample.py`` only see a function of (x_t, t).
"""
from __future__ import annotations

import dataclasses
import json
import os
from dataclasses import dataclass, field

import numpy as np
import torch
from torch import nn

from ..config_check import check_config, check_model_size
from ..errors import ModelError, describe
from ..model_folder import CONFIG_FILE, WEIGHTS_FILE, read_model_folder, save_model_folder
from ..motion import MotionNormalizer
from .denoiser import Denoiser, DenoiserConfig
from .fusion import CONDITIONS, FusionConfig, PairwiseFusion
from .losses import LossWeights, contact_loss_fn
from .sample import Conditioning
from .schedule import Schedule


@dataclass(frozen=True)
class DiffusionConfig:
    """Sizes and sampling settings of stage 2 (EDGE's values in ``paper()``)."""

    window: int = 60                 # frames per training/long-form window (EDGE: 150 = 5 s)
    n_train_steps: int = 1000        # diffusion steps T (EDGE: 1000): the course refinement
                                     # starts at t_s = 3, a noise level T = 50 cannot express
    sample_steps: int = 10           # DDIM steps at inference (EDGE: 50)
    eta: float = 1.0                 # DDIM eta (EDGE: 1); tests use 0 for determinism
    guidance: float = 2.0            # classifier-free guidance weight w (EDGE: 2)
    cond_drop: float = 0.25          # per-condition drop probability in training (EDGE: 0.25)
    retrieval: bool = True           # False: the diffusion-only baseline (candidates always null)
    precondition: bool = True        # x0_hat = linear denoiser + learned residual (EDGE: False)
    fusion: FusionConfig = field(default_factory=FusionConfig.tiny)
    denoiser: DenoiserConfig = field(default_factory=DenoiserConfig.tiny)
    loss_weights: LossWeights = field(default_factory=LossWeights)
    contact_loss: str = "edge"       # L_contact's form: "edge" (EDGE's code) or "paper" (Eq. (8)
                                     # as printed); see losses.CONTACT_LOSSES

    @classmethod
    def tiny(cls, **changes) -> "DiffusionConfig":
        return dataclasses.replace(cls(), **changes)

    @classmethod
    def paper(cls, **changes) -> "DiffusionConfig":
        return dataclasses.replace(cls(window=150, n_train_steps=1000, sample_steps=50,
                                       precondition=False, fusion=FusionConfig.paper(),
                                       denoiser=DenoiserConfig.paper(),
                                       loss_weights=LossWeights.paper(), contact_loss="paper"),
                                   **changes)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "DiffusionConfig":
        d = dict(d)
        try:
            d["fusion"] = FusionConfig(**d["fusion"])
            d["denoiser"] = DenoiserConfig(**d["denoiser"])
            d["loss_weights"] = LossWeights(**d["loss_weights"])
            return cls(**d)
        except (KeyError, TypeError) as e:
            raise ModelError(f"diffusion config: expected the fields of DiffusionConfig, "
                             f"found {e}") from None


class DiffusionModel(nn.Module):
    """Stage 2 as one module.

    candidate_encoder: frozen module with ``encode_tokens(x (B, W, 151)) -> (B, W/4, C)`` (the
    contrastive motion encoder), not part of this model's state; music_embedder: callable
    ``embed(music (N, W, 35), audio (N, S) at 16 kHz or None) -> (N, E)`` with an attribute
    ``reads_audio`` (True when it needs the audio; the contrastive music embedding, see
    ``mrdlib.diffusion.data.contrastive_music_embedder``), also external.
    """

    def __init__(self, cfg: DiffusionConfig, normalizer: MotionNormalizer, *,
                 music_mean=None, music_std=None, candidate_encoder=None, music_embedder=None):
        super().__init__()
        contact_loss_fn(cfg.contact_loss)            # an unknown form fails here, not in training
        if cfg.fusion.d != cfg.denoiser.d:
            raise ModelError(f"DiffusionConfig: fusion width {cfg.fusion.d} must equal denoiser "
                             f"width {cfg.denoiser.d}")
        self.cfg = cfg
        self.fusion = PairwiseFusion(cfg.fusion)
        self.denoiser = Denoiser(cfg.denoiser)
        self.schedule = Schedule.cosine(cfg.n_train_steps)
        self.normalizer = normalizer
        nm = cfg.fusion.music_dim
        self.register_buffer("music_mean",
                             torch.as_tensor(np.zeros(nm) if music_mean is None else music_mean,
                                             dtype=torch.float32))
        self.register_buffer("music_std",
                             torch.as_tensor(np.ones(nm) if music_std is None else music_std,
                                             dtype=torch.float32))
        # mean pose and per-frequency power of the normalised training motion (linear denoiser)
        self.register_buffer("motion_mean", torch.zeros(cfg.denoiser.motion_dim))
        self.register_buffer("motion_psd", torch.ones(cfg.window + 1, cfg.denoiser.motion_dim))
        if cfg.precondition:        # start as the linear denoiser; the network learns the residual
            nn.init.zeros_(self.denoiser.output.weight)
            nn.init.zeros_(self.denoiser.output.bias)
        self._external = {"candidate_encoder": candidate_encoder, "music_embedder": music_embedder}

    # ---- the linear denoiser (preconditioning) -----------------------------------------------
    @torch.no_grad()
    def fit_motion_stats(self, motion: torch.Tensor) -> "DiffusionModel":
        """Mean pose (D,) and power spectrum (W + 1, D) of normalised training windows (N, W, D),
        the statistics of ``linear_denoiser``. Each window is mirrored to 2W frames first (as the
        denoiser does), so the spectrum has no edge jump."""
        x = torch.as_tensor(motion, dtype=torch.float32)
        if x.dim() != 3 or x.shape[1] != self.cfg.window:
            raise ModelError(f"fit_motion_stats: expected (N, {self.cfg.window}, D) windows, "
                             f"found {tuple(x.shape)}")
        self.motion_mean.copy_(x.reshape(-1, x.shape[-1]).mean(0))
        spec = torch.fft.rfft(_mirror(x - self.motion_mean), dim=1)       # (N, W + 1, D)
        self.motion_psd.copy_((spec.abs() ** 2).mean(0).div(2 * x.shape[1]).clamp(min=1e-8))
        return self

    def linear_denoiser(self, x_t: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        """The best *linear* guess of x_0 from x_t: a Wiener filter over time, per dimension and
        frequency f of the (mirrored) window:

            X0_lin(f) = sqrt(abar_t) S(f) / (abar_t S(f) + 1 - abar_t) * X_t(f)  (around the mean)

        with S(f) the training data's power spectrum (``fit_motion_stats``) and white noise of
        variance 1 - abar_t. Motion is smooth, so at small t the filter removes the noise above
        the dance's own frequencies (the jitter a per-frame filter passes through); at t = 0 it is
        the identity where S >> 1 - abar, at t = T the mean pose. With ``cfg.precondition`` the
        network predicts only the residual x0_hat - x0_lin (the idea of Karras et al. 2022's
        preconditioning), so a small model trained for minutes starts from this filter."""
        abar = self.schedule.abar(t, x_t).to(x_t.dtype)                     # (B, 1, 1)
        T = x_t.shape[1]
        psd = self.motion_psd
        if T != self.cfg.window:                   # another length: the same spectrum, resampled
            f_have = torch.linspace(0, 1, psd.shape[0], device=psd.device)
            f_want = torch.linspace(0, 1, T + 1, device=psd.device)
            psd = _interp(f_want, f_have, psd)
        gain = abar.sqrt() * psd / (abar * psd + (1 - abar))                  # (B, T + 1, D)
        y = torch.fft.rfft(_mirror(x_t - abar.sqrt() * self.motion_mean), dim=1)
        return self.motion_mean + torch.fft.irfft(gain * y, n=2 * T, dim=1)[:, :T]

    # ---- external frozen parts ---------------------------------------------------------------
    @property
    def candidate_encoder(self):
        return self._external["candidate_encoder"]

    @property
    def music_embedder(self):
        return self._external["music_embedder"]

    def attach(self, candidate_encoder=None, music_embedder=None) -> "DiffusionModel":
        """Attach the frozen contrastive encoders (after loading a checkpoint)."""
        if candidate_encoder is not None:
            for p in candidate_encoder.parameters():
                p.requires_grad_(False)
            self._external["candidate_encoder"] = candidate_encoder.eval()
        if music_embedder is not None:
            self._external["music_embedder"] = music_embedder
        return self

    @torch.no_grad()
    def encode_candidates(self, candidates: torch.Tensor) -> torch.Tensor:
        """(B, K, W, 151) *unnormalised* candidate motion -> (B, K, N, C) frozen encoder tokens."""
        if self.candidate_encoder is None:
            raise ModelError("encode_candidates: no candidate encoder attached (model.attach(...))")
        B, K, W, D = candidates.shape
        tok = self.candidate_encoder.encode_tokens(candidates.reshape(B * K, W, D).float())
        return tok.reshape(B, K, tok.shape[1], tok.shape[2])

    # ---- conditioning (once per sample) ----------------------------------------------------
    def condition(self, conds: dict, drop: dict | None = None) -> Conditioning:
        """Fuse the conditions (dict of tensors, see fusion.py; music unnormalised, candidates as
        encoder tokens) -> Conditioning(memory, film). The baseline (retrieval=False) always drops
        the candidates."""
        conds = dict(conds)
        if conds.get("music") is not None:
            conds["music"] = (conds["music"] - self.music_mean) / self.music_std
        if not self.cfg.retrieval:
            conds["candidates"] = None
        out = self.fusion(conds, drop)
        return Conditioning(out.memory, out.pooled)

    def null_condition(self, conds: dict) -> Conditioning:
        """Every condition replaced by its learned null (the unconditional branch of CFG)."""
        ref = next(v for v in conds.values() if v is not None)
        drop = {c: torch.ones(ref.shape[0], dtype=torch.bool, device=ref.device)
                for c in CONDITIONS}
        return self.condition(conds, drop)

    def save(self, folder, meta: dict | None = None) -> None:
        """Write ``folder/model.safetensors`` + ``folder/config.json`` (see ``save_model``)."""
        save_model(folder, self, {"meta": meta or {}})

    def forward(self, x_t, t, cond: Conditioning | None = None, *, conds: dict | None = None,
                drop: dict | None = None):
        """x0_hat (B, T, 151). Give ``cond`` (sampling: fused once, reused every step) or the raw
        ``conds`` (+ ``drop``) to fuse inside this call (training: one call, so that a
        DistributedDataParallel wrapper sees the whole graph)."""
        if cond is None:
            cond = self.condition(conds, drop)
        return self.predict_x0(x_t, t, cond.memory, cond.film)

    def predict_x0(self, x_t, t, memory, film):
        """x0_hat (B, T, 151) from the fused ``memory``/``film``: the denoiser's output, plus the
        linear denoiser when ``cfg.precondition`` (samplers call this, never the bare denoiser)."""
        x0_hat = self.denoiser(x_t, t, memory, film)
        if self.cfg.precondition:
            x0_hat = x0_hat + self.linear_denoiser(x_t, t)
        return x0_hat



def _mirror(x: torch.Tensor) -> torch.Tensor:
    """(B, T, D) -> (B, 2T, D): the window followed by itself reversed (an even extension, so a
    Fourier filter sees no jump between the last frame and the first)."""
    return torch.cat([x, x.flip(1)], dim=1)


def _interp(x: torch.Tensor, xp: torch.Tensor, fp: torch.Tensor) -> torch.Tensor:
    """Linear interpolation of the columns of fp (len(xp), D) at x (xp increasing), like
    ``numpy.interp`` per column -> (len(x), D)."""
    i = torch.searchsorted(xp, x).clamp(1, len(xp) - 1)
    w = ((x - xp[i - 1]) / (xp[i] - xp[i - 1]))[:, None]
    return fp[i - 1] + w * (fp[i] - fp[i - 1])


def seeded_model(seed: int, cfg: DiffusionConfig, normalizer: MotionNormalizer,
                 **kwargs) -> DiffusionModel:
    """A ``DiffusionModel`` whose initial weights depend on ``seed`` only (not on whatever used
    torch's global generator before), without disturbing that generator."""
    with torch.random.fork_rng():
        torch.manual_seed(seed)
        return DiffusionModel(cfg, normalizer, **kwargs)


# ---- the model folder: weights (safetensors) + config JSON ----------------------------------
MODEL_FILE = WEIGHTS_FILE               # EMA weights (what sampling uses)


def _config_dict(model: DiffusionModel, extra: dict | None = None) -> dict:
    """What ``config.json`` holds: the DiffusionConfig, the normaliser and ``extra``."""
    return {"diffusion": model.cfg.to_dict(), "normalizer": model.normalizer.state_dict(),
            **(extra or {})}


def _config_json(model: DiffusionModel, extra: dict | None = None) -> str:
    return json.dumps(_config_dict(model, extra), indent=1)


def _check_normalizer(state, where: str) -> None:
    """A saved normaliser: ``min``/``max`` lists of MOTION_DIM finite numbers, ``eps`` > 0."""
    from ..motion import MOTION_DIM
    for key in ("min", "max"):
        v = state.get(key)
        if not (isinstance(v, list) and len(v) == MOTION_DIM and all(
                type(x) in (int, float) and np.isfinite(x) and abs(x) < 3e38 for x in v)):
            raise ModelError(f"{where}: normalizer.{key}: expected a list of {MOTION_DIM} finite "
                             f"float32 numbers, found {describe(v)}")
    eps = state.get("eps", 1e-6)
    if not (type(eps) in (int, float) and np.isfinite(eps) and 0 < eps < 1):
        raise ModelError(f"{where}: normalizer.eps: expected a number in (0, 1), found "
                         f"{describe(eps)}")


def save_model(out_dir, model: DiffusionModel, extra: dict | None = None) -> None:
    """Weights (safetensors) + config JSON (the DiffusionConfig, the normaliser, ``extra``)."""
    save_model_folder(out_dir, model.state_dict(), _config_dict(model, extra))


def load_model(out_dir, *, candidate_encoder=None, music_embedder=None) -> DiffusionModel:
    """Rebuild a DiffusionModel from ``save_model``'s folder (raises ModelError when missing or
    mismatched)."""
    state, meta = read_model_folder(out_dir, "diffusion checkpoint")
    cfg_path, w_path = os.path.join(out_dir, CONFIG_FILE), os.path.join(out_dir, MODEL_FILE)
    for key in ("diffusion", "normalizer"):
        if not isinstance(meta.get(key), dict):
            raise ModelError(f"{cfg_path}: expected a {key!r} object, found "
                             f"{describe(meta.get(key))}")
    check_config(DiffusionConfig, meta["diffusion"], cfg_path)     # types and ranges first
    _check_normalizer(meta["normalizer"], cfg_path)
    try:
        cfg = DiffusionConfig.from_dict(meta["diffusion"])
        norm = MotionNormalizer.from_state_dict(meta["normalizer"])
    except (KeyError, TypeError, ValueError) as e:
        raise ModelError(f"{cfg_path}: expected a diffusion config JSON, found an error "
                         f"({type(e).__name__}: {e})") from None
    if cfg.sample_steps > cfg.n_train_steps:
        raise ModelError(f"{cfg_path}: diffusion.sample_steps: expected at most n_train_steps "
                         f"({cfg.n_train_steps}), found {cfg.sample_steps}")
    check_model_size(lambda: DiffusionModel(cfg, norm), state, cfg_path, w_path)  # meta device
    model = DiffusionModel(cfg, norm)
    missing, unexpected = model.load_state_dict(state, strict=False)
    if missing or unexpected:
        raise ModelError(f"{w_path}: weights do not match the config (missing {missing[:3]}, "
                         f"unexpected {unexpected[:3]})")
    return model.eval().attach(candidate_encoder, music_embedder)
