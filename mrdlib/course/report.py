"""One-line answers for ``mrd generate``: what tempo the music has, and does the dance follow it?

    tempo_line(music)          "tempo 96 BPM, 132 BPM from 40.1 s"
    beat_line(music, motion)   "BAS 0.61 vs 0.35 +- 0.14 for the same dance shifted (z = 1.8): ..."

The beats are the dynamic tracker's (``Music.dance_beats``), the ones stage 1 dances on; BAS is
set beside its shift control (``metrics.beat_alignment_report``): a dance full of motion beats
scores well against any music, so BAS alone cannot say whether it follows *this* music.
"""
from __future__ import annotations

import numpy as np

from .. import beats as beat_tracking
from ..audio import FEATURE_FPS, tempo_from_beats


def tempo_line(music) -> str:
    """The tempo the dynamic tracker found, and where it settles on a new value."""
    curve = np.atleast_1d(music.tempo("dynamic"))
    if not music.features[:, 0].any() or curve.size == 0 or not (curve > 0).any():
        return "tempo: no beats found (silent or beatless music)"
    changes = beat_tracking.tempo_changes(curve, FEATURE_FPS)
    # The curve moves in whole frames per beat (30 fps: 128.6, 138.5 BPM near 132); each
    # section's tempo is read from its beats instead (60 / least-squares beat period).
    beats = music.dance_beats("dynamic")
    bounds = [t for t, _ in changes[1:]] + [np.inf]
    parts = []
    for (start, bpm), stop in zip(changes, bounds):
        inside = beats[(beats >= start) & (beats < stop)]
        parts.append((start, tempo_from_beats(inside, fallback_bpm=bpm)))
    text = f"tempo {parts[0][1]:.0f} BPM"
    if len(parts) > 1:
        text += ", " + ", ".join(f"{bpm:.0f} BPM from {t:.1f} s" for t, bpm in parts[1:])
    return text


def beat_line(music, motion) -> str:
    """BAS of ``motion`` against the music's beats, beside the same dance shifted in time."""
    import warnings

    from ..metrics import beat_alignment_report
    from ..metrics.protocols import MetricWarning
    beats = music.dance_beats("dynamic")
    if len(motion) / float(motion.fps) < 3.0 or beats.size < 2:
        return "beats: too short or too few beats to compare the dance with the music"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MetricWarning)
        report = beat_alignment_report(motion.joints(), beats, float(motion.fps))
    return str(report)
