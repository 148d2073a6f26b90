"""One-line answers for ``mrd generate``: what tempo the music has, and does the dance follow it?

    tempo_line(music)          "tempo 96 BPM, 132 BPM from 40.1 s" (or: no clear pulse)
    beat_line(music, motion)   "BAS 0.61 vs 0.35 +- 0.14 for the same dance shifted (z = 1.8): ..."
    energy_line(music, motion) "energy: the dance's motion per second follows the loudness ..."

The beats are the dynamic tracker's (``Music.dance_beats``), the ones stage 1 dances on; BAS is
set beside its shift control (``metrics.beat_alignment_report``): a dance full of motion beats
scores well against any music, so BAS alone cannot say whether it follows *this* music. The
energy line asks the slower question, per second: does the dance move more where the music is
louder (``metrics.energy_correlation`` against ``mrdlib.loudness``)?
"""
from __future__ import annotations

import numpy as np

from .. import beats as beat_tracking
from ..audio import FEATURE_FPS, tempo_from_beats
from ..pulse import WEAK_PULSE, pulse_clarity


def _no_pulse(music) -> str:
    """'' when the music has a clear pulse (``pulse.pulse_clarity`` of its onset envelope at
    least ``WEAK_PULSE``), else what to print instead of a tempo."""
    clarity = pulse_clarity(music.features[:, 0], FEATURE_FPS)
    if clarity >= WEAK_PULSE:
        return ""
    return (f"no clear pulse (the onset envelope repeats at {clarity:.2f} one beat later, under "
            f"{WEAK_PULSE:g}): the tracker's beats would be a guess")


def tempo_line(music) -> str:
    """The tempo the dynamic tracker found, and where it settles on a new value."""
    curve = np.atleast_1d(music.tempo("dynamic"))
    if not music.features[:, 0].any() or curve.size == 0 or not (curve > 0).any():
        return "tempo: no beats found (silent or beatless music)"
    no_pulse = _no_pulse(music)
    if no_pulse:
        return f"tempo: {no_pulse}"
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
    """BAS of ``motion`` against the music's beats, beside the same dance shifted in time; when
    the dance falls short of the strict test, the z a dance with a motion beat on every beat
    would reach against the same shifts (``metrics.on_beat_reference``): on steady music that
    ceiling itself is often under 3."""
    import warnings

    from ..metrics import beat_alignment_report, on_beat_reference
    from ..metrics.protocols import MetricWarning
    fps = float(motion.fps)
    too_few = "beats: too short or too few beats to compare the dance with the music"
    if len(motion) / fps < 3.0:
        return too_few
    no_pulse = _no_pulse(music)
    if no_pulse:
        return f"beats: {no_pulse}, so BAS is not reported"
    beats = music.dance_beats("dynamic")
    if beats.size < 2:
        return too_few
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MetricWarning)
        report = beat_alignment_report(motion.joints(), beats, fps)
        if report.follows_beats:
            return str(report)
        ceiling = on_beat_reference(beats, (len(motion) - 1) / fps)
    return f"{report}; a dance on every beat would reach z = {ceiling.z:.1f} here"


#: Per-second loudness spread (std, dB) under which a song has no dynamics for a dance to follow.
FLAT_LOUDNESS_DB = 1.0
#: The correlation from which the dance counts as following the loudness (the real-music target).
FOLLOWS_LOUDNESS_R = 0.3


def energy_line(music, motion, hint: str = "") -> str:
    """Pearson r of the dance's per-second motion energy and the music's per-second loudness,
    with the loudness spread (std over the seconds, dB); ``hint`` is appended when a song with
    dynamics is not followed (r < FOLLOWS_LOUDNESS_R)."""
    from ..loudness import music_loudness
    from ..metrics import energy_correlation, energy_curves
    fps = float(motion.fps)
    loud = music_loudness(music)
    n = min(len(motion), len(loud))
    if n / fps < 3.0:
        return "energy: too short to compare the dance's energy with the music's loudness"
    joints = motion.joints()[:n]
    _, per_second = energy_curves(joints, fps, loud[:n], FEATURE_FPS)
    spread = float(np.std(per_second))
    if spread < FLAT_LOUDNESS_DB:
        return (f"energy: the loudness hardly changes (spread {spread:.1f} dB per second): no "
                f"dynamics for the dance to follow")
    r = energy_correlation(joints, fps, loud[:n], FEATURE_FPS)
    text = f"energy: per second, the dance's motion against the loudness r = {r:+.2f} (spread " \
           f"{spread:.1f} dB): "
    if r >= FOLLOWS_LOUDNESS_R:
        return text + "it moves more where the music is louder"
    return text + "it does not follow the music's dynamics" + (f"; {hint}" if hint else "")
