"""The beat tracker (mrdlib.beats): librosa's fixed-tempo frames exactly, a dynamic tempo that
follows a tempo change, and clear errors."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mrdlib import audio as A
from mrdlib import beats
from mrdlib.errors import MrdError

SR = A.FEATURE_SR


def _librosa_frames(env: np.ndarray, **kw) -> np.ndarray:
    import librosa
    _, frames = librosa.beat.beat_track(onset_envelope=env, sr=SR, hop_length=A.HOP,
                                        units="frames", **kw)
    return np.asarray(frames, np.int64)


def _clicks_env(bpms_and_seconds, sr: int = 22050) -> tuple[np.ndarray, np.ndarray]:
    """A click track through a list of (bpm, seconds) sections -> (envelope (T,), beat times)."""
    parts, times, t0 = [], [], 0.0
    for bpm, secs in bpms_and_seconds:
        parts.append(A.click_track(bpm, secs, sr))
        times.extend(t0 + np.arange(0, secs - 1e-9, 60.0 / bpm))
        t0 += secs
    return A.onset_envelope(np.concatenate(parts), sr), np.asarray(times)


@pytest.mark.parametrize("seed", range(6))
def test_fixed_tempo_frames_equal_librosa(seed):
    rng = np.random.default_rng(seed)
    T = int(rng.integers(40, 2500))
    env = rng.gamma(0.5, 1.0, T).astype(np.float32)
    period = rng.uniform(8, 40)
    env[(np.arange(T) % period) < 1] += 4.0
    if seed % 2:
        env[: T // 3] = 0.0                          # a silent intro: the first-beat threshold
    ours, tempo = beats.beat_frames(env, 30.0)
    np.testing.assert_array_equal(ours, _librosa_frames(env))
    assert tempo.shape == (1,)


def test_fixed_tempo_frames_equal_librosa_on_music():
    env, _ = _clicks_env([(124.0, 12.0)])
    np.testing.assert_array_equal(beats.beat_frames(env, 30.0)[0], _librosa_frames(env))
    np.testing.assert_array_equal(beats.beat_frames(env, 30.0, tightness=10.0)[0],
                                  _librosa_frames(env, tightness=10.0))
    np.testing.assert_array_equal(beats.beat_frames(env, 30.0, trim=False)[0],
                                  _librosa_frames(env, trim=False))


@settings(max_examples=25, deadline=None, derandomize=True)
@given(st.integers(30, 900), st.integers(0, 2**31 - 1), st.floats(60.0, 180.0))
def test_given_tempo_frames_equal_librosa(T, seed, bpm):
    env = np.random.default_rng(seed).exponential(1.0, T).astype(np.float32)
    np.testing.assert_array_equal(beats.beat_frames(env, 30.0, bpm=bpm)[0],
                                  _librosa_frames(env, bpm=bpm))


def test_time_varying_tempo_equals_librosa_with_the_same_curve():
    env, _ = _clicks_env([(96.0, 15.0), (132.0, 15.0)])
    curve = beats.estimate_tempo(env, 30.0, tracker="dynamic")
    assert curve.shape == env.shape
    np.testing.assert_array_equal(beats.beat_frames(env, 30.0, bpm=curve)[0],
                                  _librosa_frames(env, bpm=curve))


def test_dynamic_tracker_follows_a_tempo_change():
    env, truth = _clicks_env([(96.0, 15.0), (132.0, 15.0)])
    curve = beats.estimate_tempo(env, 30.0, tracker="dynamic")
    assert abs(np.median(curve[30 * 3:30 * 12]) - 96) < 5
    assert abs(np.median(curve[30 * 18:30 * 27]) - 132) < 6
    changes = beats.tempo_changes(curve, 30.0)
    assert len(changes) == 2 and abs(changes[1][0] - 15.0) < 3.0

    def f_measure(frames):
        est = frames / 30.0
        hit = np.abs(est[:, None] - truth[None]).min(axis=1) <= 0.07
        p, r = hit.mean(), (np.abs(truth[:, None] - est[None]).min(axis=1) <= 0.07).mean()
        return 2 * p * r / (p + r + 1e-12)

    fixed = f_measure(beats.beat_frames(env, 30.0, tracker="fixed")[0])
    dynamic = f_measure(beats.beat_frames(env, 30.0, tracker="dynamic")[0])
    assert dynamic > 0.9 and dynamic > fixed + 0.1, (fixed, dynamic)


def test_constant_tempo_has_no_change():
    env, _ = _clicks_env([(110.0, 20.0)])
    changes = beats.tempo_changes(beats.estimate_tempo(env, 30.0, tracker="dynamic"), 30.0)
    assert len(changes) == 1 and abs(changes[0][1] - 110) < 5


def test_audio_beat_track_uses_the_tracker_choice():
    y = np.concatenate([A.click_track(96.0, 15.0, 22050), A.click_track(132.0, 15.0, 22050)])
    fixed, _ = A.beat_track(y, 22050)
    dyn, _ = A.beat_track(y, 22050, tracker="dynamic")
    late = lambda b: np.median(np.diff(b[b > 18.0]))          # noqa: E731
    err_dyn, err_fixed = abs(late(dyn) - 60 / 132), abs(late(fixed) - 60 / 132)
    assert err_dyn < 0.03 and err_fixed > err_dyn


def test_silence_has_no_beats():
    frames, _ = beats.beat_frames(np.zeros(100, np.float32), 30.0)
    assert frames.size == 0


@pytest.mark.parametrize("kwargs, match", [
    (dict(envelope=np.ones((3, 4), np.float32), fps=30.0), "1-D float"),
    (dict(envelope=np.array([1.0, np.nan, 2.0]), fps=30.0), "NaN"),
    (dict(envelope=np.ones(50), fps=0), "fps > 0"),
    (dict(envelope=np.ones(50), fps="30"), "fps > 0"),
    (dict(envelope=np.ones(50), fps=30.0, bpm=-5.0), "bpm > 0"),
    (dict(envelope=np.ones(50), fps=30.0, bpm=np.ones(7) * 100), "one per frame"),
    (dict(envelope=np.ones(50), fps=30.0, tracker="plp"), "tracker"),
    (dict(envelope=np.ones(50), fps=30.0, tightness=0.0), "tightness"),
])
def test_bad_arguments_are_named(kwargs, match):
    with pytest.raises(MrdError, match=match):
        beats.beat_frames(**kwargs)


def test_importing_the_tracker_does_not_import_librosa_beat():
    import subprocess
    import sys
    code = ("import sys, numpy as np; from mrdlib import audio; "
            "audio.music_features(audio.click_track(120.0, 3.0), audio.FEATURE_SR); "
            "print('librosa.beat' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_last_beat_is_the_last_peak_above_half_the_median_peak():
    cum = np.array([0, 10, 0, 0, 10, 0, 6, 0, 4.5, 0.0])    # peaks 10 10 6 4.5: median 8
    assert beats._last_beat(cum) == 8                        # 0.5 * 8 <= 4.5
    cum = np.array([0, 10, 0, 10, 0, 4.5, 0, 0.0])           # peaks 10 10 4.5: median 10
    assert beats._last_beat(cum) == 3                        # 4.5 < 0.5 * 10
    assert beats._last_beat(np.array([1.0, 1.0, 1.0])) == 2  # flat: the last frame
