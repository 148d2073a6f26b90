"""Using the contrastive space (paper Sec. 3.1-3.2): embeddings, nearest-neighbour retrieval,
retrieval metrics against chance and against raw features, and similarity matrices (Figure 3).

Shapes: ``N`` queries, ``M`` bank entries, ``E`` embedding size, ``W`` frames per window, ``k``
neighbours.

**The raw-feature baseline.** Raw music features (35-D) and motion vectors (151-D) live in
different spaces, so "raw similarity" needs a common, untrained description of a window. We use
each window's *activity envelope*: for music the onset strength (column 0 of the features), for
motion the body's speed (norm of the frame-to-frame change of the translation-invariant 151-D
vector), each centred and scaled to unit norm over the window's W frames. The raw similarity of a
music window and a motion window is then the Pearson correlation of the two envelopes: "do the
music's accents and the body's movement rise and fall together?". It needs no training, so it
is the natural "before learning" baseline of Figure 3.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from ..errors import DataError
from ..motion import MOTION_DIM

ONSET_COLUMN = 0      # onset strength column of mrdlib.audio.music_features


# ---- embeddings -------------------------------------------------------------------------------

@torch.no_grad()
def _embed(encoder, x, batch_size: int) -> np.ndarray:
    was_training = encoder.training
    encoder.eval()
    try:
        x = torch.as_tensor(np.asarray(x, dtype=np.float32))
        outs = [encoder(x[i:i + batch_size]).cpu() for i in range(0, len(x), batch_size)]
    finally:
        encoder.train(was_training)
    return torch.cat(outs).numpy().astype(np.float32) if outs else np.zeros((0, 0), np.float32)


def embed_music(model, music, batch_size: int = 256) -> np.ndarray:
    """Music windows -> (N, E) L2-normalised float32 embeddings (eval mode, no gradients).

    ``music``: (N, W, 35) music features for the "features" encoder, or (N, S) audio at 16 kHz
    for the "spectrogram" encoder (``model.music_input`` says which); a WindowSet also works."""
    if hasattr(music, "music"):
        music = music.audio if model.music_input == "spectrogram" else music.music
        if music is None:
            raise DataError("embed_music: the spectrogram encoder needs WindowSet.audio "
                            "(paired_windows(..., with_audio=True)), found None")
    return _embed(model.music_encoder, music, batch_size)


def embed_motion(model, motion, batch_size: int = 256) -> np.ndarray:
    """Motion windows (N, W, 151) unnormalised (or a WindowSet) -> (N, E) L2-normalised float32."""
    if hasattr(motion, "motion"):
        motion = motion.motion
    return _embed(model.motion_encoder, motion, batch_size)


# ---- retrieval ---------------------------------------------------------------------------------

def _exclusion_mask(exclude, n: int, m: int) -> np.ndarray | None:
    if exclude is None:
        return None
    if isinstance(exclude, tuple) and len(exclude) == 2:
        q_groups, b_groups = (np.asarray(g) for g in exclude)
        if q_groups.shape != (n,) or b_groups.shape != (m,):
            raise DataError(f"retrieve: exclude=(query_groups, bank_groups) expected shapes "
                            f"({n},) and ({m},), found {q_groups.shape} and {b_groups.shape}")
        return q_groups[:, None] == b_groups[None, :]
    mask = np.asarray(exclude, dtype=bool)
    if mask.shape != (n, m):
        raise DataError(f"retrieve: exclude mask expected shape ({n}, {m}), found {mask.shape}")
    return mask


def retrieve(query_emb, bank_emb, k: int, exclude=None):
    """The k bank entries most similar (cosine) to each query.

    query_emb (N, E), bank_emb (M, E) L2-normalised. ``exclude``: None, a boolean mask (N, M)
    (True = never return), or a pair ``(query_groups (N,), bank_groups (M,))`` that excludes bank
    entries of the query's own group (e.g. its source sequence, so that training data for the
    diffusion model never retrieves the answer). Returns ``(indices (N, k) int64, scores (N, k)
    float32)`` best first; excluded entries never appear (k is capped at what is left: a query
    with fewer than k allowed entries gets index -1 and score -inf in the tail)."""
    q, b = np.asarray(query_emb, np.float32), np.asarray(bank_emb, np.float32)
    if q.ndim != 2 or b.ndim != 2 or q.shape[1] != b.shape[1]:
        raise DataError(f"retrieve: expected (N, E) queries and (M, E) bank with one E, found "
                        f"{q.shape} and {b.shape}")
    if not 1 <= k <= len(b):
        raise DataError(f"retrieve: expected 1 <= k <= {len(b)} (bank size), found k={k}")
    sims = q @ b.T                                                       # (N, M) cosine
    mask = _exclusion_mask(exclude, len(q), len(b))
    if mask is not None:
        sims = np.where(mask, -np.inf, sims)
    order = np.argsort(-sims, axis=1, kind="stable")[:, :k]
    scores = np.take_along_axis(sims, order, axis=1)
    order = np.where(np.isfinite(scores), order, -1)
    return order.astype(np.int64), scores.astype(np.float32)


@dataclass(frozen=True)
class RetrievalMetrics:
    """Music -> motion retrieval among ``n_candidates``: recall@k = fraction of queries whose own
    partner is among the top k; ranks are 1-based; chance_at_k = k / n_candidates."""

    recall_at_1: float
    recall_at_5: float
    recall_at_10: float
    median_rank: float
    n_queries: int
    n_candidates: int

    def chance_at(self, k: int) -> float:
        return min(1.0, k / self.n_candidates)

    @property
    def chance_at_1(self) -> float:
        return self.chance_at(1)

    def as_dict(self) -> dict:
        return {"recall_at_1": self.recall_at_1, "recall_at_5": self.recall_at_5,
                "recall_at_10": self.recall_at_10, "median_rank": self.median_rank,
                "n_queries": self.n_queries, "n_candidates": self.n_candidates,
                "chance_at_1": self.chance_at_1}


def partner_ranks(sims) -> np.ndarray:
    """(N, N) similarity of query i to candidate j, partner j = i -> (N,) 1-based rank of the
    partner (ties count against it: rank = 1 + number of candidates scoring >= it, others)."""
    s = np.asarray(sims, dtype=np.float64)
    if s.ndim != 2 or s.shape[0] != s.shape[1]:
        raise DataError(f"partner_ranks: expected a square (N, N) similarity matrix, "
                        f"found {s.shape}")
    diag = np.diag(s)
    better = (s >= diag[:, None]).sum(axis=1) - 1                        # others at least as good
    return 1 + better


def retrieval_metrics(sims) -> RetrievalMetrics:
    """Metrics from an (N, N) query x candidate similarity matrix whose diagonal holds the pairs."""
    r = partner_ranks(sims)
    return RetrievalMetrics(float(np.mean(r <= 1)), float(np.mean(r <= 5)), float(np.mean(r <= 10)),
                            float(np.median(r)), len(r), len(r))


# ---- raw baseline and similarity matrices ------------------------------------------------------

def _unit_envelope(x: np.ndarray) -> np.ndarray:
    x = x - x.mean(axis=1, keepdims=True)
    norm = np.linalg.norm(x, axis=1, keepdims=True)
    return np.where(norm > 1e-12, x / np.maximum(norm, 1e-12), 0.0)


def raw_music_features(music) -> np.ndarray:
    """(N, W, 35) music features -> (N, W) onset envelope, centred, unit norm (raw baseline)."""
    m = np.asarray(music, dtype=np.float64)
    if m.ndim != 3 or m.shape[-1] <= ONSET_COLUMN:
        raise DataError(f"raw_music_features: expected (N, W, 35) music features, found {m.shape}")
    return _unit_envelope(m[..., ONSET_COLUMN])


def raw_motion_features(motion) -> np.ndarray:
    """(N, W, 151) motion vectors -> (N, W) body-speed envelope (norm of the frame difference of
    the translation-invariant vector, first frame repeated), centred, unit norm."""
    from .motion_encoder import translation_invariant
    x = np.asarray(motion, dtype=np.float64)
    if x.ndim != 3 or x.shape[-1] != MOTION_DIM:
        raise DataError(f"raw_motion_features: expected (N, W, {MOTION_DIM}) motion, "
                        f"found {x.shape}")
    x = translation_invariant(torch.as_tensor(x)).numpy()
    speed = np.linalg.norm(np.diff(x, axis=1), axis=-1)                  # (N, W-1)
    speed = np.concatenate([speed[:, :1], speed], axis=1)                # (N, W)
    return _unit_envelope(speed)


def similarity_matrix(music, motion, model=None, *, learned: bool = True) -> np.ndarray:
    """(N, N) float64 similarity of music window i to motion window j.

    ``learned=True``: cosine of the contrastive embeddings (needs ``model``); ``learned=False``:
    the raw-feature baseline (correlation of activity envelopes; see the module docstring).
    ``music``/``motion`` are windows ((N, W, 35) / (N, W, 151)), or one WindowSet as ``music``
    with ``motion=None``."""
    if motion is None and hasattr(music, "motion"):
        music, motion = music, music.motion
    if learned:
        if model is None:
            raise DataError("similarity_matrix: learned=True needs model=ContrastiveModel; "
                            "pass learned=False for raw features")
        m, d = embed_music(model, music), embed_motion(model, motion)
    else:
        m = raw_music_features(music.music if hasattr(music, "music") else music)
        d = raw_motion_features(motion)
    if len(m) != len(d):
        raise DataError(f"similarity_matrix: expected as many music as motion windows, found "
                        f"{len(m)} and {len(d)}")
    return m.astype(np.float64) @ d.astype(np.float64).T


def diagonal_score(sims) -> float:
    """How much stronger the pairs are than the non-pairs, in standard deviations:
    (mean of the diagonal - mean off the diagonal) / std off the diagonal. About 0 without
    structure (Figure 3, left), large when a diagonal stands out (Figure 3, right)."""
    s = np.asarray(sims, dtype=np.float64)
    if s.ndim != 2 or s.shape[0] != s.shape[1] or len(s) < 2:
        raise DataError(f"diagonal_score: expected a square (N, N) matrix with N >= 2, "
                        f"found {s.shape}")
    off = s[~np.eye(len(s), dtype=bool)]
    std = off.std()
    return float((np.diag(s).mean() - off.mean()) / std) if std > 0 else 0.0
