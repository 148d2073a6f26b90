"""Loudness at 30 fps: the music side of "does the dance move more where the music is louder?".

``loudness_db`` is the RMS level of each 1/30 s frame in decibels (full scale 0 dB). It is what
stage 1's energy term (``graph.stage1.Stage1Config.energy_weight``) and the real-music benchmark
compare the dance's energy with. The onset envelope (column 0 of ``audio.music_features``) is the
other candidate and the worse one for this: it is spectral flux on a log-mel spectrogram, a
difference of decibels, so it hardly changes when the whole mix gets louder. The course world's
own dancers, who move bigger in louder bars, show it: their per-second motion energy correlates
+0.32 with this loudness and -0.17 with the onset envelope (``benchmarks/energy.py``).
"""
from __future__ import annotations

import numpy as np

from .errors import DataError, check_positive, real_array

#: Full scale of 16-bit PCM: sample k stands for k / PCM_SCALE (0 dB is a full-scale square wave).
PCM_SCALE = 32768.0
#: The level of digital silence: frames quieter than this read as this (dB full scale).
SILENCE_DB = -100.0
#: Frames per block: the float64 work arrays never exceed a block (long songs stay bounded).
BLOCK_FRAMES = 4096


def loudness_db(samples, sr: float, fps: float = 30.0, n_frames: int | None = None) -> np.ndarray:
    """(T,) float32 RMS level in dB full scale of frames ``[round(k sr / fps),
    round((k + 1) sr / fps))`` of ``samples`` (N,) at ``sr`` Hz (int16 PCM is read as k / 32768,
    floats as they are), at least ``SILENCE_DB``. T = ``n_frames`` (default floor(N / sr * fps),
    the frame count of ``music_features``); frames past the end of the samples are silent."""
    check_positive("loudness_db sr", sr, "a positive, finite sample rate")
    check_positive("loudness_db fps", fps, "a positive, finite frame rate")
    y = np.asarray(samples)
    scale = 1.0 / PCM_SCALE if y.dtype == np.int16 else 1.0
    if y.dtype != np.int16:
        y = real_array("loudness_db samples", y)
    if y.ndim != 1:
        raise DataError(f"loudness_db samples: expected (N,) mono samples, found shape {y.shape}")
    T = int(np.floor(len(y) / sr * fps)) if n_frames is None else int(n_frames)
    if T < 0:
        raise DataError(f"loudness_db n_frames: expected a count >= 0, found {n_frames!r}")
    out = np.full(T, SILENCE_DB, np.float32)
    edges = np.minimum(np.round(np.arange(T + 1) * (sr / fps)).astype(np.int64), len(y))
    floor = 10.0 ** (SILENCE_DB / 10.0)
    for a in range(0, T, BLOCK_FRAMES):
        b = min(a + BLOCK_FRAMES, T)
        lo, hi = int(edges[a]), int(edges[b])
        seg = y[lo:hi].astype(np.float64) * scale
        if not np.isfinite(seg).all():
            raise DataError("loudness_db samples: expected finite samples, found NaN/inf")
        csum = np.concatenate([[0.0], np.cumsum(seg * seg)])
        e = edges[a:b + 1] - lo
        n = np.maximum(e[1:] - e[:-1], 1)
        power = (csum[e[1:]] - csum[e[:-1]]) / n
        out[a:b] = 10.0 * np.log10(np.maximum(power, floor))
    return out


def music_loudness(music) -> np.ndarray:
    """(T,) ``loudness_db`` of a ``mrdlib.music.Music`` on its feature frames (T =
    ``len(music.features)``), computed once per Music value from its 16-bit samples."""
    if not music.has_audio:
        raise DataError(f"{music.source}: loudness needs the audio samples; this music holds "
                        f"features only")
    cached = music._derived.get("loudness_db")
    if cached is None:
        level = loudness_db(music.pcm, music.sr, 30.0, len(music.features))
        # pcm_scale > 1 when the decoded peak exceeded full scale: the samples were divided by it
        cached = level + np.float32(20.0 * np.log10(music.pcm_scale)) if music.pcm_scale != 1 \
            else level
        music._derived["loudness_db"] = cached
    return cached
