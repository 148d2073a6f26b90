"""How much the retrieved candidates tell stage 2: held-out reconstruction error by noise level.

For held-out windows x0 (normalised, with their music, beats, music embedding and retrieved
candidates), at a noise level t the model sees x_t = sqrt(abar_t) x0 + sqrt(1 - abar_t) eps
(Eq. 4) and predicts x0_hat; the error is the mean squared difference in the normalised motion
space (the space of L_simple, Eq. 5). Three candidate settings share every x_t (the same eps):

- ``matched``: the window's own retrieved candidates;
- ``none``: the candidates replaced by their learned null (as classifier-free guidance drops them);
- ``mismatched``: the candidates of a window of another song;
- ``mismatched_all``: all four conditions (music, beats, candidates, music embedding) of that
  window of another song.

Candidates inform when ``matched`` < ``none`` (they help) and ``matched`` < ``mismatched`` (it is
their content, not their presence, that helps); the other conditions are the window's own in
those three. The conditions as a whole inform when ``matched`` < ``mismatched_all``. No guidance:
the conditional prediction alone (w = 1).
"""
from __future__ import annotations

import numpy as np
import torch

from ..errors import DataError
from .fusion import CONDITIONS

CANDIDATE_SETTINGS = ("matched", "none", "mismatched", "mismatched_all")


def other_song_rows(song: np.ndarray, seed: int = 0) -> np.ndarray:
    """(N,) for each window the index of a window of another song (a seeded permutation, then
    each window still paired with its own song is moved to the next window of another song);
    DataError when all windows share one song."""
    song = np.asarray(song)
    if len(np.unique(song)) < 2:
        raise DataError("mismatched candidates: expected windows of at least two songs, found "
                        "one")
    rng = np.random.default_rng(seed)
    rows = rng.permutation(len(song))
    for i in np.flatnonzero(song[rows] == song):
        j = (i + 1 + np.arange(len(song))) % len(song)
        rows[i] = j[np.argmax(song[j] != song[i])]
    return rows


@torch.no_grad()
def reconstruction_errors(model, data, noise_levels, *, song=None, seed: int = 0,
                          batch: int = 64) -> dict:
    """{setting: [mean squared error of x0_hat per noise level]} for ``CANDIDATE_SETTINGS``.

    data: a ``TrainingData`` of held-out windows with candidates (``training_data`` with the
    model's normaliser); song (N,) each window's song (for ``mismatched``); noise_levels: the
    diffusion steps t (0 <= t < T). Deterministic for ``seed``."""
    if data.candidates is None:
        raise DataError("reconstruction_errors: expected windows with retrieved candidates, "
                        "found none (training_data(..., retrieval=True))")
    T = model.cfg.n_train_steps
    levels = [int(t) for t in noise_levels]
    if not levels or min(levels) < 0 or max(levels) >= T:
        raise DataError(f"noise_levels: expected steps in [0, {T - 1}], found {levels}")
    N = len(data)
    song = np.arange(N) if song is None else np.asarray(song)
    if len(song) != N:
        raise DataError(f"song: expected one song id per window ({N}), found {len(song)}")
    other = torch.as_tensor(other_song_rows(song, seed))
    model.eval()
    gen = torch.Generator().manual_seed(seed)
    errors = {s: np.zeros(len(levels)) for s in CANDIDATE_SETTINGS}
    for a in range(0, N, batch):
        idx = torch.arange(a, min(N, a + batch))
        x0 = data.motion[idx]
        conds = data.conds(idx)
        swapped = {**conds, "candidates": data.candidates[other[idx]]}
        foreign = data.conds(other[idx])
        keep = torch.zeros(len(idx), dtype=torch.bool)
        drop_none = {c: keep if c != "candidates" else ~keep for c in CONDITIONS}
        drop_keep = {c: keep for c in CONDITIONS}
        fused = {"matched": model.condition(conds, drop_keep),
                 "none": model.condition(conds, drop_none),
                 "mismatched": model.condition(swapped, drop_keep),
                 "mismatched_all": model.condition(foreign, drop_keep)}
        for j, t in enumerate(levels):
            tt = torch.full((len(idx),), t, dtype=torch.long)
            x_t = model.schedule.q_sample(x0, tt, torch.randn(x0.shape, generator=gen))
            for name, c in fused.items():
                x0_hat = model.predict_x0(x_t, tt, c.memory, c.film)
                errors[name][j] += float(((x0_hat - x0) ** 2).mean(dim=(1, 2)).sum())
    return {name: (e / N).tolist() for name, e in errors.items()}
