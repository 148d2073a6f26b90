"""The contrastive objective (paper Sec. 3.1, Eq. (1)): CLIP's symmetric InfoNCE with a learnable
temperature.

With L2-normalised music embeddings m_i and motion embeddings d_i of N paired windows, the cosine
similarity s(m_i, d_j) = m_i . d_j and the learnable temperature tau = 1 / exp(logit_scale)::

    L = -1/(2N) sum_i [ log exp(s(m_i, d_i)/tau) / sum_j exp(s(m_i, d_j)/tau)    (music -> motion)
                      + log exp(s(d_i, m_i)/tau) / sum_j exp(s(d_i, m_j)/tau) ]  (motion -> music)

(The paper prints ``d_i`` inside the denominator's sum; the sum runs over the candidates ``d_j``,
as in CLIP: written as printed, the denominator would not depend on j and the loss would be
constant.) Each row of the N x N logit matrix is an N-way classification whose correct class is
the diagonal: the pair's own partner; every other window of the batch is a negative.

``logit_scale`` starts at log(1/0.07) (tau = 0.07, CLIP) and is clamped to [0, log 100] after every
optimiser step (``clamp_logit_scale``), so 1/tau stays in [1, 100].
"""
from __future__ import annotations

import math

import torch
import torch.nn.functional as F

INIT_LOGIT_SCALE = math.log(1 / 0.07)   # CLIP's initial temperature 0.07
MAX_LOGIT_SCALE = math.log(100.0)       # 1 / tau <= 100


def info_nce(music_emb: torch.Tensor, motion_emb: torch.Tensor, logit_scale: torch.Tensor,
             same_music: torch.Tensor | None = None) -> torch.Tensor:
    """Eq. (1). music_emb, motion_emb (N, E) L2-normalised, row i of each a positive pair;
    logit_scale a scalar tensor (log of 1 / tau). Returns the scalar loss.

    ``same_music`` (N,) optional ids: windows cut from the *same music at the same time* (two
    dancers of one song) share an id. Their music embeddings are identical, so calling the other
    dancer's motion a negative would ask the impossible; those off-diagonal logits are left out
    of both softmaxes. Without it (or with all ids distinct) this is exactly Eq. (1)."""
    logits = logit_scale.exp() * music_emb @ motion_emb.T     # (N, N): s(m_i, d_j) / tau
    own_partner = torch.arange(len(logits), device=logits.device)
    if same_music is not None:
        clash = same_music[:, None] == same_music[None, :]
        clash.fill_diagonal_(False)
        logits = logits.masked_fill(clash, float("-inf"))
    music_to_motion = F.cross_entropy(logits, own_partner)    # rows: softmax over d_j
    motion_to_music = F.cross_entropy(logits.T, own_partner)  # columns: softmax over m_j
    return (music_to_motion + motion_to_music) / 2


@torch.no_grad()
def clamp_logit_scale(logit_scale: torch.Tensor) -> None:
    """Keep 1/tau in [1, 100] (CLIP): call after every optimiser step."""
    logit_scale.clamp_(0.0, MAX_LOGIT_SCALE)


def temperature(logit_scale) -> float:
    """tau = 1 / exp(logit_scale)."""
    value = logit_scale.detach() if hasattr(logit_scale, "detach") else logit_scale
    return float(math.exp(-float(value)))
