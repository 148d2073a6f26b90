"""Training windows for stage 2, with their retrieved candidates (paper Sec. 3.3).

For every training window (motion, music, beats) the top-k *other* dances are retrieved with the
contrastive model (music embedding of the window against the motion embeddings of all windows),
excluding every window of the same song (``CANDIDATE_EXCLUSION = "song"``: its own sequence and
the other dancers on the same music), so the model cannot learn to copy the answer, and its
candidates are, as at test time, dances to other music. ``exclude="dance"`` keeps the other
dancers of the same music retrievable (as AIST++, with several dancers per piece of music,
allows); measured on the course world, it does not make the candidates more informative
(``benchmarks/diffusion.py``, ``informativeness``): another dancer's dance to the same music is
further from the target than the mean pose is. Candidates are stored as frozen-encoder
tokens: the encoder never trains, so encoding once is the same as encoding per step, and much
cheaper.
"""
from __future__ import annotations

import numpy as np
import torch

from ..errors import DataError
from ..motion import MotionNormalizer
from .train import TrainingData


def contrastive_music_embedder(contrastive_model):
    """``embed(music (N, W, 35), audio (N, S) at 16 kHz or None) -> (N, E)`` contrastive music
    embeddings, for any W: windows are centre-cropped or edge-padded to the contrastive model's
    own window length first. The paper's spectrogram encoder reads the audio (S samples per
    window of W frames), the light one the features."""
    from ..audio import SPECTROGRAM_SR
    from ..contrastive import embed_music
    Wc = contrastive_model.config.window_frames()
    reads_audio = contrastive_model.music_input == "spectrogram"

    def fit_length(x, n):                        # (N, L, ...) -> (N, n, ...), centred
        L = x.shape[1]
        if L > n:
            a = (L - n) // 2
            return x[:, a:a + n]
        if L < n:
            return np.concatenate([x, np.repeat(x[:, -1:], n - L, axis=1)], axis=1)
        return x

    def embed(music, audio=None):
        if reads_audio:
            if audio is None:
                raise DataError("music embedding: the contrastive model's spectrogram encoder "
                                "needs the windows' 16 kHz audio, found features only")
            n = int(round(Wc / 30 * SPECTROGRAM_SR))
            return embed_music(contrastive_model, fit_length(np.asarray(audio, np.float32), n))
        return embed_music(contrastive_model, fit_length(np.asarray(music, np.float32), Wc))
    embed.reads_audio = reads_audio
    return embed


@torch.no_grad()
def encode_in_batches(encoder, motion: np.ndarray, batch: int = 256) -> torch.Tensor:
    """(N, W, 151) raw motion -> (N, W/4, C) tokens of the frozen encoder."""
    x = torch.as_tensor(np.asarray(motion, np.float32))
    return torch.cat([encoder.encode_tokens(x[i:i + batch]) for i in range(0, len(x), batch)])


#: Which windows a training window may not retrieve as a candidate: those of its whole ``"song"``
#: (every dancer on the same music), or of its own ``"dance"`` (sequence) only.
CANDIDATE_EXCLUSION = "song"
EXCLUSIONS = ("song", "dance")


def training_data(windows, contrastive_model, k: int, *, normalizer: MotionNormalizer | None = None,
                  retrieval: bool = True, exclude: str = CANDIDATE_EXCLUSION, bank=None):
    """WindowSet (``mrdlib.data.windows``) -> (TrainingData, normalizer, music_mean, music_std).

    ``retrieval=False`` (the diffusion-only baseline) skips the candidates. ``exclude``: the
    windows a query may not retrieve (``EXCLUSIONS``): its own dance, or its whole song.
    ``bank``: another WindowSet to retrieve the candidates from instead (held-out windows with
    candidates from the training windows, as stage 1 finds them at test time; no exclusion)."""
    if exclude not in EXCLUSIONS:
        raise DataError(f"exclude: expected one of {EXCLUSIONS}, found {exclude!r}")
    if len(windows) <= k:
        raise DataError(f"training_data: need more than k={k} windows to retrieve from, "
                        f"found {len(windows)}")
    motion = np.asarray(windows.motion, np.float32)
    normalizer = normalizer or MotionNormalizer().fit(motion)
    music = np.asarray(windows.music, np.float32)
    emb = contrastive_music_embedder(contrastive_model)(music, windows.audio)
    cands = None
    if retrieval:
        from ..contrastive import embed_motion, retrieve
        source = motion if bank is None else np.asarray(bank.motion, np.float32)
        bank_emb = embed_motion(contrastive_model, source)
        if bank is None:
            group = np.asarray(windows.seq if exclude == "dance" else windows.music_id)
            idx, _ = retrieve(emb, bank_emb, k, exclude=(group, group))  # (N, K), own excluded
        else:
            idx, _ = retrieve(emb, bank_emb, k)
        if (idx < 0).any():
            raise DataError(f"training_data: some windows have fewer than k={k} candidates "
                            f"outside their own {exclude}")
        enc = encode_in_batches(contrastive_model.motion_encoder, source)   # (M, W/4, C)
        cands = enc[torch.as_tensor(idx)]                                     # (N, K, W/4, C)
    flat = music.reshape(-1, music.shape[-1])
    data = TrainingData(torch.as_tensor(normalizer.transform(motion)).float(),
                        torch.as_tensor(music),
                        torch.as_tensor(np.asarray(windows.beats, np.float32)), cands,
                        torch.as_tensor(emb), np.asarray(windows.seq))
    return data, normalizer, flat.mean(0), flat.std(0) + 1e-6
