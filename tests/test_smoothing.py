"""Stitching: root alignment, joint-angle smoothing, natural seams untouched, the seam measure."""
import numpy as np
import pytest

from mrdlib import rotations as rot
from mrdlib.data import aistpp
from mrdlib.errors import MrdError
from mrdlib.graph import ClipBank
from mrdlib.graph.smoothing import (
    SmoothingConfig,
    seam_roughness,
    smoothstep,
    stitch,
    velocity_change,
)


@pytest.fixture(scope="module")
def bank(real_paths):
    motions = [aistpp.load_motion(p).resample(30) for p in real_paths]
    return ClipBank.from_motions(motions, clip_len=30)


def _other(bank):
    """A clip of another take than clip 3's."""
    return int(np.flatnonzero(bank.take != bank.take[3])[2])


def _heading(aa):
    return rot.heading_angle(rot.axis_angle_to_matrix(aa))


def test_natural_seams_are_copied_untouched(bank):
    take = int(bank.take[0])
    clips = np.flatnonzero(bank.take == take)[:4]
    segs = [bank.clip_motion(i) for i in clips]
    r = stitch(segs, [True] * 4, 30, SmoothingConfig(method="offset"))
    whole = bank.takes[take].crop(int(bank.start[clips[0]]), int(bank.stop[clips[-1]]))
    np.testing.assert_array_equal(r.motion.rotations, whole.rotations)
    np.testing.assert_allclose(r.motion.root, whole.root, atol=1e-12)
    assert len(r.seams) == 0


def test_natural_clip_after_a_synthetic_seam_keeps_its_recorded_join(bank):
    a = int(np.flatnonzero(bank.take != bank.take[0])[3])   # a clip of another take, then ...
    b = int(np.flatnonzero(bank.take == bank.take[0])[1])   # ... two consecutive clips
    segs = [bank.clip_motion(a), bank.clip_motion(b), bank.clip_motion(b + 1)]
    r = stitch(segs, [True, False, True], 30, SmoothingConfig(method="offset", blend_s=0.2))
    out = r.motion
    # frames of the third clip: local joint rotations exactly as recorded ...
    np.testing.assert_allclose(out.rotations[60:, 1:], segs[2].rotations[:, 1:], atol=1e-12)
    # ... and the root moves rigidly with the second clip: its steps are the recorded ones turned
    rec = np.r_[segs[1].root[-1:], segs[2].root]
    got = out.root[59:]
    np.testing.assert_allclose(np.linalg.norm(np.diff(got, axis=0)),
                               np.linalg.norm(np.diff(rec, axis=0)), atol=1e-9)
    assert list(r.seams) == [30]


def test_root_alignment_continues_heading_and_position(bank):
    segs = [bank.clip_motion(3), bank.clip_motion(_other(bank))]
    r = stitch(segs, [True, False], 30, SmoothingConfig(method="none"))
    m = r.motion
    assert _heading(m.rotations[30, 0]) == pytest.approx(_heading(m.rotations[29, 0]), abs=1e-9)
    step = m.root[29] - m.root[28]
    np.testing.assert_allclose(m.root[30, [0, 2]], (m.root[29] + step)[[0, 2]], atol=1e-9)
    assert m.root[30, 1] == pytest.approx(segs[1].root[0, 1])                  # height kept
    np.testing.assert_allclose(m.rotations[30:, 1:], segs[1].rotations[:, 1:], atol=1e-12)


def test_offset_smoothing_starts_on_the_prediction_and_decays(bank):
    segs = [bank.clip_motion(3), bank.clip_motion(_other(bank))]
    none = stitch(segs, [True, False], 30, SmoothingConfig(method="none")).motion
    off = stitch(segs, [True, False], 30, SmoothingConfig(method="offset", blend_s=0.2)).motion
    q = rot.axis_angle_to_quaternion(off.rotations)
    pred = rot.quaternion_multiply(q[29], rot.quaternion_multiply(rot.quaternion_conjugate(q[28]),
                                                                  q[29]))
    dots = np.abs((pred * q[30]).sum(-1))
    assert dots.min() > 1 - 1e-9                                          # first frame = prediction
    np.testing.assert_allclose(off.rotations[36:], none.rotations[36:], atol=1e-12)  # 6 frames only
    np.testing.assert_array_equal(off.rotations[:30], none.rotations[:30])


def test_smoothing_reduces_seam_roughness(bank):
    rng = np.random.default_rng(0)
    path = rng.integers(0, len(bank), 30)
    succ = bank.natural_successor()
    natural = np.r_[True, succ[path[:-1]] == path[1:]]
    segs = [bank.clip_motion(i) for i in path]
    ratios = {}
    for method in ("none", "offset", "crossfade"):
        cfg = SmoothingConfig(method=method, blend_s=0.2)
        r = stitch(segs, natural, 30, cfg)
        assert len(r.motion) == 30 * 30
        ratios[method] = seam_roughness(r.motion.joints(), r.seams, cfg.blend_frames(30)).ratio_mean
    assert ratios["offset"] < 0.5 * ratios["none"]
    assert ratios["crossfade"] < 0.6 * ratios["none"]


def test_velocity_change_and_seam_report():
    p = np.zeros((20, 24, 3))
    p[:, :, 0] = np.arange(20)[:, None] * 0.01          # constant speed
    p[10:, 3, 0] += 0.2                                  # one joint jumps at frame 10
    a = velocity_change(p)
    assert a[5] == pytest.approx(0.0) and a[9] == pytest.approx(0.2) and a[10] == pytest.approx(0.2)
    p[:, :, 1] = np.random.default_rng(0).normal(0, 1e-3, (20, 24))
    rep = seam_roughness(p, [10], window=0)
    assert rep.seam_values[0] > 0.19 and rep.ratio_mean > 10


def test_smoothstep_and_config_errors():
    np.testing.assert_allclose(smoothstep(np.array([-1.0, 0.0, 0.5, 1.0, 2.0])), [0, 0, 0.5, 1, 1])
    with pytest.raises(MrdError, match="method"):
        SmoothingConfig(method="linear")
    with pytest.raises(MrdError, match="one natural flag"):
        stitch([], [], 30)


def test_smoothed_seams_are_no_rougher_than_1p5_times_inside(bank):
    rng = np.random.default_rng(1)
    path = rng.integers(0, len(bank), 40)
    succ = bank.natural_successor()
    natural = np.r_[True, succ[path[:-1]] == path[1:]]
    cfg = SmoothingConfig()
    r = stitch([bank.clip_motion(i) for i in path], natural, 30, cfg)
    rep = seam_roughness(r.motion.joints(), r.seams, cfg.blend_frames(30))
    assert len(rep.seam_values) > 30 and rep.ratio_mean <= 1.5
