"""Beat phase from the kick drum: catching a beat tracker that locked onto the off-beats.

The dynamic-programming tracker (``mrdlib.beats``) finds the period well but can settle half a
beat early or late when the off-beats carry the strongest onsets (house music's off-beat hi-hats
and bass). Kicks sit on the beats in most dance music, and they live below about 90 Hz, where
hi-hats, snares and most melodies put little energy. So, given the tracked beats:

    e_t   = max(0, log(1 + c P_t) - log(1 + c P_{t-1}))   low-band onset, P_t the power in
                                                           30-90 Hz of frame t (ours)
    rho   = mean_b e(midpoint between beats b and b+1) / mean_b e(beat b)

and if rho > ``PHASE_FLIP_RATIO`` the beats move to the midpoints. The ratio demands that the
off-beats carry half again as much low-band onset as the beats before anything moves; music
whose bass is syncopated (a cha-cha's) reaches about 1.2 on its true beats, which is why the bar is
not lower. Songs without a low band (solo piano, strings) give rho well under 1 and are left as
tracked. ``benchmarks/beats.py`` prints rho for every song of the held-out set.
"""
from __future__ import annotations

import numpy as np
from scipy.ndimage import maximum_filter1d

from .errors import DataError, check_positive
from .loudness import PCM_SCALE

#: The kick drum's band (Hz).
KICK_BAND_HZ = (30.0, 90.0)
#: Off-beats must carry this many times the beats' low-band onset before the beats move.
PHASE_FLIP_RATIO = 1.5
#: Analysis window (s): long enough to resolve 30 Hz, short enough for a kick's attack.
WINDOW_S = 0.09
#: Frames per block of the short-time spectrum (memory stays bounded on long songs).
BLOCK_FRAMES = 2048


def kick_onsets(samples, sr: float, fps: float = 30.0, n_frames: int | None = None) -> np.ndarray:
    """(T,) float64 low-band onset strength ``e_t`` (module docstring) at ``fps``: frame t is a
    Hann window of about ``WINDOW_S`` centred at t / fps. T = ``n_frames`` (default
    floor(N / sr * fps)). int16 samples read as k / 32768."""
    check_positive("kick_onsets sr", sr, "a positive, finite sample rate")
    check_positive("kick_onsets fps", fps, "a positive, finite frame rate")
    y = np.asarray(samples)
    if y.ndim != 1:
        raise DataError(f"kick_onsets samples: expected (N,) mono samples, found shape {y.shape}")
    scale = 1.0 / PCM_SCALE if y.dtype == np.int16 else 1.0
    hop = sr / fps
    T = int(np.floor(len(y) / sr * fps)) if n_frames is None else int(n_frames)
    n_fft = int(2 ** np.ceil(np.log2(sr * WINDOW_S)))
    freqs = np.fft.rfftfreq(n_fft, 1.0 / sr)
    band = (freqs >= KICK_BAND_HZ[0]) & (freqs <= KICK_BAND_HZ[1])
    window = np.hanning(n_fft)
    level = np.empty(T)
    half = n_fft // 2
    for a in range(0, T, BLOCK_FRAMES):
        b = min(a + BLOCK_FRAMES, T)
        starts = np.round(np.arange(a, b) * hop).astype(np.int64) - half
        lo, hi = int(starts[0]), int(starts[-1]) + n_fft
        seg = np.zeros(hi - lo)
        s0, s1 = max(lo, 0), min(hi, len(y))
        if s1 > s0:
            seg[s0 - lo:s1 - lo] = y[s0:s1].astype(np.float64) * scale
        if not np.isfinite(seg).all():
            raise DataError("kick_onsets samples: expected finite samples, found NaN/inf")
        frames = seg[(starts - lo)[:, None] + np.arange(n_fft)[None]] * window
        power = (np.abs(np.fft.rfft(frames, axis=1))[:, band] ** 2).sum(axis=1) / n_fft
        level[a:b] = np.log1p(1e3 * power)
    if T == 0:
        return level
    return np.maximum(np.diff(level, prepend=level[0]), 0.0)


def offbeat_ratio(beat_times, onsets: np.ndarray, fps: float = 30.0) -> float:
    """rho of the module docstring: mean low-band onset at the midpoints between consecutive
    beats over that at the beats (each read as the maximum within one frame); 0 with under 2
    beats or no onset at the beats and midpoints."""
    b = np.asarray(beat_times, np.float64)
    if len(b) < 2 or len(onsets) == 0:
        return 0.0
    e = maximum_filter1d(np.asarray(onsets, np.float64), 3)

    def at(t):
        return e[np.clip(np.round(t * fps).astype(np.int64), 0, len(e) - 1)].mean()

    on, off = at(b), at((b[:-1] + b[1:]) / 2)
    if on <= 0:
        return float("inf") if off > 0 else 0.0
    return float(off / on)


def fix_phase(beat_times, onsets: np.ndarray, fps: float = 30.0, *,
              ratio: float = PHASE_FLIP_RATIO) -> tuple[np.ndarray, float]:
    """(beats, rho): the beats moved to the midpoints between them (plus one half a period after
    the last, inside the song) when ``offbeat_ratio`` exceeds ``ratio``, else as given."""
    b = np.asarray(beat_times, np.float64)
    rho = offbeat_ratio(b, onsets, fps)
    if rho <= ratio:
        return b, rho
    mids = np.append((b[:-1] + b[1:]) / 2, b[-1] + (b[-1] - b[-2]) / 2)
    return mids[mids < len(onsets) / fps], rho
