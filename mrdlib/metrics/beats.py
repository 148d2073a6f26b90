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

Does a dance follow *this* music? BAS alone cannot say (a dance full of motion beats scores well
against any music), so ``bas_shift_control`` scores the same dance circularly shifted against the
music, the chance level of its own beat density, and ``beat_alignment_report`` puts the two side by
side (a z-score). ``energy_correlation`` asks the slower question: does the dance move more when
the music is louder or busier (per-second energies, Pearson correlation)?
"""
from __future__ import annotations

import numbers
import warnings
from dataclasses import dataclass

import numpy as np
from scipy.ndimage import gaussian_filter1d
from scipy.signal import argrelextrema

from ..errors import DataError, check_positive, describe, real_array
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
    return speed_minima(joint_speed(joints, fps, 0.0), fps, variant)


def speed_minima(speed: np.ndarray, fps: float, variant: str = "bailando") -> np.ndarray:
    """The beat rule of ``motion_beats`` on an unsmoothed (T-1,) joint speed (``joint_speed``
    with ``smoothing_s=0``): the variant's Gaussian smoothing, then the times (s) of its strict
    local minima. For callers that compute the speed their own way (a block of frames at a
    time)."""
    check_positive("motion_beats fps", fps, _FPS)
    v = get_variant(variant)
    speed = np.asarray(speed, np.float64)
    if len(speed) and v.smoothing_s > 0:
        speed = gaussian_filter1d(speed, sigma=v.smoothing_s * fps)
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
    beats = _beat_times(music_beats_s)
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


def _beat_times(music_beats_s) -> np.ndarray:
    """Music beat times as a float64 (B,) array; DataError naming ``music_beats_s`` unless they
    are finite real numbers."""
    beats = np.asarray(music_beats_s)
    if beats.dtype.kind not in "iuf":
        raise DataError("music_beats_s: expected beat times in seconds (real numbers), "
                        f"found {describe(music_beats_s)}")
    beats = np.asarray(beats, dtype=np.float64).reshape(-1)
    if not np.isfinite(beats).all():
        raise DataError("music_beats_s: expected finite beat times in seconds, found NaN/inf")
    return beats


def _check_seconds(name: str, value) -> None:
    """A duration in seconds >= 0 (0 = off), O(1)."""
    if isinstance(value, (int, float, np.integer, np.floating)) and value == 0:
        return
    check_positive(name, value, "a non-negative, finite number of seconds")


# ---- does the dance follow this music? ------------------------------------------------------
#: ``BeatAlignment.follows_beats``: BAS must beat the shifted dance by more than this many stds.
FOLLOWS_Z = 3.0
#: Relative spread (max - min over max |x|) under which an energy curve counts as constant.
CONSTANT_REL = 1e-9


def shift_offsets(duration_s: float, n_shifts: int = 20, *, seed: int = 0,
                  min_shift_s: float = 1.0) -> np.ndarray:
    """The shift control's offsets in seconds, (n_shifts,) sorted: drawn uniformly from
    ``[min_shift_s, duration_s - min_shift_s]`` by ``np.random.default_rng(seed)``, so they are
    deterministic, never 0 and at least ``min_shift_s`` from 0 and from the end (a circular shift
    by s is one by s - duration_s). Drawn rather than evenly spaced so that no spacing can alias
    with the beat period. duration_s >= 2 * min_shift_s > 0; n_shifts >= 1; seed an integer."""
    _check_count("shift_offsets n_shifts", n_shifts)
    if not isinstance(seed, numbers.Integral) or isinstance(seed, (bool, np.bool_)):
        raise DataError(f"seed: expected an integer (the offsets must be reproducible), "
                        f"found {describe(seed)}")
    check_positive("shift_offsets min_shift_s", min_shift_s, "a positive, finite number of seconds")
    check_positive("shift_offsets duration_s", duration_s, "a positive, finite number of seconds")
    if duration_s < 2 * min_shift_s:
        raise DataError(f"duration_s: expected at least 2 * min_shift_s = {2 * min_shift_s:g} s, "
                        f"found {duration_s:g} s")
    rng = np.random.default_rng(int(seed))
    return np.sort(rng.uniform(min_shift_s, duration_s - min_shift_s, int(n_shifts)))


def bas_shift_control(joints, music_beats_s, fps: float, *, n_shifts: int = 20,
                      variant: str = "bailando", seed: int = 0,
                      min_shift_s: float = 1.0) -> tuple[float, float]:
    """The chance level of this dance's BAS: ``(mean, std)`` (population std) of the BAS of the
    same dance circularly shifted against the music by each of ``shift_offsets(D, n_shifts,
    seed=seed, min_shift_s=min_shift_s)``.

    D = (T-1)/fps is the part of the song BAS sees (beats at or after it are dropped, as in
    ``beat_align_score``). Shifting the dance by s against the music moves the music beats to
    ``(b + s) mod D``; the motion beats stay as they are, so the wrap leaves no seam in the
    motion. Each shifted score is ``beat_align_score(joints, (beats + s) % D, fps, variant)``.
    joints: (T, J, 3) metres with D >= 2 * min_shift_s; fps > 0. No motion beats or no music
    beats inside the motion give (0.0, 0.0) with one ``MetricWarning``.
    """
    _bas, scores = _shift_scores("bas_shift_control", joints, music_beats_s, fps, n_shifts,
                                 variant, seed, min_shift_s)
    return float(np.mean(scores)), float(np.std(scores))


@dataclass(frozen=True)
class BeatAlignment:
    """BAS of a dance beside its shift control (``beat_alignment_report``).

    bas: BAS against the music's beats. shift_mean, shift_std: mean and std of the BAS of the same
    dance shifted against the music. z = (bas - shift_mean) / shift_std; when shift_std is 0 it is
    +inf / -inf for bas above / below the mean and 0.0 for bas equal to it.
    """

    bas: float
    shift_mean: float
    shift_std: float
    z: float

    @property
    def follows_beats(self) -> bool:
        """bas > shift_mean + 3 shift_std: the dance meets these beats better than chance."""
        return bool(self.bas > self.shift_mean + FOLLOWS_Z * self.shift_std)

    def __str__(self) -> str:
        # On strictly periodic music a dance locked to the beats also scores well at shifts near
        # whole beat periods, so z tops out near 2 (1 - 0.25) / 0.34 at 120 BPM: between 1 and 3
        # the dance does hit these beats more than its shifted self, short of the strict test.
        if self.follows_beats:
            verdict = "follows the beats"
        elif self.z > 1:
            verdict = (f"hits these beats more than its shifted self, short of the strict test "
                       f"(z > {FOLLOWS_Z:g})")
        else:
            verdict = "no better than the same dance shifted: it does not follow these beats"
        return (f"BAS {self.bas:.3f} vs {self.shift_mean:.3f} +- {self.shift_std:.3f} for the same "
                f"dance shifted (z = {self.z:.1f}): {verdict}")


def beat_alignment_report(joints, music_beats_s, fps: float, *, n_shifts: int = 20,
                          variant: str = "bailando", seed: int = 0,
                          min_shift_s: float = 1.0) -> BeatAlignment:
    """BAS and its shift control in one ``BeatAlignment`` (arguments as ``bas_shift_control``);
    ``str()`` of it is a one-line answer to "does this dance follow these beats?"."""
    bas, scores = _shift_scores("beat_alignment_report", joints, music_beats_s, fps, n_shifts,
                                variant, seed, min_shift_s)
    return _report(float(bas), scores)


def _shift_scores(name, joints, music_beats_s, fps, n_shifts, variant, seed, min_shift_s):
    """(BAS, (n_shifts,) BAS of the shifted dance); validates every argument first."""
    check_positive(f"{name} fps", fps, _FPS)
    v = get_variant(variant)
    P = as_joints(joints, "joints")
    beats = _beat_times(music_beats_s)
    _check_count(f"{name} n_shifts", n_shifts)
    check_positive(f"{name} min_shift_s", min_shift_s, "a positive, finite number of seconds")
    D = (len(P) - 1) / fps
    if D < 2 * min_shift_s:
        raise DataError(f"joints: expected a dance of at least 2 * min_shift_s = "
                        f"{2 * min_shift_s:g} s to shift against the music, found {D:.3f} s "
                        f"({len(P)} frames at {fps:g} fps)")
    offsets = shift_offsets(D, n_shifts, seed=seed, min_shift_s=min_shift_s)
    beats = beats[(beats >= 0) & (beats < D)]
    d = motion_beats(P, fps, v)
    if len(d) == 0 or len(beats) == 0:
        what = (f"no motion beats in {len(P)} frames (motionless or too short)" if len(d) == 0
                else f"no music beats inside the motion's {D:.2f} s")
        warnings.warn(f"{name}: {what}; score and control 0", MetricWarning, stacklevel=3)
        return 0.0, np.zeros(len(offsets))
    return _shifted_alignment(d, beats, D, offsets, v)


def _shifted_alignment(dance_beats, beats, D, offsets, v: BeatVariant):
    """(BAS of ``dance_beats`` against ``beats``, (len(offsets),) BAS against the music beats
    moved to ``(beats + s) mod D`` for each offset s); beats in [0, D) seconds."""
    def score(b):
        if v.music_to_motion:
            return alignment(b, dance_beats, v.sigma_s)
        return alignment(dance_beats, b, v.sigma_s)

    return score(beats), np.array([score(np.mod(beats + s, D)) for s in offsets])


def on_beat_reference(music_beats_s, duration_s: float, *, n_shifts: int = 20,
                      variant: str = "bailando", seed: int = 0,
                      min_shift_s: float = 1.0) -> BeatAlignment:
    """The ``beat_alignment_report`` of a reference dance that has a motion beat exactly on every
    music beat in [0, duration_s): BAS 1 and the z that hitting every beat earns against the same
    20 shifts, the yardstick for a real dance's z on this music. On strictly periodic beats the
    shifts that land near a whole number of beat periods re-align the reference, so its z stays
    near 2.2 at 120 BPM however good the dance; a tempo change or rubato lifts it.

    music_beats_s: (B,) seconds; duration_s: the dance's D = (T-1)/fps, >= 2 * min_shift_s; the
    other arguments as ``bas_shift_control``. No beat inside D gives BAS 0 and z 0 with a
    ``MetricWarning``."""
    v = get_variant(variant)
    beats = _beat_times(music_beats_s)
    offsets = shift_offsets(duration_s, n_shifts, seed=seed, min_shift_s=min_shift_s)  # checks
    D = float(duration_s)
    beats = beats[(beats >= 0) & (beats < D)]
    if len(beats) == 0:
        warnings.warn(f"on_beat_reference: no music beats inside {D:.2f} s; score and control 0",
                      MetricWarning, stacklevel=2)
        return BeatAlignment(bas=0.0, shift_mean=0.0, shift_std=0.0, z=0.0)
    bas, scores = _shifted_alignment(beats, beats, D, offsets, v)
    return _report(float(bas), scores)


def _report(bas: float, scores: np.ndarray) -> BeatAlignment:
    """``BeatAlignment`` of a BAS and the BAS of its shifted copies."""
    mean, std = float(np.mean(scores)), float(np.std(scores))
    if std > 0:
        z = (bas - mean) / std
    else:
        z = 0.0 if bas == mean else float(np.copysign(np.inf, bas - mean))
    return BeatAlignment(bas=bas, shift_mean=mean, shift_std=std, z=float(z))


def energy_curves(joints, fps: float, music_envelope, envelope_fps: float, *,
                  window_s: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Per-window motion and music energy, ``(motion, music)``, (n,) each; window k covers
    ``[k W, (k+1) W)`` seconds, W = window_s.

    motion[k]: the mean over the speed samples t with t/fps in window k of
    ``joint_speed(joints, fps, 0) * fps`` (m/s, unsmoothed; sample t is the displacement from
    frame t to t+1, so the last frame opens none). music[k]: the mean of the samples i of
    ``music_envelope`` (an onset-strength or RMS curve, (N,), its own units) with i/envelope_fps
    in window k. n = floor(min(T/fps, N/envelope_fps) / W) whole windows (a partial last window
    is dropped; so is a last one without a speed sample). The durations T/fps and N/envelope_fps
    must agree within one frame of the coarser rate; window_s must hold at least one frame of
    each rate; at least 1 window.
    """
    return _energy_curves("energy_curves", joints, fps, music_envelope, envelope_fps, window_s,
                          min_windows=1)


def energy_correlation(joints, fps: float, music_envelope, envelope_fps: float, *,
                       window_s: float = 1.0) -> float:
    """Pearson correlation, in [-1, 1], of the per-window motion and music energy of
    ``energy_curves`` (arguments as there; at least 3 whole windows): > 0 when the dance moves
    more where the music is louder or busier. 0.0 (not NaN) when either curve is constant (its
    spread max - min is at most 1e-9 of its largest magnitude, e.g. a motionless dance)."""
    motion, music = _energy_curves("energy_correlation", joints, fps, music_envelope,
                                   envelope_fps, window_s, min_windows=3)
    if _constant(motion) or _constant(music):
        return 0.0
    r = np.corrcoef(motion, music)[0, 1]
    return float(np.clip(r, -1.0, 1.0))


def _energy_curves(name, joints, fps, music_envelope, envelope_fps, window_s, min_windows):
    check_positive(f"{name} fps", fps, _FPS)
    check_positive(f"{name} envelope_fps", envelope_fps, _FPS)
    check_positive(f"{name} window_s", window_s, "a positive, finite number of seconds")
    P = as_joints(joints, "joints", min_frames=2)
    env = real_array("music_envelope", music_envelope)
    if env.ndim != 1 or len(env) == 0:
        raise DataError(f"music_envelope: expected a non-empty (N,) curve, found shape "
                        f"{env.shape}")
    if not np.isfinite(env).all():
        bad = int((~np.isfinite(env)).sum())
        raise DataError(f"music_envelope: expected finite values, found {bad} NaN/inf of "
                        f"{env.size}")
    frame = max(1 / fps, 1 / envelope_fps)
    if window_s < frame:
        raise DataError(f"{name} window_s: expected at least one frame of the motion (1/fps) and "
                        f"of the envelope (1/envelope_fps), {frame:g} s, found {window_s!r}")
    motion_s, music_s = len(P) / fps, len(env) / envelope_fps
    if abs(motion_s - music_s) > frame + 1e-9:
        raise DataError(f"music_envelope: expected the motion's duration ({len(P)} frames at "
                        f"{fps:g} fps = {motion_s:.3f} s, within {frame:g} s), found {len(env)} "
                        f"samples at {envelope_fps:g} fps = {music_s:.3f} s")
    n = _window_index(min(motion_s, music_s), window_s)
    n = min(n, _window_index((len(P) - 2) / fps, window_s) + 1)   # up to the last speed sample
    if n < min_windows:
        raise DataError(f"joints and music_envelope: expected at least {min_windows} whole "
                        f"windows of window_s = {window_s:g} s, found {n} "
                        f"({motion_s:.3f} s of motion, {music_s:.3f} s of envelope)")
    speed = joint_speed(P, fps, 0) * fps
    return _window_means(speed, fps, window_s, n), _window_means(env, envelope_fps, window_s, n)


def _window_means(x: np.ndarray, rate: float, window_s: float, n: int) -> np.ndarray:
    """Mean of the samples i of x with i/rate in [k W, (k+1) W), k = 0 .. n-1 (every window
    holds one sample or more when W >= 1/rate)."""
    k = _window_index(np.arange(len(x)) / rate, window_s)
    keep = k < n
    sums = np.bincount(k[keep], weights=x[keep], minlength=n)
    counts = np.bincount(k[keep], minlength=n)
    return sums / counts


def _window_index(time_s, window_s: float):
    """floor(time_s / window_s), a time on a window boundary (to 1e-9) opening the next one."""
    k = np.floor(np.asarray(time_s) / window_s + 1e-9).astype(np.int64)
    return int(k) if k.ndim == 0 else k


def _constant(x: np.ndarray) -> bool:
    return bool(np.ptp(x) <= CONSTANT_REL * np.abs(x).max())


def _check_count(name: str, value) -> None:
    """A whole number >= 1 (not bool), O(1)."""
    if not isinstance(value, numbers.Integral) or isinstance(value, (bool, np.bool_)) \
            or value < 1:
        raise DataError(f"{name}: expected a whole number >= 1, found {describe(value)}")
