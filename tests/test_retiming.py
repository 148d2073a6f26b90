"""Beat-aware retiming of stage 1 (mrdlib.graph.retiming): the anchors the dynamic program picks,
the warp's bounds, a dance whose beats land on the music's beats, and stage 1 wiring."""
from __future__ import annotations

import glob
import os

import numpy as np
import pytest

from mrdlib import metrics
from mrdlib.errors import MrdError
from mrdlib.graph.retiming import (
    RetimeConfig,
    beat_anchors,
    beat_retime,
    sample_motion,
    warp_frames,
)
from mrdlib.motion import Motion

FPS = 30.0


def swinging_motion(dance_beats_s, seconds: float) -> Motion:
    """A body whose arms swing with speed minima (rests) exactly at ``dance_beats_s``."""
    T = int(seconds * FPS)
    t = np.arange(T) / FPS
    b = np.concatenate([[-1.0], np.asarray(dance_beats_s, float), [seconds + 1.0]])
    k = np.clip(np.searchsorted(b, t, side="right") - 1, 0, len(b) - 2)
    phase = (t - b[k]) / (b[k + 1] - b[k])                  # 0 at a rest, 1 at the next rest
    angle = 0.8 * (1 - np.cos(np.pi * phase)) * np.where(k % 2 == 0, 1, -1) \
        + np.where(k % 2 == 0, -0.8, 0.8)                    # rest to rest: speed 0 at each end
    rot = np.zeros((T, 24, 3))
    for j in (16, 17, 18, 19):                               # shoulders and elbows
        rot[:, j, 2] = angle
    rot[:, 1, 0] = rot[:, 2, 0] = 0.3 * angle                # hips
    root = np.zeros((T, 3))
    root[:, 1] = 0.9
    return Motion(rot, root, FPS)


def test_anchors_pair_each_music_beat_with_the_dance_beat_near_it():
    out, src, matched = beat_anchors([1, 2, 3], [1.1, 2.1, 3.1], 5.0)
    np.testing.assert_allclose(out, [0, 1, 2, 3, 5])
    np.testing.assert_allclose(src, [0, 1.1, 2.1, 3.1, 5])
    assert matched == 3


def test_anchors_respect_the_drift_bound():
    cfg = RetimeConfig(max_drift_s=0.3)
    out, src, matched = beat_anchors([1.0, 2.0], [1.5, 2.25], 4.0, cfg)   # 0.5 s and 0.25 s away
    assert matched == 1 and np.allclose(out, [0, 2.0, 4.0]) and np.allclose(src, [0, 2.25, 4.0])
    assert beat_anchors([5.0], [5.45], 10.0, cfg)[2] == 0                  # rates fine, too far
    assert beat_anchors([5.0], [4.55], 10.0, cfg)[2] == 0
    assert beat_anchors([5.0], [5.25], 10.0, cfg)[2] == 1


def test_anchors_respect_the_rate_bounds():
    # Matching both would play 1 s of dance in 0.5 s of music (rate 2): only one is kept.
    out, src, matched = beat_anchors([1.0, 1.5], [1.0, 1.9], 3.0, RetimeConfig(max_drift_s=0.4))
    rates = np.diff(src) / np.diff(out)
    assert matched == 1 and np.allclose(src, [0, 1.0, 3.0])
    assert (rates <= 1.2 + 1e-9).all() and (rates >= 0.83 - 1e-9).all()


def test_a_skipped_dance_beat_costs_less_than_a_skipped_music_beat():
    # Dance at twice the music's beat rate: every other dance beat is skipped, every music beat
    # keeps its partner.
    music = np.arange(1, 9) * 1.0
    dance = np.arange(2, 18) * 0.5 + 0.05
    _, _, matched = beat_anchors(music, dance, 10.0)
    assert matched == len(music)


def test_retimed_dance_beats_land_on_the_music_beats():
    music = np.arange(1.0, 9.5, 0.5)                        # 120 BPM
    dance = music + 0.12 * np.sin(0.5 * np.arange(music.size))   # off by up to 0.12 s
    motion = swinging_motion(dance, 10.0)
    before = metrics.motion_beats(motion.joints(), FPS)
    inner = np.abs(before[:, None] - dance[None]).min(axis=1)[1:-1]
    assert inner.max() < 2 / FPS                              # the fixture rests where it says
    out, info = beat_retime(motion, music)
    assert len(out) == len(motion) and out.fps == motion.fps
    after = metrics.motion_beats(out.joints(), FPS)
    near = np.abs(music[:, None] - after[None]).min(axis=1)
    assert np.median(near) <= 1 / FPS and info.matched >= len(music) - 2
    bas_before = metrics.beat_align_score(motion.joints(), music, FPS)
    bas_after = metrics.beat_align_score(out.joints(), music, FPS)
    assert bas_after > bas_before + 0.2, (bas_before, bas_after)


def test_the_warp_is_monotone_within_the_rates_and_keeps_both_ends():
    music = np.arange(1.0, 9.5, 0.5)
    dance = music + 0.12 * np.sin(0.5 * np.arange(music.size))
    _, info = beat_retime(swinging_motion(dance, 10.0), music)
    f = info.source_frames
    assert f[0] == 0 and f[-1] == pytest.approx(len(f) - 1)
    assert (np.diff(f) > 0).all()
    assert np.diff(f).max() <= 1.2 * 1.15 and np.diff(f).min() >= 0.83 / 1.15  # PCHIP overshoot


def test_without_anchors_the_warp_is_the_identity():
    np.testing.assert_allclose(warp_frames(np.array([0.0, 3.0]), np.array([0.0, 3.0]), 91, FPS),
                               np.arange(91))


def test_sample_motion_interpolates_root_and_keeps_frames():
    m = swinging_motion([1.0, 2.0], 3.0)
    m = Motion(m.rotations, m.root + np.arange(len(m))[:, None] * [0.01, 0, 0], FPS)
    half = sample_motion(m, [0.0, 0.5, 1.0, len(m) - 1])
    np.testing.assert_allclose(half.root[:, 0], [0, 0.005, 0.01, (len(m) - 1) * 0.01])
    np.testing.assert_allclose(sample_motion(m, np.arange(len(m))).rotations, m.rotations,
                               atol=1e-6)
    with pytest.raises(MrdError, match="finite 1-D frames"):
        sample_motion(m, [0.0, np.nan])


@pytest.mark.parametrize("kw", [dict(min_rate=1.1), dict(max_rate=0.9), dict(max_drift_s=0),
                                dict(max_skip=-1)])
def test_bad_settings_are_refused(kw):
    with pytest.raises(MrdError, match="RetimeConfig"):
        RetimeConfig(**kw)


def test_stage1_retimes_onto_the_music_and_the_candidates_follow():
    from mrdlib.data import aistpp
    from mrdlib.graph import GraphConfig
    from mrdlib.graph.stage1 import Stage1Config, build_graph, random_embedder, stage1
    from mrdlib.music import Music
    here = os.path.dirname(os.path.abspath(__file__))
    paths = sorted(glob.glob(os.path.join(here, "..", "data_stubs", "aistpp", "motions", "*.pkl")))
    motions = [aistpp.load_motion(p).resample(30) for p in paths[:6]]
    graph = build_graph(motions, random_embedder(20),
                        config=GraphConfig(min_joints=12, pos_floor=0.12, vel_floor=1.2))
    T, period = 300, 14                                   # 10 s at about 128 BPM
    f = np.random.default_rng(0).random((T, 35)).astype(np.float32) * 0.1
    f[::period, 0] = 3.0                                  # onset envelope pulses on the beats
    f[:, 34] = 0
    f[::period, 34] = 1
    music = Music.from_features(f)
    plain = stage1(music, graph, random_embedder(20), config=Stage1Config())
    timed = stage1(music, graph, random_embedder(20), config=Stage1Config(retime=RetimeConfig()))
    assert plain.retiming is None and timed.retiming is not None
    assert len(timed.motion_mg) == T
    beats = music.dance_beats()
    b0 = metrics.beat_align_score(plain.motion_mg.joints(), beats, FPS)
    b1 = metrics.beat_align_score(timed.motion_mg.joints(), beats, FPS)
    assert b1 > b0 + 0.05, (b0, b1)
    # The stitched dance before the warp is the plain one; the candidates follow the warp.
    np.testing.assert_allclose(timed.stitch.motion.rotations, plain.motion_mg.rotations)
    f_src = timed.retiming.source_frames
    c_plain, c_timed = plain.candidate_motion(graph), timed.candidate_motion(graph)
    i = int(np.argmax(np.abs(f_src - np.arange(T))))      # the frame the warp moves most
    lo = int(np.floor(f_src[i]))
    w = f_src[i] - lo
    np.testing.assert_allclose(c_timed[i], c_plain[lo] * (1 - w) + c_plain[lo + 1] * w,
                               atol=1e-5)
    # Built a range of frames at a time (stage 2 reads one chunk of windows): the same values.
    rng = np.random.default_rng(1)
    for res, whole in ((plain, c_plain), (timed, c_timed)):
        frames = res.candidate_frames(graph)
        assert frames.shape == whole.shape and len(frames) == T and frames.ndim == 3
        for a in [0, T - 1, *rng.integers(0, T, 6)]:
            b = int(min(T, a + rng.integers(1, 90)))
            np.testing.assert_array_equal(frames[int(a):b], whole[int(a):b])
        assert frames[5:5].shape == (0,) + whole.shape[1:]


def test_dance_beats_are_the_tracked_beats_moved_by_the_measured_lag():
    """TRACKER_LAG_S is what the tracker trails the true beats by on the training world."""
    from mrdlib import beats
    from mrdlib.data import synth
    from mrdlib.music import Music
    lags = []
    for item in synth.make_dataset(4, 10.0, 5, dancers_per_song=1):
        music = Music.load(item.audio, item.sr)
        tracked = np.flatnonzero(music.features[:, 34] > 0.5) / FPS
        np.testing.assert_allclose(music.dance_beats("fixed"),
                                   np.maximum(tracked - beats.TRACKER_LAG_S, 0))
        truth = np.asarray(item.beat_times)
        d = tracked[:, None] - truth[None]
        lags.append(np.median(d[np.arange(len(tracked)), np.abs(d).argmin(axis=1)]))
    assert abs(np.median(lags) - beats.TRACKER_LAG_S) < 0.02, lags
