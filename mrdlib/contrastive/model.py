"""The contrastive music/motion model (paper Sec. 3.1): two encoders and one learnable temperature,
with its configuration and its safetensors + JSON save format.
"""
from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass, field

import torch
import torch.nn as nn

from ..config_check import check_config, check_model_size
from ..errors import ModelError
from ..model_folder import CONFIG_FILE, WEIGHTS_FILE, read_model_folder, save_model_folder
from .loss import INIT_LOGIT_SCALE
from .motion_encoder import MotionEncoder, MotionEncoderConfig
from .music_encoder import MusicEncoder, MusicEncoderConfig
from .rvq import RVQConfig


@dataclass(frozen=True)
class TrainConfig:
    """Contrastive training (AdamW). ``threads``: torch CPU threads fixed during training so the
    floating-point reductions, hence the weights, are the same on every run (tiny: one thread;
    on a shared 2-core machine two OpenMP threads spin against other processes and run slower)."""

    epochs: int = 12
    batch_size: int = 64
    lr: float = 3e-3
    weight_decay: float = 0.01
    seed: int = 0
    threads: int = 1
    log_every: int = 1          # epochs between validation points of the training curve

    @classmethod
    def tiny(cls) -> "TrainConfig":
        return cls()

    @classmethod
    def paper(cls) -> "TrainConfig":
        """Batch, epochs (an upper bound), lr and AdamW's weight decay as the paper prints them
        (``mrdlib.paper_recipe.PAPER_SEC_4_2``); seed, threads and log_every are ours. The batch is
        per process (``accelerate``'s convention: each process takes its own batch of windows)."""
        from ..paper_recipe import PAPER_SEC_4_2
        return cls(**PAPER_SEC_4_2["contrastive"], threads=8)


@dataclass(frozen=True)
class ContrastiveConfig:
    """Everything that defines a contrastive model and how it is trained.

    ``window_s`` / ``stride_s``: paired training windows (seconds); evaluation windows use
    ``stride = window`` (no overlap, so each query has one unambiguous partner)."""

    window_s: float = 2.0
    stride_s: float = 0.5
    motion: MotionEncoderConfig = field(default_factory=MotionEncoderConfig.tiny)
    music: MusicEncoderConfig = field(default_factory=MusicEncoderConfig.tiny)
    rvq: RVQConfig = field(default_factory=RVQConfig.tiny)
    train: TrainConfig = field(default_factory=TrainConfig.tiny)
    init_logit_scale: float = INIT_LOGIT_SCALE

    @classmethod
    def tiny(cls) -> "ContrastiveConfig":
        return cls()

    @classmethod
    def paper(cls) -> "ContrastiveConfig":
        return cls(window_s=4.0, stride_s=1.0, motion=MotionEncoderConfig.paper(),
                   music=MusicEncoderConfig.paper(), rvq=RVQConfig.paper(),
                   train=TrainConfig.paper())

    def replace(self, **changes) -> "ContrastiveConfig":
        """A copy with some fields changed; nested configs accept dicts of their own fields
        (``cfg.replace(train={"epochs": 2})``)."""
        for name in ("motion", "music", "rvq", "train"):
            if isinstance(changes.get(name), dict):
                changes[name] = dataclasses.replace(getattr(self, name), **changes[name])
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "ContrastiveConfig":
        try:
            return cls(**{**d, "motion": MotionEncoderConfig(**d["motion"]),
                          "music": MusicEncoderConfig(**d["music"]), "rvq": RVQConfig(**d["rvq"]),
                          "train": TrainConfig(**d["train"])})
        except (KeyError, TypeError) as e:
            raise ModelError(f"contrastive config: expected the fields of ContrastiveConfig, "
                             f"found {sorted(d)} ({e})") from None

    def window_frames(self, fps: float = 30) -> int:
        """Window length in frames, rounded down to a multiple of the encoders' 4x downsampling."""
        step = 2 ** self.motion.down_t
        return max(step, int(round(self.window_s * fps)) // step * step)


class ContrastiveModel(nn.Module):
    """Music encoder + motion encoder + ``logit_scale`` (log of 1/tau), Eq. (1)'s three parts.

    ``forward(music, motion)`` -> (music_emb (B, E), motion_emb (B, E)), both unit-norm."""

    def __init__(self, config: ContrastiveConfig = ContrastiveConfig()):
        super().__init__()
        if config.music.embed_dim != config.motion.embed_dim:
            raise ModelError(f"ContrastiveConfig: music and motion embed_dim must match, found "
                             f"{config.music.embed_dim} and {config.motion.embed_dim}")
        self.config = config
        self.music_encoder = MusicEncoder(config.music)
        self.motion_encoder = MotionEncoder(config.motion)
        self.logit_scale = nn.Parameter(torch.tensor(float(config.init_logit_scale)))

    @property
    def embed_dim(self) -> int:
        return self.config.motion.embed_dim

    @property
    def music_input(self) -> str:
        """"features" ((N, W, 35) music features) or "spectrogram" ((N, S) audio at 16 kHz)."""
        return self.config.music.kind

    def fit_input_stats(self, music, motion) -> "ContrastiveModel":
        """Standardisation of both inputs from training windows."""
        self.music_encoder.fit_input_stats(music)
        self.motion_encoder.fit_input_stats(motion)
        return self

    def forward(self, music, motion):
        return self.music_encoder(music), self.motion_encoder(motion)

    # ---- persistence: safetensors weights + JSON config (+ free-form metadata) ---------------
    def save(self, folder, meta: dict | None = None) -> None:
        """Write ``folder/model.safetensors`` and ``folder/config.json`` (atomically)."""
        save_model_folder(folder, self.state_dict(), {"config": self.config.to_dict(),
                                                      "meta": meta or {}})

    @classmethod
    def load(cls, folder) -> "ContrastiveModel":
        """Inverse of ``save``; raises ModelError for a missing, corrupted or mismatched folder."""
        state, saved = read_model_folder(folder, "contrastive model")
        wpath, cpath = os.path.join(folder, WEIGHTS_FILE), os.path.join(folder, CONFIG_FILE)
        if not isinstance(saved.get("config"), dict):
            raise ModelError(f"{cpath}: expected a 'config' object, found "
                             f"{type(saved.get('config')).__name__}")
        check_config(ContrastiveConfig, saved["config"], cpath)    # types and ranges first
        try:
            config = ContrastiveConfig.from_dict(saved["config"])
            check_model_size(lambda: cls(config), state, cpath, wpath)   # on the meta device
            model = cls(config)
        except ModelError:
            raise
        except (KeyError, TypeError, ValueError) as e:
            raise ModelError(f"{cpath}: expected a contrastive model config, found an error "
                             f"({type(e).__name__}: {e})") from None
        try:
            model.load_state_dict(state)
        except RuntimeError as e:
            raise ModelError(f"{wpath}: weights do not match the config in {cpath} ({e})") from None
        model.meta = saved.get("meta", {})
        return model.eval()
