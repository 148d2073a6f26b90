"""Contrastive music/motion learning (paper Sec. 3.1): music windows and dance windows embedded in
one space, so that the music of a moment finds the dance that fits it.

Modules, one job each:

- ``motion_encoder``: MoMask-shaped 1-D conv encoder over the translation-invariant 151-D motion;
- ``rvq``: optional residual-VQ (RVQ-VAE) pre-training of that encoder (MoMask's recipe);
- ``music_encoder``: Wav2CLIP-shaped spectrogram ResNet + adaptive layer, or the light 35-D variant;
- ``loss``: symmetric InfoNCE with a learnable temperature, Eq. (1);
- ``model``: ``ContrastiveModel`` / ``ContrastiveConfig`` (``tiny()``, ``paper()``), save/load;
- ``train``: deterministic AdamW training with accelerate, checkpoints and resume;
- ``retrieval``: embeddings, ``retrieve``, recall@k, similarity matrices and the diagonal score.
"""
from .loss import INIT_LOGIT_SCALE, MAX_LOGIT_SCALE, clamp_logit_scale, info_nce, temperature
from .model import ContrastiveConfig, ContrastiveModel, TrainConfig
from .motion_encoder import MotionEncoder, MotionEncoderConfig, translation_invariant
from .music_encoder import AdaptiveLayer, MusicEncoder, MusicEncoderConfig, log_power_spectrogram
from .retrieval import (
    RetrievalMetrics,
    diagonal_score,
    embed_motion,
    embed_music,
    partner_ranks,
    raw_motion_features,
    raw_music_features,
    retrieval_metrics,
    retrieve,
    similarity_matrix,
)
from .rvq import RVQVAE, EMACodebook, ResidualVQ, RVQConfig
from .train import TrainResult, pretrain_rvq, train_contrastive

__all__ = [
    "INIT_LOGIT_SCALE", "MAX_LOGIT_SCALE", "clamp_logit_scale", "info_nce", "temperature",
    "ContrastiveConfig", "ContrastiveModel", "TrainConfig",
    "MotionEncoder", "MotionEncoderConfig", "translation_invariant",
    "AdaptiveLayer", "MusicEncoder", "MusicEncoderConfig", "log_power_spectrogram",
    "RetrievalMetrics", "diagonal_score", "embed_motion", "embed_music", "partner_ranks",
    "raw_motion_features", "raw_music_features", "retrieval_metrics", "retrieve",
    "similarity_matrix",
    "RVQVAE", "EMACodebook", "ResidualVQ", "RVQConfig",
    "TrainResult", "pretrain_rvq", "train_contrastive",
]
