"""The decided edge cases of mrdlib.metrics: motionless input, too few frames, no beats, NaN/inf,
mixed lengths, 22- vs 24-joint bodies, and the per-sequence feature cache."""
from __future__ import annotations

import warnings

import numpy as np
import pytest

from mrdlib import metrics
from mrdlib.errors import DataError
from mrdlib.skeleton import SMPL24


def walk(T, J=24, seed=0, step=0.01):
    return np.cumsum(np.random.default_rng(seed).normal(0, step, (T, J, 3)), axis=0)


def still(T=30, J=24):
    return np.repeat(SMPL24.rest_joints()[None, :J] + [0, 1, 0], T, axis=0)


# ---- motionless -----------------------------------------------------------------------------
def test_motionless_sequence_decided_values():
    P = still()
    k = metrics.kinetic_features(P).reshape(24, 3)
    assert np.all(k[:, :2] == 0)                                  # no kinetic energy
    assert k[0, 2] == 0 and np.all(k[1:, 2] > 0)                  # EE quirk: 3540 x distance
    g = metrics.geometric_features(P)
    assert np.all(g[[12, 13, 21, 22, 31]] == 0)                   # nothing fast
    assert metrics.pfc(P, fps=30) == 0.0
    with pytest.warns(metrics.MetricWarning, match="no motion beats"):
        assert metrics.beat_align_score(P, [0.1, 0.2], fps=60) == 0.0


def test_no_music_beats_inside_the_motion_scores_zero_with_warning():
    P = walk(120)
    with pytest.warns(metrics.MetricWarning, match="no music beats"):
        assert metrics.beat_align_score(P, [], fps=60) == 0.0
    with pytest.warns(metrics.MetricWarning, match="no music beats"):
        assert metrics.beat_align_score(P, [5.0, 9.0], fps=60) == 0.0


# ---- too few frames -------------------------------------------------------------------------
def test_too_few_frames():
    one = walk(1)
    for fn in (metrics.kinetic_features, metrics.geometric_features):
        with pytest.raises(DataError, match="at least 2 frames"):
            fn(one)
    two = walk(2)                                                 # every EE window is empty
    k = metrics.kinetic_features(two).reshape(24, 3)
    assert np.isfinite(k).all() and np.all(k[:, 2] == 0) and np.all(k[1:, 0] > 0)
    assert metrics.geometric_features(two).shape == (32,)
    with pytest.raises(DataError, match="at least 3 frames"):
        metrics.pfc(two, fps=30)
    with pytest.warns(metrics.MetricWarning, match="no motion beats"):
        assert metrics.beat_align_score(walk(3), [0.01], fps=60) == 0.0


def test_sets_need_two_sequences():
    with pytest.raises(DataError, match="N >= 2"):
        metrics.quality_metrics([walk(50)], [walk(50, seed=1), walk(50, seed=2)])
    with pytest.raises(DataError, match="N >= 2"):
        metrics.diversity(np.zeros((1, 72)))
    with pytest.raises(DataError, match="at least one sequence"):
        metrics.quality_metrics([], [walk(50)])


# ---- bad input ------------------------------------------------------------------------------
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_nan_inf_input_raises_a_clear_data_error(bad):
    P = walk(20)
    P[5, 3, 1] = bad
    for call in (lambda: metrics.kinetic_features(P), lambda: metrics.geometric_features(P),
                 lambda: metrics.pfc(P), lambda: metrics.beat_align_score(P, [0.1], 60),
                 lambda: metrics.foot_skating_ratio(P)):
        with pytest.raises(DataError, match="NaN/inf"):
            call()
    with pytest.raises(DataError, match=r"generated\[1\].*NaN/inf"):
        metrics.quality_metrics([walk(20), P], [walk(20), walk(20, seed=3)])
    with pytest.raises(DataError, match="music_beats_s.*NaN/inf"):
        metrics.beat_align_score(walk(20), [0.1, bad], 60)


def test_wrong_shapes_and_names_are_reported():
    with pytest.raises(DataError, match=r"\(T, J, 3\).*found shape \(10, 17, 3\)"):
        metrics.kinetic_features(np.zeros((10, 17, 3)))
    with pytest.raises(DataError, match="wrap it in a list"):
        metrics.quality_metrics(walk(20), [walk(20)])
    with pytest.raises(DataError, match="protocol: expected one of"):
        metrics.kinetic_features(walk(20), protocol="bailandoo")
    with pytest.raises(DataError, match="variant: expected one of"):
        metrics.beat_align_score(walk(20), [0.1], 60, variant="edge")


# ---- mixed lengths and bodies -----------------------------------------------------------------
def test_mixed_lengths_are_fine():
    gen = [walk(T, seed=T) for T in (40, 75, 130)]
    gt = [walk(T, seed=100 + T) for T in (50, 60, 90, 200)]
    q = metrics.quality_metrics(gen, gt, cache=None)
    assert set(q) == {"FID_k", "FID_g", "Div_k", "Div_g"} and all(np.isfinite(list(q.values())))


def test_22_and_24_joint_bodies():
    P24 = walk(60)
    P22 = P24[:, :22]
    k22 = metrics.kinetic_features(P22)
    assert k22.shape == (66,) and metrics.kinetic_features(P24).shape == (72,)
    np.testing.assert_array_equal(k22, metrics.kinetic_features(P24)[:66])  # per joint, independent
    assert metrics.geometric_features(P22).shape == (32,)
    assert np.isfinite(metrics.pfc(P22, fps=30))
    gt22 = [walk(60, 22, seed=s) for s in range(4)]
    assert np.isfinite(metrics.quality_metrics([P22, walk(60, 22, seed=9)], gt22)["FID_k"])
    with pytest.raises(DataError, match="one joint count"):
        metrics.quality_metrics([P24, walk(60, seed=9)], gt22)
    with pytest.raises(DataError, match="one joint count"):
        metrics.quality_metrics([P24, P22], gt22)


def test_lodge_protocol_makes_joints_root_relative():
    P = walk(40, 22)
    moved = P.copy()
    moved[:, :, 0] += np.linspace(0, 3, 40)[:, None]          # whole body travels 3 m in x
    a = metrics.kinetic_features(P, protocol="lodge").reshape(22, 3)
    b = metrics.kinetic_features(moved, protocol="lodge").reshape(22, 3)
    np.testing.assert_allclose(a[1:], b[1:], rtol=1e-9)          # only the root sees the travel
    assert not np.allclose(a[0], b[0])


def test_published_protocol_resamples_30fps_sets_to_60():
    gen30 = [walk(60, seed=s) for s in range(3)]
    gt = [walk(120, seed=10 + s) for s in range(4)]
    from mrdlib.metrics.protocols import resample_joints
    gen60 = [resample_joints(P, 30, 60) for P in gen30]
    assert len(gen60[0]) == 120
    q30 = metrics.quality_metrics(gen30, [resample_joints(P, 60, 30) for P in gt], fps=30,
                                  cache=None)
    q60 = metrics.quality_metrics(gen60, [resample_joints(resample_joints(P, 60, 30), 30, 60)
                                          for P in gt], fps=60, cache=None)
    assert q30 == pytest.approx(q60, rel=1e-12)


def test_max_frames_crops_generated_sequences_only():
    gen = [walk(300, seed=s) for s in range(3)]
    gt = [walk(300, seed=10 + s) for s in range(4)]
    a = metrics.quality_metrics(gen, gt, max_frames=100, cache=None)
    b = metrics.quality_metrics([P[:100] for P in gen], gt, cache=None)
    assert a == b


# ---- cache --------------------------------------------------------------------------------------
def test_ground_truth_pool_is_featurised_once():
    cache = metrics.FeatureCache()
    gt = [walk(80, seed=s) for s in range(6)]
    metrics.quality_metrics([walk(80, seed=50), walk(80, seed=51)], gt, cache=cache)
    assert cache.misses == 2 * 8 and cache.hits == 0              # kinetic + geometric
    metrics.quality_metrics([walk(80, seed=52), walk(80, seed=53)], [P.copy() for P in gt],
                            cache=cache)
    assert cache.hits == 2 * 6 and cache.misses == 2 * 10          # pool hit, by content
    # a changed sequence, fps or protocol is a different entry
    changed = gt[0].copy()
    changed[3, 2, 0] += 1e-9
    key = metrics.FeatureCache.key
    assert key(changed, "kinetic", 60, "bailando") != key(gt[0], "kinetic", 60, "bailando")
    assert key(gt[0], "kinetic", 30, "corrected") != key(gt[0], "kinetic", 60, "corrected")


def test_cached_features_equal_fresh_ones_and_are_read_only():
    cache = metrics.FeatureCache(maxsize=3)
    seqs = [walk(50, seed=s) for s in range(5)]
    f = metrics.feature_matrix(seqs, "kinetic", cache=cache)
    np.testing.assert_array_equal(f, metrics.feature_matrix(seqs, "kinetic", cache=None))
    assert len(cache) == 3                                         # LRU bound
    v = cache.get_or_compute(seqs[4], "kinetic", 60, "bailando", lambda s: 1 / 0)
    with pytest.raises(ValueError):
        v[0] = 1.0


def test_no_warnings_on_ordinary_input():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gt = [walk(100, seed=s) for s in range(4)]
        metrics.quality_metrics(gt[:2], gt, cache=None)
        metrics.beat_align_score(gt[0], np.arange(0.1, 1.6, 0.3), 60)
        metrics.pfc(gt[0], 60)


def test_threads_give_the_same_numbers():
    gen = [walk(60, seed=s) for s in range(3)]
    gt = [walk(70, seed=10 + s) for s in range(5)]
    one = metrics.quality_metrics(gen, gt, cache=None, n_jobs=1)
    cache = metrics.FeatureCache()
    two = metrics.quality_metrics(gen, gt, cache=cache, n_jobs=2)
    assert one == two and cache.misses == 2 * 8
