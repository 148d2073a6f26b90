"""Stage 2 of MotionRAG-Diff (paper Sec. 3.3): diffusion refinement of the retrieved dance with
multi-condition pairwise fusion, on EDGE's denoiser.

Modules, one job each::

    schedule   cosine schedule, q_sample (forward process), posterior
    sample     DDPM / DDIM steps, classifier-free guidance, the sampling loop (knows no music)
    layers     attention with rotary positions, FiLM, feed-forward
    fusion     PairwiseFusion of music, beats, retrieved candidates, music embedding
    denoiser   EDGE's FiLM transformer decoder predicting x_0 (knows no betas)
    losses     L_simple, L_pos, L_vel, L_contact with EDGE's weights
    optim      Adan
    model      DiffusionConfig + DiffusionModel (the pieces bound together)
    train      training loop, EMA, checkpoints, resume, accelerate
    longform   EDGE's long-form windows, overlap constraint, stitching
    refine     generate() for windows, refine(motion_mg, music, candidates, model) -> motion_diff
    data       training windows from a dataset with retrieved candidates

The cached, deterministically trained course model is ``mrdlib.course.zoo.diffusion(profile)``.
"""
from __future__ import annotations

from .denoiser import Denoiser, DenoiserConfig
from .fusion import CONDITIONS, FusionConfig, PairwiseFusion, condition_attention_matrix
from .losses import LossWeights, diffusion_loss, loss_contact, loss_pos, loss_simple, loss_vel
from .model import DiffusionConfig, DiffusionModel
from .optim import Adan
from .refine import condition_pair, generate, refine
from .sample import Conditioning, ddim_step, ddim_timesteps, ddpm_step, guided_x0, sample_loop
from .schedule import Schedule, cosine_betas
from .train import TrainConfig, TrainingData, TrainResult, load_model, save_model, train

__all__ = [
    "Denoiser", "DenoiserConfig", "CONDITIONS", "FusionConfig", "PairwiseFusion",
    "condition_attention_matrix", "LossWeights", "diffusion_loss", "loss_contact", "loss_pos",
    "loss_simple", "loss_vel", "DiffusionConfig", "DiffusionModel", "Adan", "condition_pair",
    "generate", "refine", "Conditioning", "ddim_step", "ddim_timesteps", "ddpm_step", "guided_x0",
    "sample_loop", "Schedule", "cosine_betas", "TrainConfig", "TrainingData", "TrainResult",
    "load_model", "save_model", "train",
]
