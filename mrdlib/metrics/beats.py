"""Beat Align Score (BAS): how well kinematic beats (local minima of joint speed) meet music beats.

Bailando's direction (the evaluation protocol's Beat Align Score), in seconds so it is frame-rate
independent (at 60 fps it equals the published frame-based formula)::

    speed[t]  = mean_j ||P[t+1, j] - P[t, j]||,  t = 0 .. T-2, Gaussian-smoothed (sigma 1/12 s)
    B_d       = strict local minima of the smoothed speed (motion beats), seconds
    B_m       = music beats inside the motion (t < (T-1)/fps, the published truncation)
    BAS       = 1/|B_m| sum_{b in B_m} exp(-min_{d in B_d} (d - b)^2 / (2 sigma^2)),  sigma = 0.05 s

Variants (report which one a table uses; they give different numbers):

- ``bailando``: each music beat to its nearest motion beat, smoothing 1/12 s, sigma 0.05 s
  (5 and 3 frames at 60 fps).
- ``fact``: FACT's (AI Choreographer's) code: each *motion* beat to its nearest music beat (mean
  over motion beats); motion beats are minima of the unsmoothed speed that are the lowest within
  10 frames at 60 fps (1/6 s) on both sides; sigma 0.05 s.
- ``lodge``: Bailando's code run on 30 fps frames: smoothing 5 frames and sigma 3 frames at
  30 fps (1/6 s and 0.1 s).

Decided edge cases: no motion beats (a motionless or too short sequence) or no music beats inside
the motion give 0.0 with a ``MetricWarning`` instead of a division by zero. 0 frames are refused
(``DataError``); under 4 frames there is no speed minimum, so they take that 0.0. ``fps`` must be a
positive finite number and music beats finite numbers (checked once per call, O(1) + one isfinite).
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
from scipy.ndimage import gaussian_filter1d
from scipy.signal import argrelextrema

from ..errors import DataError, check_positive, describe
from .protocols import MetricWarning, as_joints


@dataclass(frozen=True)
class BeatVariant:
    """One published BAS definition, in seconds so it applies at any frame rate.

    smoothing_s: Gaussian sigma of the speed curve (0: none). order_s: how far a minimum must be
    the lowest on each side (0: the immediate neighbours). speed_at_end: index speed[t] by the later
    frame of its displacement (FACT's ``velocity[1:] = P[1:] - P[:-1]`` with ``velocity[0] = 0``)
    rather than the earlier one (Bailando). sigma_s: width of the score. music_to_motion: which
    beats are matched to which.
    """

    name: str
    smoothing_s: float
    order_s: float
    speed_at_end: bool
    sigma_s: float
    music_to_motion: bool
    description: str


BAS_VARIANTS = {
    "bailando": BeatVariant("bailando", 5 / 60, 0.0, False, 3 / 60, True,
                            "Bailando: music beat -> nearest motion beat, sigma 3 frames at "
                            "60 fps"),
    "fact": BeatVariant("fact", 0.0, 10 / 60, True, 3 / 60, False,
                        "FACT: motion beat -> nearest music beat, unsmoothed minima over 10 "
                        "frames at 60 fps, sigma 3 frames at 60 fps"),
    "lodge": BeatVariant("lodge", 5 / 30, 0.0, False, 3 / 30, True,
                         "LODGE: Bailando's code on 30 fps frames, sigma 3 frames at 30 fps"),
}


def get_variant(variant) -> BeatVariant:
    if isinstance(variant, BeatVariant):
        return variant
    try:
        return BAS_VARIANTS[variant]
    except (KeyError, TypeError):
        raise DataError(f"variant: expected one of {tuple(BAS_VARIANTS)}, "
                        f"found {variant!r}") from None


def joint_speed(joints, fps: float, smoothing_s: float = 5 / 60) -> np.ndarray:
    """Mean joint displacement per frame, Gaussian-smoothed (sigma ``smoothing_s * fps`` frames,
    mode reflect; 0 = unsmoothed). (T, J, 3) -> (T-1,) metres per frame,
    speed[t] = P[t+1] - P[t]."""
    check_positive("joint_speed fps", fps, _FPS)
    _check_seconds("joint_speed smoothing_s", smoothing_s)
    P = as_joints(joints, "joints")
    speed = np.linalg.norm(P[1:] - P[:-1], axis=-1).mean(axis=1)
    if len(speed) == 0 or smoothing_s <= 0:
        return speed
    return gaussian_filter1d(speed, sigma=smoothing_s * fps)


def motion_beats(joints, fps: float, variant: str = "bailando") -> np.ndarray:
    """Kinematic beats: times (s) of strict local minima of the joint speed, (B_d,)."""
    check_positive("motion_beats fps", fps, _FPS)
    v = get_variant(variant)
    speed = joint_speed(joints, fps, v.smoothing_s)
    if v.speed_at_end:                        # FACT: envelope[t] = |P[t] - P[t-1]|, envelope[0] = 0
        speed = np.concatenate([[0.0], speed])
    if len(speed) < 3:
        return np.zeros(0)
    order = max(1, int(round(v.order_s * fps)))
    return argrelextrema(speed, np.less, order=order)[0] / fps


def music_beats(audio, sr: int) -> np.ndarray:
    """Music beat times in seconds from librosa's beat tracker on the onset envelope.

    Calls ``mrdlib.audio.beat_track`` (the same tracker as the ``beats`` music feature).
    """
    from .. import audio as mrd_audio
    times, _tempo = mrd_audio.beat_track(audio, sr)
    return np.asarray(times, dtype=np.float64)


def alignment(from_beats: np.ndarray, to_beats: np.ndarray, sigma_s: float) -> float:
    """mean_{b in from} exp(-min_{d in to} (d - b)^2 / (2 sigma^2)); both non-empty, seconds."""
    check_positive("alignment sigma_s", sigma_s, "a positive, finite width in seconds")
    if len(from_beats) == 0 or len(to_beats) == 0:
        raise DataError(f"alignment: expected non-empty beat arrays, found {len(from_beats)} and "
                        f"{len(to_beats)} beats")
    sq = ((to_beats[None, :] - from_beats[:, None]) ** 2).min(axis=1)
    return float(np.exp(-sq / (2 * sigma_s ** 2)).mean())


def beat_align_score(joints, music_beats_s, fps: float, variant: str = "bailando") -> float:
    """BAS of one sequence.

    joints: (T, J, 3) metres at ``fps``. music_beats_s: (B,) music beat times in seconds (beats at
    or after (T-1)/fps are dropped, as in the published code). fps > 0. Returns a float in [0, 1].
    """
    check_positive("beat_align_score fps", fps, _FPS)
    v = get_variant(variant)
    P = as_joints(joints, "joints")
    beats = np.asarray(music_beats_s)
    if beats.dtype.kind not in "iuf":
        raise DataError("music_beats_s: expected beat times in seconds (real numbers), "
                        f"found {describe(music_beats_s)}")
    beats = np.asarray(beats, dtype=np.float64).reshape(-1)
    if not np.isfinite(beats).all():
        raise DataError("music_beats_s: expected finite beat times in seconds, found NaN/inf")
    beats = beats[(beats >= 0) & (beats < (len(P) - 1) / fps)]
    d = motion_beats(P, fps, v)
    if len(d) == 0:
        warnings.warn(f"beat_align_score: no motion beats in {len(P)} frames (motionless or too "
                      "short); score 0", MetricWarning, stacklevel=2)
        return 0.0
    if len(beats) == 0:
        warnings.warn(f"beat_align_score: no music beats inside the motion's "
                      f"{(len(P) - 1) / fps:.2f} s; score 0", MetricWarning, stacklevel=2)
        return 0.0
    if v.music_to_motion:
        return alignment(beats, d, v.sigma_s)
    return alignment(d, beats, v.sigma_s)


def mean_beat_align_score(sequences, music_beats_list, fps: float,
                          variant: str = "bailando") -> float:
    """Mean BAS over sequences; ``music_beats_list[i]`` are the beats of ``sequences[i]``.
    A DataError of one sequence names its index (``sequence i: ...``)."""
    check_positive("mean_beat_align_score fps", fps, _FPS)
    get_variant(variant)
    if hasattr(sequences, "shape") and len(sequences.shape) == 3:
        raise DataError(f"sequences: expected a list of (T, J, 3) sequences, found one array of "
                        f"shape {tuple(sequences.shape)} (wrap it in a list)")
    sequences, music_beats_list = list(sequences), list(music_beats_list)
    if not sequences:
        raise DataError("sequences: expected at least one sequence, found none")
    if len(sequences) != len(music_beats_list):
        raise DataError(f"music_beats: expected one beat array per sequence ({len(sequences)}), "
                        f"found {len(music_beats_list)}")
    scores = []
    for i, (s, b) in enumerate(zip(sequences, music_beats_list)):
        try:
            scores.append(beat_align_score(s, b, fps, variant))
        except DataError as e:
            raise DataError(f"sequence {i}: {e}") from None
    return float(np.mean(scores))


_FPS = "a positive, finite frame rate"


def _check_seconds(name: str, value) -> None:
    """A duration in seconds >= 0 (0 = off), O(1)."""
    if isinstance(value, (int, float, np.integer, np.floating)) and value == 0:
        return
    check_positive(name, value, "a non-negative, finite number of seconds")
