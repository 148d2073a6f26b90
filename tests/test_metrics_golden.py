"""Golden values of mrdlib.metrics computed by hand on toy inputs, and the protocol's quirks."""
from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mrdlib import metrics
from mrdlib.data import aistpp
from mrdlib.skeleton import HUMERUS_LENGTH, SMPL24


def rigid(xs, J=24):
    """All joints at one point moving along x: positions (T, J, 3) with x = xs."""
    P = np.zeros((len(xs), J, 3))
    P[..., 0] = np.asarray(xs, float)[:, None]
    return P


def standing(T=10, J=24):
    """The SMPL rest pose, standing still, pelvis at 1 m."""
    P = np.repeat(SMPL24.rest_joints()[None, :J], T, axis=0)
    P[..., 1] += 1.0
    return P


# ---- kinetic ------------------------------------------------------------------------------------
def test_kinetic_golden_three_frames():
    # x = 0, 1, 3 (m): d1 = 1, d2 = 2; both frames' windows hold {1, 2}: v = 3 / (2 dt) = 90 m/s.
    # KE_h = (90^2 + 90^2) / 2 = 8100; KE_v = 0.
    # EE: only a_1 exists: v2 = 2 / dt = 120, v1 = P1 - P0 / dt = 1 (bug),
    #     a = (120 - 1) / dt = 7140; both frames average {a_1}: EE = (7140 + 7140) / 2 = 7140.
    #     Corrected: v1 = 60, a = 3600.
    f = metrics.kinetic_features(rigid([0, 1, 3])).reshape(24, 3)
    np.testing.assert_allclose(f, np.tile([8100.0, 0.0, 7140.0], (24, 1)), rtol=1e-12)
    c = metrics.kinetic_features(rigid([0, 1, 3]), fps=60, protocol="corrected").reshape(24, 3)
    np.testing.assert_allclose(c[:, 2], 3600.0, rtol=1e-12)


def test_kinetic_vertical_and_layout_joint_major():
    P = np.zeros((4, 24, 3))
    P[:, 5, 1] = np.arange(4) * 0.1                       # joint 5 rises 0.1 m per frame: 6 m/s
    f = metrics.kinetic_features(P)
    assert f[3 * 5 + 1] == pytest.approx(36.0)            # KE_v of joint 5
    assert f[3 * 5 + 0] == pytest.approx(0.0)
    assert np.all(np.delete(f.reshape(24, 3)[:, :2], 5, axis=0) == 0)


def test_energy_expenditure_quirk_is_3540_times_distance_from_start_root(real_paths):
    # A motionless pose: a_k = (0 - (P - P / dt)) / dt = (1/dt^2 - 1/dt) P = 3540 P at dt = 1/60.
    P = aistpp.load_motion(real_paths[0]).joints()[:1].repeat(30, axis=0)
    dist = np.linalg.norm(P[0] - P[0, 0], axis=-1)
    ee = metrics.kinetic_features(P).reshape(24, 3)[:, 2]
    np.testing.assert_allclose(ee, 3540.0 * dist, rtol=1e-9)
    assert metrics.kinetic_features(P, protocol="corrected").max() == 0.0


def test_energy_expenditure_tracks_distance_on_real_dance(real_paths):
    P = aistpp.load_motion(real_paths[-1]).joints()
    ee = metrics.kinetic_features(P).reshape(24, 3)[:, 2]
    mean_dist = np.linalg.norm(P - P[0:1, 0:1], axis=-1).mean(axis=0)
    far = mean_dist > 0.3
    ratio = ee[far] / mean_dist[far]
    assert np.all((ratio > 3300) & (ratio < 3800)), ratio


def test_zero_start_makes_features_translation_invariant_but_ee_depends_on_origin():
    rng = np.random.default_rng(0)
    P = np.cumsum(rng.normal(0, 0.01, (40, 24, 3)), axis=0)
    shift = np.array([3.0, -1.0, 2.0])
    np.testing.assert_allclose(metrics.kinetic_features(P + shift), metrics.kinetic_features(P),
                               rtol=1e-9, atol=1e-9)
    # without zero start the bugged EE would move: check the raw formula really depends on it
    from mrdlib.metrics.kinetic import energy_expenditure
    assert not np.allclose(energy_expenditure(P + shift, 1 / 60), energy_expenditure(P, 1 / 60))


@settings(max_examples=15, deadline=None)
@given(st.integers(2, 30), st.floats(-5, 5), st.floats(-5, 5), st.floats(-5, 5), st.integers(0, 99))
def test_features_translation_invariant_property(T, dx, dy, dz, seed):
    P = np.cumsum(np.random.default_rng(seed).normal(0, 0.02, (T, 24, 3)), axis=0)
    Q = P + np.array([dx, dy, dz])
    np.testing.assert_allclose(metrics.kinetic_features(Q), metrics.kinetic_features(P),
                               rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(metrics.geometric_features(Q), metrics.geometric_features(P),
                               atol=1 / (T - 1) + 1e-12)   # a boundary frame may flip at most


# ---- geometric ----------------------------------------------------------------------------------
FAST = [12, 13, 21, 22, 31]           # 0-based indices of fast(...) tests
MOVES = [0, 1, 4, 5, 9, 10, 11]


def test_geometric_standing_still_by_hand():
    g = metrics.geometric_features(standing())
    assert g.shape == (32,)
    assert np.all(g[FAST + MOVES] == 0)                  # nothing moves
    assert g[6] == g[7] == 0                             # straight elbows: 180 deg, not in (0, 110)
    assert g[19] == g[20] == 0                           # straight knees
    assert g[28] == 0                                    # upright: neck-root is ~0 deg from y
    assert g[16] == g[17] == 0                           # ankles near the lowest joint (toes)
    assert g[23] == g[24] == 1                           # T-pose: upper arm 90 deg from neck->root
    assert g[25] == g[26] == 0                           # thigh parallel to neck->root: ~0 deg


def test_geometric_lying_pose_and_raised_foot_fire():
    P = standing() - standing()[:, :1]                    # pelvis at the origin
    lying = P[..., [0, 2, 1]] * np.array([1.0, -1.0, 1.0])    # rotate 90 deg: spine along z
    assert metrics.geometric_features(lying)[28] == 1     # feature 29: body horizontal
    raised = standing()
    raised[:, 8, 1] += 2 * 1.2 * HUMERUS_LENGTH           # right ankle 0.6 m higher
    g = metrics.geometric_features(raised)
    assert g[16] == 1 and g[17] == 0                      # features 17 (rankle) and 18 (lankle)
    kick = standing()
    kick[:, 5] = kick[:, 2] + np.array([0.0, 0.0, 0.4])   # right knee straight ahead of the hip
    g = metrics.geometric_features(kick)
    assert g[25] == 1 and g[26] == 0                      # feature 26: thigh 90 deg from the spine


def test_geometric_fast_threshold_uses_1_over_120():
    # threshold 2.3 hl = 0.5907 m/s; with dt = 1/120: 0.005 m/frame -> 0.60 (fires), 0.0045 -> 0.54
    for step, fires in ((0.005, 1.0), (0.0045, 0.0)):
        P = standing(5)
        P[..., 0] += step * np.arange(5)[:, None]
        assert metrics.geometric_features(P)[31] == fires
    P = standing(5)
    P[..., 0] += 0.0045 * np.arange(5)[:, None]           # 0.27 m/s at the real 1/60
    assert metrics.geometric_features(P, fps=60, protocol="corrected")[31] == 0.0
    assert metrics.geometric_features(P, fps=240, protocol="corrected")[31] == 1.0  # 1.08 m/s


def test_features_5_and_6_are_identical_by_definition(real_paths):
    g = metrics.geometric_tests(aistpp.load_motion(real_paths[-1]).joints())
    assert np.array_equal(g[:, 4], g[:, 5])


# ---- FID and diversity --------------------------------------------------------------------------
def test_fid_golden_shift_and_scale():
    rng = np.random.default_rng(1)
    A = rng.normal(size=(50, 4))
    c = np.array([1.0, 2.0, 0.0, -2.0])
    assert metrics.fid(A, A) == pytest.approx(0.0, abs=1e-8)
    assert metrics.fid(A + c, A) == pytest.approx(9.0, rel=1e-8)           # |c|^2
    tr = np.trace(np.cov(A, rowvar=False))
    assert metrics.fid(3 * A - 2 * A.mean(0), A) == pytest.approx((1 - 3) ** 2 * tr, rel=1e-8)


def test_fid_of_a_feature_set_with_itself_is_zero_despite_singular_covariance(real_paths):
    J = [aistpp.load_motion(p).joints() for p in real_paths]
    pool = [P[s:s + 240] for P in J for s in range(0, len(P) - 239, 120)]
    q = metrics.quality_metrics(pool, pool)
    # normalised features have unit variance: tr S1 + tr S2 ~ 2 D; ~0 means 1e-6 of that scale
    assert abs(q["FID_k"]) < 1e-6 * 2 * 72 and abs(q["FID_g"]) < 1e-6 * 2 * 32
    assert q["Div_k"] > 1 and q["Div_g"] > 1


def test_diversity_golden():
    assert metrics.diversity([[0, 0], [3, 4], [0, 4]]) == pytest.approx((5 + 3 + 4) / 3)


def test_normalisation_uses_the_ground_truth_pool():
    gt = np.array([[0.0, 10.0], [2.0, 10.0], [4.0, 10.0]])   # mean (2, 10), std (1.633, 0)
    out = metrics.normalise([[2.0, 10.0], [4.0 + 1.0, 10.0]], gt)
    assert out[0].tolist() == [0.0, 0.0]
    assert out[1, 0] == pytest.approx(3.0 / np.sqrt(8 / 3))
    assert metrics.normalise([[0.0, 11.0]], gt)[0, 1] == pytest.approx(1e10)  # std 0 -> / 1e-10


# ---- BAS ----------------------------------------------------------------------------------------
def bouncing(T=600, period=40, fps=60):
    """A rigid body whose speed dips every ``period`` frames (motion beats)."""
    t = np.arange(T)
    x = np.cumsum(0.02 + 0.02 * np.cos(2 * np.pi * t / period))
    return rigid(x)


def test_bas_is_one_on_motion_beats_and_exp_minus_half_one_sigma_away():
    P = bouncing()
    beats = metrics.motion_beats(P, fps=60)
    assert len(beats) > 10
    assert metrics.beat_align_score(P, beats, fps=60) == pytest.approx(1.0)
    shifted = beats[1:-1] + 0.05                          # 0.05 s = one sigma away
    assert metrics.beat_align_score(P, shifted, fps=60) == pytest.approx(np.exp(-0.5), rel=1e-9)


def test_bas_variants_differ_in_direction_and_width():
    P = bouncing()
    beats = metrics.motion_beats(P, fps=60)
    one = beats[3:4]                                      # a single music beat on a motion beat
    assert metrics.beat_align_score(P, one, 60, variant="bailando") == pytest.approx(1.0)
    assert metrics.beat_align_score(P, one, 60, variant="fact") < 0.2  # most motion beats unmatched
    off = beats[2:-2] + 0.05
    assert metrics.beat_align_score(P, off, 60, variant="lodge") == pytest.approx(np.exp(-0.125))


def test_bas_drops_music_beats_after_the_motion():
    P = bouncing(T=300)
    beats = metrics.motion_beats(P, fps=60)
    late = np.concatenate([beats, [10.0, 20.0]])          # the motion lasts 5 s
    assert metrics.beat_align_score(P, late, 60) == pytest.approx(1.0)


# ---- PFC and foot skating -----------------------------------------------------------------------
def test_pfc_golden_accelerating_slide():
    # x_t = 0.001 t^2: constant acceleration (a = 1 after normalising); feet move 0.001 (2t + 1)
    # per frame for t = 1, 2: PFC = 1e4 * mean(0.003^2, 0.005^2) = 1e4 * 17e-6 = 0.17.
    P = rigid(0.001 * np.arange(4) ** 2)
    assert metrics.pfc(P, fps=30) == pytest.approx(0.17, rel=1e-9)


def test_pfc_static_pose_and_planted_feet_are_zero():
    assert metrics.pfc(standing(20), fps=30) == 0.0
    P = standing(20)
    P[:, [0, 3, 6, 9, 12, 15], 1] += 0.05 * np.sin(np.arange(20))[:, None]  # bob, feet planted
    assert metrics.pfc(P, fps=30) == 0.0


def test_foot_skating_ratio_golden():
    P = standing(30)
    P[..., 0] += np.arange(30)[:, None] / 30.0            # whole body slides at 1 m/s on the floor
    assert metrics.foot_skating_ratio(P, fps=30) == 1.0
    P[:, [10, 11], 1] += 0.2                              # toes lifted 20 cm: no contact
    assert metrics.foot_skating_ratio(P, fps=30) == 0.0
    assert metrics.foot_skating_ratio(standing(30), fps=30) == 0.0


# ---- the table ----------------------------------------------------------------------------------
def test_evaluate_table_markdown_and_json(real_paths):
    J = [aistpp.load_motion(p).joints() for p in real_paths]
    pool = [P[s:s + 240] for P in J for s in range(0, len(P) - 239, 120)]
    rng = np.random.default_rng(0)
    rows = {"Ground Truth": pool[::2],
            "noise": [P + rng.normal(0, 0.05, P.shape) for P in pool[::2]]}
    beats = [np.arange(0.3, 4, 0.6)] * len(rows["Ground Truth"])
    table = metrics.evaluate(rows, pool, music_beats=beats, fps=60)
    md = table.to_markdown()
    assert md.splitlines()[0] == "| method | FID_k | FID_g | Div_k | Div_g | BAS | PFC |"
    assert "| Ground Truth |" in md and "| noise |" in md and "comparable" in md
    d = json.loads(table.to_json())
    assert list(d["rows"]) == ["Ground Truth", "noise"] and d["comparable"] is True
    assert d["rows"]["noise"]["FID_k"] > d["rows"]["Ground Truth"]["FID_k"]
    assert d["rows"]["noise"]["PFC"] > d["rows"]["Ground Truth"]["PFC"]
    assert metrics.EvaluationTable.from_dict(d).to_markdown() == md
    no_beats = metrics.evaluate(rows, pool, fps=60)
    assert no_beats.value("noise", "BAS") is None and "| - |" in no_beats.to_markdown()


def test_corrected_protocol_is_labelled_not_comparable():
    assert "NOT comparable" in metrics.get_protocol("corrected").label
    assert metrics.get_protocol("bailando").comparable
    rng = np.random.default_rng(0)
    seqs = [np.cumsum(rng.normal(0, 0.01, (50, 24, 3)), axis=0) for _ in range(4)]
    t = metrics.evaluate({"a": seqs}, seqs, protocol="corrected")
    assert "NOT comparable" in t.to_markdown() and json.loads(t.to_json())["comparable"] is False


def test_published_tables_hold_the_papers_numbers():
    a = metrics.PUBLISHED_AISTPP
    assert a.value("Ground Truth (published)", "BAS") == 0.2374
    assert a.value("Ground Truth (recomputed)", "BAS") == 0.2247
    assert a.value("MotionRAG-Diff stage 2", "FID_k") == 26.23
    assert metrics.PUBLISHED_FINEDANCE.value("MotionRAG-Diff stage 1", "Div_k") == 10.67
    assert "Source:" in a.to_markdown()


def test_music_beats_of_a_metronome():
    from mrdlib.audio import click_track
    sr = 22050
    beats = metrics.music_beats(click_track(120, 8.0, sr, first_beat_s=0.25), sr)
    assert len(beats) >= 10
    np.testing.assert_allclose(np.diff(beats), 0.5, atol=0.04)            # 120 bpm
    assert np.all(np.abs(beats % 0.5 - 0.25) < 0.05)                       # on the clicks
