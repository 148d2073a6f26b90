"""Metrics that say whether a dance follows real music and keeps its feet planted: planted-foot
speed, below-floor fraction, BAS beside its shift control, and motion/music energy correlation.
Values on hand-made sequences, not shapes."""
from __future__ import annotations

import re
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mrdlib import metrics
from mrdlib.errors import DataError
from mrdlib.metrics.beats import BeatAlignment
from mrdlib.motion import CONTACT_SPEED
from mrdlib.skeleton import SMPL24

FIXED = settings(max_examples=25, deadline=None, derandomize=True, database=None)
L_FOOT = (SMPL24.index("left_ankle"), SMPL24.index("left_foot"))     # ankle and toe
R_FOOT = (SMPL24.index("right_ankle"), SMPL24.index("right_foot"))


# ---- planted feet -------------------------------------------------------------------------------
def feet(T, fps=30, left_x=None, left_y=None, right_y=0.5):
    """All joints at y = 1 m except the feet: the left foot at (left_x, left_y, 0) per frame, the
    right foot still at height right_y."""
    P = np.zeros((T, 24, 3))
    P[..., 1] = 1.0
    t = np.arange(T) / fps
    for j in L_FOOT:
        P[:, j, 0] = 0.3 * t if left_x is None else left_x
        P[:, j, 1] = 0.0 if left_y is None else left_y
    for j in R_FOOT:
        P[:, j, 1] = right_y
    return P


def test_a_foot_sliding_on_the_floor_at_0_3_m_s_scores_0_3():
    assert metrics.planted_foot_speed(feet(60), 30) == pytest.approx(0.3, abs=0.3e-6)
    # the same slide filmed at 60 fps is the same speed in m/s
    assert metrics.planted_foot_speed(feet(120, fps=60), 60) == pytest.approx(0.3, abs=0.3e-6)


def test_a_foot_that_stays_put_on_the_floor_scores_0_and_the_median_is_taken():
    assert metrics.planted_foot_speed(feet(60, left_x=0.2), 30) == 0.0
    # left ankle and toe slide at 0.3 m/s; the right ankle stands still on the floor
    P = feet(60)
    P[:, R_FOOT[0], 1] = 0.0
    assert metrics.planted_foot_speed(P, 30) == pytest.approx(0.3, abs=3e-7)    # mean: 0.2
    P[:, R_FOOT[1], 1] = 0.0                       # and the right toe too: 2 of 4 slide
    assert metrics.planted_foot_speed(P, 30) == pytest.approx(0.15, abs=3e-7)


def test_a_lifted_foot_is_not_counted():
    T, fps = 90, 30
    t = np.arange(T) / fps
    x = np.where(t < 1.0, 0.3 * t, 0.3 + 1.0 * (t - 1.0))       # 0.3 m/s, then 1 m/s ...
    y = np.where(t < 1.0, 0.0, 0.2)                              # ... 20 cm up in the air
    assert metrics.planted_foot_speed(feet(T, fps, x, y), fps) == pytest.approx(0.3, abs=0.3e-6)
    # nothing planted at all (the floor given below every foot): the documented 0.0
    P = feet(T, fps, left_y=0.2)
    assert metrics.planted_foot_speed(P, fps, floor=0.0) == 0.0
    assert metrics.planted_foot_speed(P, fps) == pytest.approx(0.3, abs=0.3e-6)   # floor = 0.2


def test_vertical_motion_is_not_horizontal_speed():
    T, fps = 90, 30
    t = np.arange(T) / fps
    bob = 0.01 + 0.01 * np.sin(2 * np.pi * t)                    # within 2 cm, 0.06 m/s at most
    assert metrics.planted_foot_speed(feet(T, fps, left_y=bob), fps) == pytest.approx(0.3,
                                                                                        abs=3e-7)
    assert metrics.planted_foot_speed(feet(T, fps, left_x=0.0, left_y=bob), fps) == 0.0


def test_a_foot_jittering_up_and_down_fast_is_not_planted():
    T, fps = 60, 30
    jitter = np.where(np.arange(T) % 2 == 0, 0.0, 0.03)          # 3 cm per frame: 0.9 m/s
    assert metrics.planted_foot_speed(feet(T, fps, left_y=jitter), fps, floor=0.0) == 0.0
    # with a vertical tolerance above 0.9 m/s the same frames count as planted
    assert metrics.planted_foot_speed(feet(T, fps, left_y=jitter), fps, floor=0.0,
                                      speed_tol=1.0) == pytest.approx(0.3, abs=3e-7)


def test_a_pair_counts_only_when_the_foot_is_low_at_both_ends():
    hover = np.where(np.arange(40) % 2 == 0, 0.04, 0.06)        # around 5 cm, 0.2 m/s at 10 fps
    P = feet(40, fps=10, left_y=hover)
    assert metrics.planted_foot_speed(P, 10, floor=0.0) == 0.0
    assert metrics.planted_foot_speed(P, 10, floor=0.0, height_tol=0.07) == pytest.approx(
        0.3, abs=3e-7)


def test_both_thresholds_are_strict():
    P = feet(20, left_y=0.05)
    assert metrics.planted_foot_speed(P, 30, floor=0.0) == 0.0          # exactly height_tol
    assert metrics.planted_foot_speed(P, 30, floor=0.0, height_tol=0.0500001) == pytest.approx(
        0.3, abs=3e-7)
    # the left foot steps 25 cm up and down every frame at 2 fps: 0.5 m/s vertically
    step = feet(20, fps=2, left_y=np.where(np.arange(20) % 2 == 0, 0.0, 0.25), right_y=2.0)
    assert metrics.planted_foot_speed(step, 2, height_tol=1.0, speed_tol=0.5) == 0.0
    assert metrics.planted_foot_speed(step, 2, height_tol=1.0, speed_tol=0.5000001) == \
        pytest.approx(0.3, abs=3e-7)


def test_y_is_up_swapping_x_and_y_changes_the_answer():
    P = feet(60)
    assert metrics.planted_foot_speed(P, 30) == pytest.approx(0.3, abs=3e-7)
    # swapped, the left foot rises 0.3 m/s off the floor and the right foot stands still on it
    assert metrics.planted_foot_speed(P[..., [1, 0, 2]], 30) == 0.0


@FIXED
@given(seed=st.integers(0, 2**16), dx=st.floats(-50, 50), dz=st.floats(-50, 50),
       k=st.sampled_from([0.5, 2.0, 3.0]))
def test_planted_speed_ignores_horizontal_translation_and_scales_with_time(seed, dx, dz, k):
    rng = np.random.default_rng(seed)
    T, fps = 40, 30
    P = np.cumsum(rng.normal(0, 0.01, (T, 24, 3)), axis=0)
    P[..., 1] = np.abs(np.cumsum(rng.normal(0, 0.002, (T, 24)), axis=0))   # near the floor
    base = metrics.planted_foot_speed(P, fps)
    assert base > 0
    moved = metrics.planted_foot_speed(P + [dx, 0.0, dz], fps)
    assert moved == pytest.approx(base, rel=1e-9, abs=1e-9)
    # played k times faster: every speed (and the vertical tolerance) k times larger
    faster = metrics.planted_foot_speed(P, k * fps, speed_tol=k * CONTACT_SPEED)
    assert faster == pytest.approx(k * base, rel=1e-12)


# ---- below the floor ----------------------------------------------------------------------------
def test_below_floor_fraction_exact_values_and_strict_boundary():
    P = np.full((4, 24, 3), 1.5)
    P[1, 3, 1] = -0.03              # 3 cm below: counts
    P[2, 5, 1] = -0.02              # exactly depth below: does not count (strict)
    P[3, 7, 1] = -0.01              # 1 cm below: does not count
    assert metrics.below_floor_fraction(P) == 0.25
    assert metrics.below_floor_fraction(P, depth=0.0) == 0.75          # any joint below 0
    assert metrics.below_floor_fraction(P, floor=1.0) == 0.75          # all three below 0.98
    assert metrics.below_floor_fraction(P, floor=-1.0) == 0.0
    assert metrics.below_floor_fraction(P[:1]) == 0.0                  # 1 frame is a sequence
    # the boundary on exactly representable numbers: floor 0.5, depth 0.25 -> limit 0.25
    Q = np.full((2, 24, 3), 1.0)
    Q[0, 0, 1] = 0.25
    Q[1, 0, 1] = np.nextafter(0.25, 0.0)
    assert metrics.below_floor_fraction(Q, floor=0.5, depth=0.25) == 0.5


# ---- BAS beside its shift control ---------------------------------------------------------------
FPS = 60


def dance_on(beats, T, fps=FPS):
    """Every joint moves along x with a speed proportional to the distance to the nearest beat:
    0 exactly at each beat (a frame time), symmetric around it, so the motion beats are the
    beats."""
    t = np.arange(T) / fps
    v = np.abs(t[:, None] - np.asarray(beats)[None, :]).min(axis=1)
    x = np.concatenate([[0.0], np.cumsum(v[:-1] / fps)])
    P = np.repeat(SMPL24.rest_joints()[None] + [0, 1, 0], T, axis=0)
    P[..., 0] += x[:, None]
    return P


def irregular_beats(seed, duration_s, fps=FPS):
    """Beats on the frame grid with intervals of 0.4 .. 0.8 s (a song with an uneven pulse)."""
    gaps = np.round(np.random.default_rng(seed).uniform(0.4, 0.8, 200) * fps) / fps
    b = 0.5 + np.concatenate([[0.0], np.cumsum(gaps)])
    return b[b < duration_s - 0.5]


T20 = 20 * FPS + 1                      # D = (T-1)/fps = 20 s exactly
BEATS = irregular_beats(0, 20.0)
DANCE = dance_on(BEATS, T20)


def test_the_test_dance_has_its_motion_beats_on_the_music_beats():
    np.testing.assert_allclose(metrics.motion_beats(DANCE, FPS), BEATS, atol=1e-9)


def test_a_dance_on_the_beats_beats_its_shift_control():
    mean, std = metrics.bas_shift_control(DANCE, BEATS, FPS)
    bas = metrics.beat_align_score(DANCE, BEATS, FPS)
    assert bas == pytest.approx(1.0, abs=1e-9)
    assert 0.05 < mean < 0.5 and 0 < std < 0.1       # the chance level of ~0.6 s beat gaps
    assert bas > mean + 3 * std
    r = metrics.beat_alignment_report(DANCE, BEATS, FPS)
    assert (r.bas, r.shift_mean, r.shift_std) == (bas, mean, std)
    assert r.z == pytest.approx((bas - mean) / std) and r.z > 3 and r.follows_beats
    assert str(r).endswith(": follows the beats")
    # the same dance against another song's beats does not follow them
    other = irregular_beats(1, 20.0)
    r = metrics.beat_alignment_report(DANCE, other, FPS)
    assert not r.follows_beats and abs(r.z) < 3
    assert "does not follow these beats" in str(r) or "short of the strict test" in str(r)
    assert str(BeatAlignment(0.40, 0.30, 0.05, 2.0)).endswith(
        "hits these beats more than its shifted self, short of the strict test (z > 3)")
    assert str(BeatAlignment(0.31, 0.30, 0.05, 0.2)).endswith(
        "no better than the same dance shifted: it does not follow these beats")


def test_beats_at_or_after_the_last_frame_time_are_dropped():
    """BAS sees music beats in [0, (T-1)/fps): one half a frame past it counts for nothing, one
    half a frame before it (far from any motion beat) lowers the score."""
    D = (T20 - 1) / FPS
    bas = metrics.beat_align_score(DANCE, BEATS, FPS)
    assert metrics.beat_align_score(DANCE, np.append(BEATS, D + 0.5 / FPS), FPS) == bas
    assert metrics.beat_align_score(DANCE, np.append(BEATS, D - 0.5 / FPS), FPS) < bas


def test_joint_speed_smooths_with_sigma_smoothing_s_times_fps_frames():
    """A one-frame displacement of 1 m becomes a Gaussian bump whose peak is 1 / (sigma
    sqrt(2 pi)) with sigma = 5/60 s * 30 fps = 2.5 frames (and 5 frames at 60 fps)."""
    for fps in (30.0, 60.0):
        P = np.zeros((101, 24, 3))
        P[51:, :, 0] = 1.0                              # every joint jumps 1 m at frame 50 -> 51
        raw = metrics.joint_speed(P, fps, 0.0)
        assert raw[50] == 1.0 and raw.sum() == 1.0
        smooth = metrics.joint_speed(P, fps)
        sigma = 5 / 60 * fps
        assert smooth[50] == pytest.approx(1 / (sigma * np.sqrt(2 * np.pi)), rel=0.01)
        assert smooth.sum() == pytest.approx(1.0, abs=1e-9)


def test_shifting_the_music_by_half_a_period_lowers_bas():
    p = 0.5
    beats = np.arange(1, 40) * p                                 # 0.5 .. 19.5 s
    P = dance_on(beats, T20)
    D = (T20 - 1) / FPS
    assert metrics.beat_align_score(P, beats, FPS) == pytest.approx(1.0, abs=1e-9)
    half = np.mod(beats + p / 2, D)
    assert metrics.beat_align_score(P, half, FPS) < 1e-4        # exp(-0.25^2 / (2 * 0.05^2))
    # the shifted dance instead of the shifted music gives the same score: the dance played
    # 6 frames (0.1 s) later (its start padded with its first pose) against the shifted beats
    later = np.concatenate([np.repeat(P[:1], 6, axis=0), P[:-6]])
    assert metrics.beat_align_score(later, beats, FPS) == pytest.approx(
        metrics.beat_align_score(P, beats - 0.1, FPS), abs=1e-9)
    assert metrics.beat_align_score(later, beats, FPS) == pytest.approx(np.exp(-2), abs=1e-9)
    mean, _ = metrics.bas_shift_control(P, beats, FPS)
    assert mean < 0.6


def test_shift_offsets_are_deterministic_and_never_near_0_or_the_end():
    a = metrics.shift_offsets(20.0, 200, seed=0, min_shift_s=1.0)
    assert np.array_equal(a, metrics.shift_offsets(20.0, 200, seed=0, min_shift_s=1.0))
    assert len(a) == 200 and np.all(np.diff(a) >= 0)
    assert a.min() >= 1.0 and a.max() <= 19.0 and a.min() < 1.2 and a.max() > 18.8
    assert not np.array_equal(a, metrics.shift_offsets(20.0, 200, seed=1, min_shift_s=1.0))
    assert metrics.bas_shift_control(DANCE, BEATS, FPS) == metrics.bas_shift_control(
        DANCE, BEATS, FPS)
    assert metrics.bas_shift_control(DANCE, BEATS, FPS, seed=3) != metrics.bas_shift_control(
        DANCE, BEATS, FPS)


def test_the_control_is_the_mean_of_explicitly_shifted_scores():
    D = (T20 - 1) / FPS
    offsets = metrics.shift_offsets(D, 2, seed=7, min_shift_s=2.0)
    by_hand = [metrics.beat_align_score(DANCE, np.sort(np.mod(BEATS + s, D)), FPS)
               for s in offsets]
    mean, std = metrics.bas_shift_control(DANCE, BEATS, FPS, n_shifts=2, seed=7, min_shift_s=2.0)
    assert mean == pytest.approx(np.mean(by_hand), abs=1e-12)
    assert std == pytest.approx(abs(by_hand[0] - by_hand[1]) / 2, abs=1e-12)
    assert by_hand[0] != by_hand[1]
    # FACT's direction (motion beat -> music beat) takes the same shifts
    by_hand = [metrics.beat_align_score(DANCE, np.mod(BEATS + s, D), FPS, "fact")
               for s in offsets]
    mean, _ = metrics.bas_shift_control(DANCE, BEATS, FPS, n_shifts=2, seed=7, min_shift_s=2.0,
                                        variant="fact")
    assert mean == pytest.approx(np.mean(by_hand), abs=1e-12)


def test_beat_alignment_text_and_zero_std():
    r = BeatAlignment(bas=0.452, shift_mean=0.301, shift_std=0.020, z=7.5)
    assert str(r) == ("BAS 0.452 vs 0.301 +- 0.020 for the same dance shifted (z = 7.5): "
                      "follows the beats")
    assert BeatAlignment(0.36, 0.3, 0.02, 3.0).follows_beats is False     # exactly 3 std
    assert BeatAlignment(0.3601, 0.3, 0.02, 3.005).follows_beats is True
    r = metrics.beat_alignment_report(DANCE, BEATS, FPS, n_shifts=1)     # one shift: std 0
    assert r.shift_std == 0.0 and r.z == np.inf and r.follows_beats
    assert "(z = inf)" in str(r)


def test_a_motionless_dance_takes_the_decided_zero_with_one_warning():
    still = np.repeat(DANCE[:1], T20, axis=0)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        r = metrics.beat_alignment_report(still, BEATS, FPS)
    assert [str(w.message) for w in caught if issubclass(w.category, metrics.MetricWarning)] \
        == ["beat_alignment_report: no motion beats in 1201 frames (motionless or too short); "
            "score and control 0"]
    assert (r.bas, r.shift_mean, r.shift_std, r.z, r.follows_beats) == (0.0, 0.0, 0.0, 0.0, False)
    with pytest.warns(metrics.MetricWarning, match="no music beats"):
        assert metrics.bas_shift_control(DANCE, [25.0], FPS) == (0.0, 0.0)


def test_the_on_beat_reference_is_the_report_of_a_dance_with_a_beat_on_every_music_beat():
    D = (T20 - 1) / FPS
    def fields(r):
        return pytest.approx((r.bas, r.shift_mean, r.shift_std, r.z), abs=1e-9)

    ref = metrics.on_beat_reference(BEATS, D)
    # DANCE's motion beats are BEATS (to 1e-9 s), so its report is the reference's
    assert (ref.bas, ref.shift_mean, ref.shift_std, ref.z) == fields(
        metrics.beat_alignment_report(DANCE, BEATS, FPS))
    assert ref.bas == pytest.approx(1.0, abs=1e-12) and ref.z > 3
    for kw in ({"seed": 4}, {"n_shifts": 7}, {"min_shift_s": 3.0}):
        r = metrics.on_beat_reference(BEATS, D, **kw)
        assert (r.bas, r.shift_mean, r.shift_std, r.z) == fields(
            metrics.beat_alignment_report(DANCE, BEATS, FPS, **kw))
    # beats at or after D do not count, as in BAS: a beat added past the end changes nothing
    assert metrics.on_beat_reference(np.append(BEATS, D + 0.2), D) == ref
    # FACT's direction (motion beat -> music beat) scores the same shifts the other way round
    offsets = metrics.shift_offsets(D, 20)
    fact = [metrics.beat_align_score(DANCE, np.mod(BEATS + s, D), FPS, "fact") for s in offsets]
    by_hand = [np.mean(np.exp(-np.min((BEATS[:, None] - np.mod(BEATS + s, D)[None]) ** 2, 1)
                              / (2 * 0.05 ** 2))) for s in offsets]
    r = metrics.on_beat_reference(BEATS, D, variant="fact")
    assert r.bas == 1.0 and r.shift_mean == pytest.approx(np.mean(by_hand), abs=1e-12)
    assert r.shift_mean != pytest.approx(np.mean(fact), abs=1e-3)   # DANCE's FACT beats differ


def test_on_periodic_beats_even_the_on_beat_reference_stays_near_z_2_2():
    """The ceiling notebook 10 derives: at period P the shift that lands phi from a whole number
    of periods scores exp(-phi^2 / 2 sigma^2), so z -> (1 - m) / sqrt(E[f^2] - m^2) with
    m = sigma sqrt(2 pi) / P and E[f^2] = sigma sqrt(pi) / P: 2.215 at 120 BPM, sigma 0.05 s."""
    P, sigma = 0.5, 0.05
    m = sigma * np.sqrt(2 * np.pi) / P
    z_max = (1 - m) / np.sqrt(sigma * np.sqrt(np.pi) / P - m * m)
    ref = metrics.on_beat_reference(np.arange(0.25, 60.0, P), 60.0, n_shifts=4000)
    assert z_max == pytest.approx(2.215, abs=1e-3)
    assert ref.z == pytest.approx(z_max, rel=0.05) and not ref.follows_beats
    assert ref.shift_mean == pytest.approx(m, rel=0.05)
    # a tempo ramp (0.62 s -> 0.45 s beats) makes shifted copies miss: far above 3
    ramp = np.cumsum(np.linspace(0.62, 0.45, 100))
    assert metrics.on_beat_reference(ramp, float(ramp[-1]) + 0.1).z > 10


def test_the_on_beat_reference_checks_its_arguments():
    with pytest.raises(DataError, match="duration_s"):
        metrics.on_beat_reference(BEATS, 1.5)                     # under 2 * min_shift_s
    with pytest.raises(DataError, match="duration_s"):
        metrics.on_beat_reference(BEATS, float("nan"))
    with pytest.raises(DataError, match="music_beats_s"):
        metrics.on_beat_reference(["a"], 20.0)
    with pytest.raises(DataError, match="n_shifts"):
        metrics.on_beat_reference(BEATS, 20.0, n_shifts=0)
    with pytest.warns(metrics.MetricWarning, match="no music beats inside 20.00 s"):
        r = metrics.on_beat_reference([25.0], 20.0)
    assert (r.bas, r.shift_mean, r.shift_std, r.z) == (0.0, 0.0, 0.0, 0.0)


# ---- energy -------------------------------------------------------------------------------------
def dance_with_speed(speed_per_frame_m, fps):
    """Every joint moves along x by speed_per_frame_m[t] metres from frame t to t+1."""
    x = np.concatenate([[0.0], np.cumsum(speed_per_frame_m)])
    P = np.repeat(SMPL24.rest_joints()[None] + [0, 1, 0], len(x), axis=0)
    P[..., 0] += x[:, None]
    return P


def test_a_dance_that_follows_the_envelope_correlates():
    fps, env_fps, seconds = 30, 30, 12
    t = np.arange(seconds * env_fps) / env_fps
    env = 1.0 + np.sin(2 * np.pi * t / 5.0) + 0.3 * np.sin(2 * np.pi * t / 1.7)
    P = dance_with_speed(0.02 * env[:-1], fps)                 # T = 360 frames = 12 s
    assert metrics.energy_correlation(P, fps, env, env_fps) > 0.9
    assert metrics.energy_correlation(P, fps, -env, env_fps) < -0.9
    still = np.repeat(P[:1], len(P), axis=0)
    assert metrics.energy_correlation(still, fps, env, env_fps) == 0.0
    steady = dance_with_speed(np.full(len(P) - 1, 0.01), fps)  # constant speed: also constant
    assert metrics.energy_correlation(steady, fps, env, env_fps) == 0.0
    assert metrics.energy_correlation(P, fps, np.full(len(env), 2.0), env_fps) == 0.0


def test_windows_are_aligned_a_one_window_shift_breaks_the_correlation():
    fps, env_fps, W = 60, 20, 1.0
    levels = np.array([1.0, 3.0, 1.5, 3.5, 1.0, 2.5, 1.2, 3.2, 0.8, 3.0])   # per 1 s window
    speed = np.repeat(levels, fps)[:-1] / fps                  # T = 600 frames = 10 s
    env = np.repeat(levels, env_fps)                           # 200 samples
    P = dance_with_speed(speed, fps)
    motion, music = metrics.energy_curves(P, fps, env, env_fps, window_s=W)
    np.testing.assert_allclose(motion, levels, rtol=1e-9)
    np.testing.assert_allclose(music, levels, rtol=1e-12)
    assert metrics.energy_correlation(P, fps, env, env_fps) == pytest.approx(1.0, abs=1e-9)
    assert metrics.energy_correlation(P, fps, np.roll(env, env_fps), env_fps) < -0.5
    # half-second windows see the same steps twice as often
    motion, _ = metrics.energy_curves(P, fps, env, env_fps, window_s=0.5)
    np.testing.assert_allclose(motion, np.repeat(levels, 2), rtol=1e-9)


def test_energy_window_counts():
    fps = 30
    env = np.ones(3 * fps)
    env[::7] = 2.0
    P = dance_with_speed(np.linspace(0.01, 0.02, 3 * fps), fps)   # T = 91: 3 s of speed samples
    assert np.isfinite(metrics.energy_correlation(P, fps, env, fps))
    with pytest.raises(DataError, match=r"at least 3 whole windows .* found 2"):
        metrics.energy_correlation(P[:-1], fps, env[:-1], fps)
    motion, music = metrics.energy_curves(P[:-1], fps, env[:-1], fps)
    assert len(motion) == len(music) == 2
    # one-frame windows: the last frame opens no speed sample, so its window is dropped
    Q = dance_with_speed(np.arange(1.0, 30.0) / 100, 10)          # T = 30 frames at 10 fps
    motion, music = metrics.energy_curves(Q, 10, np.arange(30.0), 10, window_s=0.1)
    np.testing.assert_allclose(motion, np.arange(1.0, 30.0) / 10, rtol=1e-9)
    np.testing.assert_array_equal(music, np.arange(29.0))


# ---- validation ---------------------------------------------------------------------------------
P30 = feet(60)
ENV = np.ones(60)
BAD = {
    "planted fps 0": (lambda: metrics.planted_foot_speed(P30, 0), "planted_foot_speed fps",
                      "found 0"),
    "planted fps -30": (lambda: metrics.planted_foot_speed(P30, -30), "fps", "found -30"),
    "planted fps nan": (lambda: metrics.planted_foot_speed(P30, np.nan), "fps", "found nan"),
    "planted 0 frames": (lambda: metrics.planted_foot_speed(P30[:0], 30), "joints",
                         "at least 2 frames, found 0"),
    "planted 1 frame": (lambda: metrics.planted_foot_speed(P30[:1], 30), "joints",
                        "at least 2 frames, found 1"),
    "planted shape": (lambda: metrics.planted_foot_speed(P30[..., :2], 30), "joints",
                      r"found shape \(60, 24, 2\)"),
    "planted joints": (lambda: metrics.planted_foot_speed(P30[:, :20], 30), "joints",
                       r"found shape \(60, 20, 3\)"),
    "planted height_tol": (lambda: metrics.planted_foot_speed(P30, 30, height_tol=0),
                           "height_tol", "found 0"),
    "planted speed_tol": (lambda: metrics.planted_foot_speed(P30, 30, speed_tol=-1),
                          "speed_tol", "found -1"),
    "planted floor": (lambda: metrics.planted_foot_speed(P30, 30, floor=np.nan), "floor", "nan"),
    "below 0 frames": (lambda: metrics.below_floor_fraction(P30[:0]), "joints",
                       "at least 1 frame, found 0"),
    "below shape": (lambda: metrics.below_floor_fraction(P30[0]), "joints",
                    r"found shape \(24, 3\)"),
    "below depth": (lambda: metrics.below_floor_fraction(P30, depth=-0.01), "depth",
                    "found -0.01"),
    "below floor": (lambda: metrics.below_floor_fraction(P30, floor="0"), "floor", "'0'"),
    "shift fps 0": (lambda: metrics.bas_shift_control(DANCE, BEATS, 0), "bas_shift_control fps",
                    "found 0"),
    "shift fps -60": (lambda: metrics.bas_shift_control(DANCE, BEATS, -60), "fps", "found -60"),
    "shift fps nan": (lambda: metrics.bas_shift_control(DANCE, BEATS, np.nan), "fps",
                      "found nan"),
    "report fps 0": (lambda: metrics.beat_alignment_report(DANCE, BEATS, 0),
                     "beat_alignment_report fps", "found 0"),
    "shift 0 frames": (lambda: metrics.bas_shift_control(DANCE[:0], BEATS, FPS), "joints",
                       "at least 1 frame, found 0"),
    "shift 1 frame": (lambda: metrics.bas_shift_control(DANCE[:1], BEATS, FPS), "joints",
                      "at least 2 .* = 2 s .* found 0.000 s"),
    "shift too short": (lambda: metrics.bas_shift_control(DANCE[:100], BEATS, FPS), "joints",
                        r"found 1.650 s \(100 frames at 60 fps\)"),
    "shift shape": (lambda: metrics.bas_shift_control(DANCE[..., 0], BEATS, FPS), "joints",
                    r"found shape \(1201, 24\)"),
    "shift beats": (lambda: metrics.bas_shift_control(DANCE, [0.5, np.nan], FPS),
                    "music_beats_s", "NaN/inf"),
    "shift n_shifts 0": (lambda: metrics.bas_shift_control(DANCE, BEATS, FPS, n_shifts=0),
                         "n_shifts", "0"),
    "shift n_shifts bool": (lambda: metrics.bas_shift_control(DANCE, BEATS, FPS, n_shifts=True),
                            "n_shifts", "True"),
    "shift seed None": (lambda: metrics.bas_shift_control(DANCE, BEATS, FPS, seed=None),
                        "seed", "None"),
    "shift min_shift_s": (lambda: metrics.bas_shift_control(DANCE, BEATS, FPS, min_shift_s=0),
                          "min_shift_s", "found 0"),
    "shift variant": (lambda: metrics.bas_shift_control(DANCE, BEATS, FPS, variant="edge"),
                      "variant", "'edge'"),
    "offsets duration": (lambda: metrics.shift_offsets(1.5, 4), "duration_s", "found 1.5 s"),
    "energy fps 0": (lambda: metrics.energy_correlation(P30, 0, ENV, 30),
                     "energy_correlation fps", "found 0"),
    "energy fps -30": (lambda: metrics.energy_correlation(P30, -30, ENV, 30), "fps", "found -30"),
    "energy fps nan": (lambda: metrics.energy_correlation(P30, np.nan, ENV, 30), "fps",
                       "found nan"),
    "energy envelope_fps 0": (lambda: metrics.energy_correlation(P30, 30, ENV, 0),
                              "envelope_fps", "found 0"),
    "energy envelope_fps nan": (lambda: metrics.energy_curves(P30, 30, ENV, np.nan),
                                "energy_curves envelope_fps", "found nan"),
    "energy 0 frames": (lambda: metrics.energy_correlation(P30[:0], 30, ENV, 30), "joints",
                        "at least 2 frames, found 0"),
    "energy 1 frame": (lambda: metrics.energy_correlation(P30[:1], 30, ENV[:1], 30), "joints",
                       "at least 2 frames, found 1"),
    "energy shape": (lambda: metrics.energy_correlation(P30[:, :, None], 30, ENV, 30), "joints",
                     r"found shape \(60, 24, 1, 3\)"),
    "energy length": (lambda: metrics.energy_correlation(P30, 30, np.ones(90), 30),
                      "music_envelope", r"= 2.000 s.*found 90 samples at 30 fps = 3.000 s"),
    "energy rate": (lambda: metrics.energy_correlation(P30, 30, ENV, 60), "music_envelope",
                    "found 60 samples at 60 fps = 1.000 s"),
    "energy 2-D envelope": (lambda: metrics.energy_correlation(P30, 30, ENV[:, None], 30),
                            "music_envelope", r"found shape \(60, 1\)"),
    "energy empty envelope": (lambda: metrics.energy_correlation(P30, 30, [], 30),
                              "music_envelope", r"found shape \(0,\)"),
    "energy nan envelope": (lambda: metrics.energy_correlation(P30, 30, [np.nan] * 60, 30),
                            "music_envelope", "60 NaN/inf"),
    "energy str envelope": (lambda: metrics.energy_correlation(P30, 30, "loud", 30),
                            "music_envelope", "'loud'"),
    "energy window_s": (lambda: metrics.energy_correlation(P30, 30, ENV, 30, window_s=0.01),
                        "window_s", "found 0.01"),
    "energy window_s 0": (lambda: metrics.energy_correlation(P30, 30, ENV, 30, window_s=0),
                          "window_s", "found 0"),
}


@pytest.mark.parametrize("case", BAD, ids=list(BAD))
def test_bad_arguments_raise_a_data_error_naming_the_argument(case):
    call, arg, found = BAD[case]
    with pytest.raises(DataError) as e:
        call()
    message = str(e.value)
    assert arg in message.split(":")[0] or message.startswith(arg), message
    assert re.search(found, message), message


def test_an_envelope_within_one_frame_of_the_motion_is_accepted():
    P = dance_with_speed(np.linspace(0.01, 0.03, 119), 30)          # 120 frames = 4 s
    env = np.linspace(0.0, 1.0, 121)                                # 4.033 s at 30 fps
    assert metrics.energy_correlation(P, 30, env, 30) > 0.9
    assert metrics.energy_correlation(P, 30, env[:119], 30) > 0.9
    with pytest.raises(DataError, match="music_envelope"):
        metrics.energy_correlation(P, 30, env[:118], 30)
