"""mrdlib.loudness: the RMS level per 1/30 s frame, and stage 1's energy term that reads it."""
import glob
import os

import numpy as np
import pytest

from mrdlib.errors import DataError
from mrdlib.loudness import BLOCK_FRAMES, SILENCE_DB, loudness_db, music_loudness
from mrdlib.music import Music

SR = 16000


def _direct(y, sr, fps, T):
    """The definition, one frame at a time."""
    out = []
    for k in range(T):
        a, b = int(round(k * sr / fps)), int(round((k + 1) * sr / fps))
        seg = np.asarray(y[a:b], np.float64)
        p = float(np.mean(seg * seg)) if len(seg) else 0.0
        out.append(max(10 * np.log10(p) if p > 0 else -np.inf, SILENCE_DB))
    return np.array(out)


def test_a_sine_reads_its_rms_level():
    t = np.arange(2 * SR) / SR
    for amp in (1.0, 0.1):
        level = loudness_db(amp * np.sin(2 * np.pi * 480 * t), SR)
        assert len(level) == 60
        np.testing.assert_allclose(level, 20 * np.log10(amp / np.sqrt(2)), atol=0.01)


def test_frames_follow_the_definition_across_blocks_and_odd_rates():
    rng = np.random.default_rng(0)
    sr = 22050                                  # 735 samples per frame: no rounding
    T = BLOCK_FRAMES + 7
    y = rng.standard_normal(int(T * sr / 30) + 11) * np.linspace(0.01, 1, int(T * sr / 30) + 11)
    got = loudness_db(y, sr)
    assert len(got) == T
    idx = np.r_[0:5, BLOCK_FRAMES - 3:BLOCK_FRAMES + 3, T - 5:T]
    np.testing.assert_allclose(got[idx], _direct(y, sr, 30, T)[idx], atol=1e-4)
    y2 = rng.standard_normal(1001)              # 1001 / 44100 * 30: frames of 1470 samples
    np.testing.assert_allclose(loudness_db(y2, 44100, 30, n_frames=3),
                               _direct(y2, 44100, 30, 3), atol=1e-4)   # past the end: silence
    assert loudness_db(y2, 44100, 30, n_frames=3)[1] == np.float32(SILENCE_DB)


def test_int16_reads_as_full_scale_and_silence_is_the_floor():
    y = (np.sin(np.arange(SR) / SR * 2 * np.pi * 300) * 16384).astype(np.int16)
    np.testing.assert_allclose(loudness_db(y, SR), 20 * np.log10(0.5 / np.sqrt(2)), atol=0.01)
    assert (loudness_db(np.zeros(SR), SR) == np.float32(SILENCE_DB)).all()


def test_music_loudness_is_the_pcm_level_on_the_feature_frames():
    t = np.arange(3 * SR) / SR
    y = np.sin(2 * np.pi * 440 * t) * np.where(t < 1.5, 0.05, 0.5)
    m = Music.load(y.astype(np.float32), SR)
    level = music_loudness(m)
    assert len(level) == len(m.features)
    assert level[:40].mean() < level[50:].mean() - 19        # 20 dB louder after 1.5 s
    assert music_loudness(m) is level                       # computed once
    with pytest.raises(DataError, match="features only"):
        music_loudness(Music.from_features(m.features))


def test_music_past_full_scale_keeps_its_true_level():
    """Samples peaking above 1 are stored divided by their peak (``pcm_scale``); the loudness is
    of the samples as given: 4x the amplitude reads 12.04 dB louder, not clipped to the same."""
    t = np.arange(3 * SR) / SR
    y = (0.4 * np.sin(2 * np.pi * 440 * t)).astype(np.float32)
    quiet, loud = Music.load(y, SR), Music.load(4 * y, SR)
    assert quiet.pcm_scale == 1 and loud.pcm_scale == pytest.approx(1.6, rel=1e-3)
    np.testing.assert_allclose(music_loudness(loud) - music_loudness(quiet),
                               20 * np.log10(4), atol=0.01)
    # a 1.6-peak sine: RMS 1.6 / sqrt(2), +1.07 dB (frames hold non-whole cycles: +-0.1 dB)
    level = music_loudness(loud)[5:-5]
    assert level.mean() == pytest.approx(20 * np.log10(1.6 / np.sqrt(2)), abs=0.02)
    np.testing.assert_allclose(level, 20 * np.log10(1.6 / np.sqrt(2)), atol=0.1)


@pytest.mark.parametrize("bad", [np.zeros((4, 2)), np.array([0.0, np.nan]), ["a"]])
def test_bad_samples_are_named(bad):
    with pytest.raises(DataError, match="loudness_db samples"):
        loudness_db(bad, SR, n_frames=1)


def _graph():
    from mrdlib.data import aistpp
    from mrdlib.graph import GraphConfig
    from mrdlib.graph.stage1 import build_graph, random_embedder
    here = os.path.dirname(os.path.abspath(__file__))
    paths = sorted(glob.glob(os.path.join(here, "..", "data_stubs", "aistpp", "motions", "*.pkl")))
    return build_graph([aistpp.load_motion(p).resample(30) for p in paths[:6]],
                       random_embedder(20),
                       config=GraphConfig(min_joints=12, pos_floor=0.12, vel_floor=1.2))


def test_window_energy_is_the_mean_level_of_each_window():
    from mrdlib.graph.stage1 import window_energy
    t = np.arange(4 * SR) / SR
    m = Music.load((np.sin(2 * np.pi * 440 * t) * np.where(t < 2, 0.05, 0.5)).astype(np.float32),
                   SR)
    bounds = np.array([[0, 20], [20, 50], [50, 81], [81, 120]])
    level = music_loudness(m)
    got, source = window_energy(m, bounds, "loudness")
    assert source == "loudness"
    np.testing.assert_allclose(got, [level[s:e].mean() for s, e in bounds], rtol=1e-6)
    onset, source = window_energy(m, bounds, "onset")
    np.testing.assert_allclose(onset, [np.log(np.maximum(m.features[s:e, 0], 0).mean() + 1e-3)
                                       for s, e in bounds], rtol=1e-6)
    with pytest.warns(UserWarning, match="onset envelope instead"):
        _, source = window_energy(Music.from_features(m.features), bounds, "loudness")
    assert source == "onset"


def test_energy_cost_standardises_among_each_windows_candidates():
    """-z_w * z_wc with z_wc from the mean/std of the window's m best clips, capped at 2."""
    from mrdlib.graph.stage1 import ENERGY_Z_CAP, clip_energy, energy_cost
    graph = _graph()
    n = len(graph.nodes)
    rng = np.random.default_rng(3)
    emission = rng.random((6, n))
    music = np.array([-30.0, -20.0, -10.0, -10.0, -20.0, -30.0])
    cost = energy_cost(music, emission, graph, candidates=5, floor=3.0)
    ce = clip_energy(graph)
    zm = (music - music.mean()) / max(music.std(), 3.0)
    for w in range(6):
        best = np.argsort(emission[w])[:5]
        z = np.clip((ce - ce[best].mean()) / ce[best].std(), -ENERGY_Z_CAP, ENERGY_Z_CAP)
        np.testing.assert_allclose(cost[w], -zm[w] * z, rtol=1e-9, atol=1e-12)
    steady = energy_cost(np.full(6, -20.0), emission, graph, candidates=5, floor=3.0)
    assert np.abs(steady).max() == 0.0                    # no dynamics: the emission is as it was
    floor = energy_cost(music / 100, emission, graph, candidates=5, floor=3.0)
    # a 0.2 dB spread is not stretched to z = +-1: |z_w| <= 0.1 dB / 3 dB
    assert 0 < np.abs(floor).max() <= 0.1 / 3.0 * ENERGY_Z_CAP + 1e-12


def test_the_energy_term_sends_loud_windows_to_lively_clips():
    from mrdlib.graph.stage1 import Stage1Config, clip_energy, random_embedder, stage1
    graph = _graph()
    t = np.arange(int(16 * SR)) / SR
    y = (np.sin(2 * np.pi * 440 * t) * np.where(t < 8, 0.01, 0.8)).astype(np.float32)
    m = Music.load(y, SR)
    ce = clip_energy(graph)
    plain = stage1(m, graph, random_embedder(20))
    res = stage1(m, graph, random_embedder(20), config=Stage1Config(energy_weight=5.0))
    half = len(res.path) // 2
    lively = ce[res.path]
    assert lively[half:].mean() > lively[:half].mean() + 0.3
    gain = ce[res.path][half:].mean() - ce[plain.path][half:].mean()
    assert gain > 0.1, gain
    with pytest.raises(Exception, match="energy_source"):
        Stage1Config(energy_source="rms")
    with pytest.raises(Exception, match="energy_candidates"):
        Stage1Config(energy_candidates=1)
