"""Pulse clarity: does the music have a beat at all?

A beat tracker always returns beats: on a steady tone, noise or clicks at random times it still
lays a grid at its prior tempo (about 120 BPM), and every figure computed from those beats (the
tempo, BAS and its shift control) is then a guess. Music with a pulse has an onset envelope that
repeats itself one beat later. The clarity is the largest normalised autocorrelation of the
mean-removed onset envelope ``o`` over the lags of 30 to 200 BPM:

    a(l) = (sum_t o[t] o[t + l] / (T - l)) / (sum_t o[t]^2 / T),    clarity = max_l a(l)

(unbiased for the lag: each lag's sum is divided by the number of its products). On the held-out
General MIDI songs it is 0.48 (a tempo ramp blurs the repetition) to 0.96; on a steady tone 0.02,
white noise 0.08 and clicks at random times about 0.1. Under ``WEAK_PULSE`` the music counts as
having no clear pulse. Slow swells without a beat (a drone, noise fading in and out) repeat too, at
0.4-0.5: this is a test against music without onsets, not a beat detector.
"""
from __future__ import annotations

import numpy as np

from .errors import DataError, check_positive

#: Clarity under which a song has no clear pulse (GM songs: 0.48 and above; tone/noise: < 0.1).
WEAK_PULSE = 0.2
#: The tempi whose beat periods are searched (BPM).
TEMPO_RANGE_BPM = (30.0, 200.0)


def pulse_clarity(onset_envelope, fps: float = 30.0) -> float:
    """The clarity of the module docstring of a (T,) onset envelope at ``fps``, in [-1, 1]; 0.0
    for a constant envelope or one shorter than two periods of the slowest tempo searched."""
    check_positive("pulse_clarity fps", fps, "a positive, finite frame rate")
    o = np.asarray(onset_envelope, np.float64)
    if o.ndim != 1 or not np.isfinite(o).all():
        raise DataError(f"onset_envelope: expected a finite (T,) curve, found shape {o.shape}"
                        + ("" if o.ndim != 1 else " with NaN/inf"))
    lo = max(1, int(round(60.0 / TEMPO_RANGE_BPM[1] * fps)))
    hi = int(round(60.0 / TEMPO_RANGE_BPM[0] * fps))
    T = len(o)
    if T < 2 * hi:
        hi = T // 2
    if hi < lo:
        return 0.0
    o = o - o.mean()
    energy = float(np.dot(o, o)) / T
    if energy <= 1e-12 * max(1.0, float(np.abs(o).max()) ** 2):
        return 0.0
    lags = np.arange(lo, hi + 1)
    spectrum = np.fft.rfft(o, 2 * T)
    ac = np.fft.irfft(spectrum * np.conj(spectrum), 2 * T)[lags]
    return float(np.clip((ac / (T - lags)).max() / energy, -1.0, 1.0))
