"""Public entry points refuse bad arguments with a DataError naming the argument, what was
expected and what was found; the decided answers for 0 and 1 frames; invariants."""
from __future__ import annotations

import re
import warnings

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from mrdlib import metrics
from mrdlib import rotations as rot
from mrdlib.errors import DataError, MrdError, check_positive
from mrdlib.motion import MOTION_DIM, Motion, foot_contacts
from mrdlib.skeleton import forward_kinematics

FAST = settings(max_examples=15, deadline=None, derandomize=True)
RNG = np.random.default_rng(0)
AA = RNG.normal(size=(6, 24, 3)) * 0.4
ROOT = RNG.normal(size=(6, 3))


def motion(T=6):
    return Motion(AA[:T], ROOT[:T], 30)


def walk(T, J=24, seed=0):
    return np.cumsum(np.random.default_rng(seed).normal(0, 0.01, (T, J, 3)), axis=0)


def nan_at(a, index=(0, 0, 0), value=np.nan):
    a = np.array(a, dtype=np.float64)
    a[index] = value
    return a


def raises_named(call, arg, found):
    """``call()`` raises DataError whose message names ``arg`` and shows ``found`` (regexes)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        with pytest.raises(DataError) as info:
            call()
    msg = str(info.value)
    assert re.search(arg, msg), f"argument {arg!r} not named in: {msg}"
    assert re.search(found, msg), f"found value {found!r} not shown in: {msg}"
    assert "expected" in msg, msg
    return msg


def test_errors_are_value_errors_and_the_rate_check_keeps_the_value():
    assert issubclass(DataError, MrdError) and issubclass(DataError, ValueError)
    for ok in (30, 29.97, np.float32(60), np.int64(30), np.array(30.0)):
        assert check_positive("fps", ok) is ok
    for bad, found in ((True, "True"), ("30", "'30'"), (None, "None"), (0, "0"), (-1, "-1"),
                       (np.nan, "nan"), (np.inf, "inf"), (np.array([30]), "shape \\(1,\\)")):
        raises_named(lambda: check_positive("fps", bad), "fps", found)


# ---- Motion construction ----------------------------------------------------------------------
Z, R0 = np.zeros((4, 24, 3)), np.zeros((4, 3))
MOTION_BAD = {
    "fps str": (lambda: Motion(Z, R0, "30"), "Motion.fps", r"'30' \(str\)"),
    "fps None": (lambda: Motion(Z, R0, None), "Motion.fps", r"None \(NoneType\)"),
    "fps bool": (lambda: Motion(Z, R0, True), "Motion.fps", r"True \(bool\)"),
    "fps 0": (lambda: Motion(Z, R0, 0), "Motion.fps", "found 0"),
    "fps negative": (lambda: Motion(Z, R0, -30), "Motion.fps", "found -30"),
    "fps nan": (lambda: Motion(Z, R0, float("nan")), "Motion.fps", "found nan"),
    "fps inf": (lambda: Motion(Z, R0, np.inf), "Motion.fps", "found inf"),
    "fps list": (lambda: Motion(Z, R0, [30]), "Motion.fps", r"\[30\] \(list\)"),
    "rotations str": (lambda: Motion("abc", R0, 30), "Motion.rotations", r"'abc' \(str\)"),
    "rotations None": (lambda: Motion(None, R0, 30), "Motion.rotations", r"shape \(\)"),
    "rotations ragged": (lambda: Motion([[0.0], [0.0, 1.0]], R0, 30), "Motion.rotations",
                         r"\(list\)"),
    "rotations complex": (lambda: Motion(Z + 1j, R0, 30), "Motion.rotations", "complex"),
    "rotations shape": (lambda: Motion(np.zeros((4, 24, 2)), R0, 30), "Motion.rotations",
                        r"\(4, 24, 2\)"),
    "rotations nan": (lambda: Motion(nan_at(Z), R0, 30), "Motion.rotations", "1 NaN/inf"),
    "rotations inf": (lambda: Motion(nan_at(Z, value=np.inf), R0, 30), "Motion.rotations",
                      "1 NaN/inf"),
    "root shape": (lambda: Motion(Z, np.zeros((4, 2)), 30), "Motion.root", r"\(4, 2\)"),
    "root str": (lambda: Motion(Z, "root", 30), "Motion.root", r"'root' \(str\)"),
    "root nan": (lambda: Motion(Z, nan_at(R0, (1, 1)), 30), "Motion.root", "1 NaN/inf"),
    "meta list": (lambda: Motion(Z, R0, 30, ["a"]), "Motion.meta", r"\['a'\] \(list\)"),
    "meta None": (lambda: Motion(Z, R0, 30, None), "Motion.meta", r"None \(NoneType\)"),
}


@pytest.mark.parametrize("case", MOTION_BAD, ids=list(MOTION_BAD))
def test_motion_construction_refuses_bad_arguments(case):
    call, arg, found = MOTION_BAD[case]
    raises_named(call, arg, found)


# ---- Motion methods -----------------------------------------------------------------------------
METHOD_BAD = {
    "resample 0": (lambda: motion().resample(0), "resample fps", "found 0"),
    "resample negative": (lambda: motion().resample(-60), "resample fps", "found -60"),
    "resample nan": (lambda: motion().resample(float("nan")), "resample fps", "found nan"),
    "resample inf": (lambda: motion().resample(np.inf), "resample fps", "found inf"),
    "resample str": (lambda: motion().resample("60"), "resample fps", r"'60' \(str\)"),
    "resample None": (lambda: motion().resample(None), "resample fps", "None"),
    "resample 0 on empty": (lambda: motion(0).resample(0), "resample fps", "found 0"),
    "crop float": (lambda: motion().crop(1.5), "crop start", r"1\.5 \(float\)"),
    "crop str": (lambda: motion().crop("1"), "crop start", r"'1' \(str\)"),
    "crop None start": (lambda: motion().crop(None), "crop start", "None"),
    "crop bool": (lambda: motion().crop(True), "crop start", r"True \(bool\)"),
    "crop stop float": (lambda: motion().crop(0, 3.0), "crop stop", r"3\.0 \(float\)"),
    "crop empty": (lambda: motion().crop(3, 3), "crop", "found 3, 3"),
    "crop of 0 frames": (lambda: motion(0).crop(0), "crop", "found 0, 0"),
    "concatenate one Motion": (lambda: Motion.concatenate(motion()), "concatenate",
                               r"\(Motion\)"),
    "concatenate None": (lambda: Motion.concatenate(None), "concatenate", "None"),
    "concatenate array": (lambda: Motion.concatenate([motion(), np.zeros((2, 24, 3))]),
                          "concatenate", "ndarray of shape \\(2, 24, 3\\).*position 1"),
    "concatenate empty": (lambda: Motion.concatenate([]), "concatenate", "none"),
    "from_vector str": (lambda: Motion.from_vector("v"), "motion vector", r"'v' \(str\)"),
    "from_vector shape": (lambda: Motion.from_vector(np.zeros((4, 150))), "motion vector",
                          r"\(4, 150\)"),
    "from_vector nan": (lambda: Motion.from_vector(nan_at(np.zeros((4, MOTION_DIM)), (0, 2))),
                        "motion vector", "1 NaN/inf"),
    "from_vector huge 6D": (lambda: Motion.from_vector(np.full((2, MOTION_DIM), 1e300)),
                            "d6", "1e\\+300"),
    "from_vector fps": (lambda: Motion.from_vector(np.zeros((2, MOTION_DIM)), fps=0),
                        "Motion.fps", "found 0"),
    "from_vector meta": (lambda: Motion.from_vector(np.zeros((2, MOTION_DIM)), meta="m"),
                         "meta", r"'m' \(str\)"),
    "foot_contacts fps": (lambda: foot_contacts(np.zeros((3, 24, 3)), 0), "foot_contacts fps",
                          "found 0"),
    "foot_contacts shape": (lambda: foot_contacts(np.zeros((3, 24)), 30), "foot_contacts joints",
                            r"\(3, 24\)"),
    "foot_contacts nan": (lambda: foot_contacts(nan_at(np.zeros((3, 24, 3)), (1, 7, 0)), 30),
                          "foot_contacts joints", "1 NaN/inf"),
}


@pytest.mark.parametrize("case", METHOD_BAD, ids=list(METHOD_BAD))
def test_motion_methods_refuse_bad_arguments(case):
    call, arg, found = METHOD_BAD[case]
    raises_named(call, arg, found)


def test_motion_zero_and_one_frame_answers():
    empty = motion(0)
    assert empty.duration == 0 and empty.joints().shape == (0, 24, 3)
    assert empty.to_vector().shape == (0, MOTION_DIM)
    assert len(Motion.from_vector(np.zeros((0, MOTION_DIM)))) == 0
    r = empty.resample(60)                                     # 0 frames stay 0, at the new rate
    assert len(r) == 0 and r.fps == 60 and r.root is not empty.root
    assert len(empty.on_ground()) == 0 and len(empty.mirror()) == 0
    assert len(Motion.concatenate([empty, motion(2)])) == 2
    assert foot_contacts(np.zeros((0, 24, 3)), 30).shape == (0, 4)
    one = motion(1)
    for fps, n in ((7, 1), (30, 1), (60, 2), (240, 8)):        # copies of the one pose
        r = one.resample(fps)
        assert len(r) == n
        np.testing.assert_allclose(r.joints(), np.repeat(one.joints(), n, 0), atol=1e-9)
    assert one.on_ground().joints()[..., 1].min() == pytest.approx(0.0, abs=1e-12)
    np.testing.assert_array_equal(one.to_vector()[:, :4], 1.0)  # no speed: in contact
    assert len(one.crop(0)) == 1


@FAST
@given(st.integers(1, 6), st.sampled_from([15, 30, 60, 120]))
def test_resample_round_trip_and_crop_concatenate(T, fps):
    m = motion(T)
    back = m.resample(fps).resample(30)
    if fps >= 30:                                              # upsampling keeps the frames
        np.testing.assert_allclose(back.joints(), m.joints(), atol=1e-6)
    if T > 1:
        k = T // 2
        c = Motion.concatenate([m.crop(0, k), m.crop(k)])
        np.testing.assert_array_equal(c.rotations, m.rotations)


# ---- forward kinematics -----------------------------------------------------------------------
A3, R3 = np.zeros((3, 24, 3)), np.zeros((3, 3))
FK_BAD = {
    "ints": (lambda: forward_kinematics(0, 0), "rotations", r"0 \(int\)"),
    "str": (lambda: forward_kinematics("aa", R3), "rotations", r"'aa' \(str\)"),
    "None": (lambda: forward_kinematics(None, R3), "rotations", "None"),
    "joints count": (lambda: forward_kinematics(np.zeros((3, 22, 3)), R3), "rotations",
                     r"\(3, 22, 3\)"),
    "root shape": (lambda: forward_kinematics(A3, np.zeros((4, 3))), "root", r"\(4, 3\)"),
    "root str": (lambda: forward_kinematics(A3, "r"), "root", r"'r' \(str\)"),
    "nan rotations": (lambda: forward_kinematics(nan_at(A3), R3), "^rotations: expected finite",
                      "1 NaN/inf"),
    "ragged": (lambda: forward_kinematics([[0.0], [0.0, 1.0]], R3), "rotations", r"\(list\)"),
    "ragged root": (lambda: forward_kinematics(A3, [[0.0], [1.0, 2.0]]), "root", r"\(list\)"),
    "string array": (lambda: forward_kinematics(np.full((3, 24, 3), "a"), R3), "rotations",
                     "dtype <U1"),
    "string matrices": (lambda: forward_kinematics(np.full((3, 24, 3, 3), "a"), R3),
                        "^rotations: expected an array of real", "dtype <U1"),
    "nan matrices": (lambda: forward_kinematics(nan_at(np.zeros((3, 24, 3, 3)), (0, 0, 0, 0)),
                                                R3), "rotations", "1 NaN/inf"),
    "inf root": (lambda: forward_kinematics(A3, nan_at(R3, (0, 0), np.inf)), "root",
                 "1 NaN/inf"),
    "huge axis-angle": (lambda: forward_kinematics(np.full((3, 24, 3), 1e300), R3),
                        "rotations.*aa", "1e\\+300"),
    "huge matrices": (lambda: forward_kinematics(np.full((3, 24, 3, 3), 1e300), R3),
                      "rotation entries", "1e\\+300"),
    "torch with numpy root": (lambda: forward_kinematics(torch.zeros(3, 24, 3), R3), "root",
                              "ndarray of shape \\(3, 3\\)"),
    "numpy with torch root": (lambda: forward_kinematics(A3, torch.zeros(3, 3)), "root",
                              "Tensor of shape \\(3, 3\\)"),
    "torch bad shape": (lambda: forward_kinematics(torch.zeros(3, 24, 2), torch.zeros(3, 3)),
                        "rotations", r"\(3, 24, 2\)"),
    "skeleton": (lambda: forward_kinematics(A3, R3, "smpl"), "skeleton", r"'smpl' \(str\)"),
}


@pytest.mark.parametrize("case", FK_BAD, ids=list(FK_BAD))
def test_forward_kinematics_refuses_bad_arguments(case):
    call, arg, found = FK_BAD[case]
    raises_named(call, arg, found)


def test_forward_kinematics_zero_frames_and_lists():
    assert forward_kinematics(np.zeros((0, 24, 3)), np.zeros((0, 3))).shape == (0, 24, 3)
    assert forward_kinematics(np.zeros((2, 0, 24, 3)), np.zeros((2, 0, 3))).shape == (2, 0, 24, 3)
    t = forward_kinematics(torch.zeros(0, 24, 3), torch.zeros(0, 3))
    assert isinstance(t, torch.Tensor) and t.shape == (0, 24, 3)
    np.testing.assert_array_equal(forward_kinematics(AA.tolist(), ROOT.tolist()),
                                  forward_kinematics(AA, ROOT))   # lists are converted


@FAST
@given(arrays(np.float64, (2, 3, 24, 3), elements=st.floats(-3, 3)),
       arrays(np.float64, (2, 3, 3), elements=st.floats(-2, 2)))
def test_forward_kinematics_batched_equals_single(aa, root):
    batched = forward_kinematics(aa, root)
    for b in range(2):
        np.testing.assert_array_equal(batched[b], forward_kinematics(aa[b], root[b]))


# ---- rotations ----------------------------------------------------------------------------------
Q = np.array([[1.0, 0.0, 0.0, 0.0]] * 5)
ROT_BAD = {
    "aa shape (5, 2)": (lambda: rot.axis_angle_to_matrix(np.zeros((5, 2))),
                        "axis_angle_to_matrix: aa", r"\(5, 2\)"),
    "aa scalar": (lambda: rot.axis_angle_to_matrix(0.5), "aa", r"shape \(\)"),
    "aa str": (lambda: rot.axis_angle_to_matrix("abc"), "aa", r"'abc' \(str\)"),
    "aa ragged": (lambda: rot.axis_angle_to_matrix([[0.1], [0.1, 0.2]]), "aa", r"\(list\)"),
    "aa None": (lambda: rot.axis_angle_to_quaternion(None), "aa", r"None \(NoneType\)"),
    "aa bool": (lambda: rot.axis_angle_to_6d(np.ones(3, bool)), "aa", "dtype bool"),
    "aa nan": (lambda: rot.axis_angle_to_matrix([[0.1, np.nan, 0.2]]), "aa", "1 NaN/inf"),
    "aa 1e300": (lambda: rot.axis_angle_to_matrix(np.full((5, 3), 1e300)), "aa: .*finite norm",
                 "1e\\+300"),
    "aa 1e300 to quaternion": (lambda: rot.axis_angle_to_quaternion(np.full(3, 1e300)),
                               "aa: .*finite norm", "1e\\+300"),
    "aa 1e300 to 6d": (lambda: rot.axis_angle_to_6d(np.full(3, 1e300)), "aa: .*finite norm",
                       "1e\\+300"),
    "R shape": (lambda: rot.matrix_to_quaternion(np.zeros((5, 3))), "matrix_to_quaternion: R",
                r"\(5, 3\)"),
    "R inf": (lambda: rot.matrix_to_axis_angle(nan_at(np.eye(3), (0, 0), np.inf)), "R",
              "1 NaN/inf"),
    "R 1e308": (lambda: rot.matrix_to_quaternion(np.full((3, 3), 1e308)), "R: .*result is finite",
                "1e\\+308"),
    "R 1e308 to aa": (lambda: rot.matrix_to_axis_angle(np.full((3, 3), 1e308)),
                      "matrix_to_axis_angle: R: .*result is finite", "1e\\+308"),
    "R to 6d shape": (lambda: rot.matrix_to_6d(np.zeros((3, 4))), "matrix_to_6d: R",
                      r"\(3, 4\)"),
    "R heading nan": (lambda: rot.heading_angle(nan_at(np.eye(3), (1, 2))), "heading_angle: R",
                      "1 NaN/inf"),
    "q shape": (lambda: rot.quaternion_to_matrix(np.zeros((5, 3))), "quaternion_to_matrix: q",
                r"\(5, 3\)"),
    "q to aa shape": (lambda: rot.quaternion_to_axis_angle(np.zeros((2, 3))),
                      "quaternion_to_axis_angle: q", r"\(2, 3\)"),
    "q zero": (lambda: rot.quaternion_to_matrix(np.zeros(4)), "q", "norms from 0 to 0"),
    "q zero to aa": (lambda: rot.quaternion_to_axis_angle(np.zeros((2, 4))), "q", "norms from 0"),
    "q 1e300": (lambda: rot.quaternion_to_matrix(np.full(4, 1e300)), "q", "inf"),
    "q conjugate nan": (lambda: rot.quaternion_conjugate(nan_at(Q, (0, 0))), "q", "1 NaN/inf"),
    "multiply a str": (lambda: rot.quaternion_multiply(["w", "x", "y", "z"], Q), "a",
                       r"\['w', 'x', 'y', 'z'\] \(list\)"),
    "multiply b nan": (lambda: rot.quaternion_multiply(Q, nan_at(Q, (2, 1))), "b", "1 NaN/inf"),
    "multiply shape": (lambda: rot.quaternion_multiply(Q, np.zeros((5, 3))), "b", r"\(5, 3\)"),
    "multiply broadcast": (lambda: rot.quaternion_multiply(Q, Q[:3]), "a",
                           r"a \(5, 4\), b \(3, 4\)"),
    "multiply overflow": (lambda: rot.quaternion_multiply(np.full(4, 1e200), np.full(4, 1e200)),
                          "a", "1e\\+200"),
    "6d shape": (lambda: rot.rotation_6d_to_matrix(np.zeros((5, 5))), "d6", r"\(5, 5\)"),
    "6d nan": (lambda: rot.rotation_6d_to_axis_angle(nan_at(np.ones((2, 6)), (1, 4))), "d6",
               "1 NaN/inf"),
    "6d 1e300": (lambda: rot.rotation_6d_to_matrix(np.full(6, 1e300)), "d6", "inf"),
    "6d 1e300 to aa": (lambda: rot.rotation_6d_to_axis_angle(np.full(6, 1e300)), "d6", "inf"),
    "slerp t str": (lambda: rot.slerp(Q, Q, "half"), "t", r"'half' \(str\)"),
    "slerp t nan": (lambda: rot.slerp(Q, Q, np.nan), "t", "1 NaN/inf"),
    "slerp q0 nan": (lambda: rot.slerp(nan_at(Q, (0, 0)), Q, 0.5), "q0", "1 NaN/inf"),
    "slerp q0 zero": (lambda: rot.slerp(np.zeros(4), Q, 0.5), "q0: .*non-zero", "norms from 0"),
    "slerp q1 zero": (lambda: rot.slerp(Q, np.zeros(4), 0.5), "q1: .*non-zero", "norms from 0"),
    "slerp weights cancel": (lambda: rot.slerp(2 * Q, Q, 2.0), "slerp: q0: .*result is finite",
                             "NaN/inf in the result"),
    "slerp q1 shape": (lambda: rot.slerp(Q, np.zeros(3), 0.5), "q1", r"\(3,\)"),
    "slerp broadcast": (lambda: rot.slerp(Q, Q, np.zeros(3)), "slerp",
                        r"q0 \(5, 4\), q1 \(5, 4\), t \(3, 1\)"),
    "yaw str": (lambda: rot.yaw_matrix("north"), "angle", r"'north' \(str\)"),
    "yaw inf": (lambda: rot.yaw_matrix(np.inf), "angle", "1 NaN/inf"),
    "torch shape": (lambda: rot.axis_angle_to_matrix(torch.zeros(5, 2)), "aa", r"\(5, 2\)"),
    "torch 6d shape": (lambda: rot.rotation_6d_to_matrix(torch.zeros(2, 24, 5)), "d6",
                       r"\(2, 24, 5\)"),
}


@pytest.mark.parametrize("case", ROT_BAD, ids=list(ROT_BAD))
def test_rotations_refuse_bad_arguments(case):
    call, arg, found = ROT_BAD[case]
    raises_named(call, arg, found)


def test_rotations_empty_batches_and_lists():
    assert rot.axis_angle_to_matrix(np.zeros((0, 3))).shape == (0, 3, 3)
    assert rot.matrix_to_axis_angle(np.zeros((0, 3, 3))).shape == (0, 3)
    assert rot.quaternion_to_matrix(np.zeros((0, 4))).shape == (0, 3, 3)
    assert rot.rotation_6d_to_matrix(np.zeros((0, 6))).shape == (0, 3, 3)
    np.testing.assert_array_equal(rot.axis_angle_to_matrix([0.1, 0.2, 0.3]),
                                  rot.axis_angle_to_matrix(np.array([0.1, 0.2, 0.3])))
    # an all-zero 6D row stays the zero matrix it always gave (not a rotation, but finite)
    assert np.all(rot.rotation_6d_to_matrix(np.zeros(6)) == 0)


@FAST
@given(arrays(np.float64, (4, 3), elements=st.floats(-3, 3)))
def test_rotation_round_trips_and_torch_agree(aa):
    R = rot.axis_angle_to_matrix(aa)
    np.testing.assert_allclose(rot.axis_angle_to_matrix(rot.matrix_to_axis_angle(R)), R,
                               atol=1e-9)
    np.testing.assert_allclose(rot.rotation_6d_to_matrix(rot.axis_angle_to_6d(aa)), R, atol=1e-7)
    np.testing.assert_allclose(rot.quaternion_to_matrix(rot.axis_angle_to_quaternion(aa)), R,
                               atol=1e-9)
    np.testing.assert_allclose(rot.axis_angle_to_matrix(torch.tensor(aa)).numpy(), R, atol=1e-12)


# ---- BAS ----------------------------------------------------------------------------------------
P60 = walk(120)
BEATS = [0.2, 0.7, 1.2]
BAS_BAD = {
    "fps 0": (lambda: metrics.beat_align_score(P60, BEATS, fps=0), "beat_align_score fps",
              "found 0"),
    "fps negative": (lambda: metrics.beat_align_score(P60, BEATS, -60), "fps", "found -60"),
    "fps nan": (lambda: metrics.beat_align_score(P60, BEATS, np.nan), "fps", "found nan"),
    "fps inf": (lambda: metrics.beat_align_score(P60, BEATS, np.inf), "fps", "found inf"),
    "fps str": (lambda: metrics.beat_align_score(P60, BEATS, "60"), "fps", r"'60' \(str\)"),
    "fps None": (lambda: metrics.beat_align_score(P60, BEATS, None), "fps", "None"),
    "fps 0 fact": (lambda: metrics.beat_align_score(P60, BEATS, 0, "fact"), "fps", "found 0"),
    "fps 0 lodge": (lambda: metrics.beat_align_score(P60, BEATS, 0, "lodge"), "fps", "found 0"),
    "beats str": (lambda: metrics.beat_align_score(P60, "0.5", 60), "music_beats_s",
                  r"'0.5' \(str\)"),
    "beats None": (lambda: metrics.beat_align_score(P60, None, 60), "music_beats_s", "None"),
    "beats inf": (lambda: metrics.beat_align_score(P60, [0.2, np.inf], 60), "music_beats_s",
                  "NaN/inf"),
    "0 frames": (lambda: metrics.beat_align_score(np.zeros((0, 24, 3)), BEATS, 60), "joints",
                 "found 0"),
    "joints shape": (lambda: metrics.beat_align_score(np.zeros((10, 24)), BEATS, 60), "joints",
                     r"\(10, 24\)"),
    "motion_beats fps": (lambda: metrics.motion_beats(P60, 0), "motion_beats fps", "found 0"),
    "joint_speed fps": (lambda: metrics.joint_speed(P60, -1), "joint_speed fps", "found -1"),
    "joint_speed smoothing": (lambda: metrics.joint_speed(P60, 60, None), "smoothing_s", "None"),
    "joint_speed negative smoothing": (lambda: metrics.joint_speed(P60, 60, -0.1),
                                       "smoothing_s", "found -0.1"),
    "mean fps": (lambda: metrics.mean_beat_align_score([P60], [BEATS], 0),
                 "mean_beat_align_score fps", "found 0"),
    "mean one array": (lambda: metrics.mean_beat_align_score(P60, [BEATS], 60), "sequences",
                       r"\(120, 24, 3\)"),
    "mean empty": (lambda: metrics.mean_beat_align_score([], [], 60), "sequences", "none"),
    "mean count": (lambda: metrics.mean_beat_align_score([P60], [BEATS, BEATS], 60),
                   "music_beats", "found 2"),
    "mean names the sequence": (lambda: metrics.mean_beat_align_score(
        [P60, nan_at(P60)], [BEATS, BEATS], 60), "sequence 1: joints", "1 NaN/inf"),
    "mean variant": (lambda: metrics.mean_beat_align_score([P60], [BEATS], 60, "edge"),
                     "^variant: expected", "'edge'"),
}


@pytest.mark.parametrize("case", BAS_BAD, ids=list(BAS_BAD))
def test_beat_align_scores_refuse_bad_arguments(case):
    call, arg, found = BAS_BAD[case]
    raises_named(call, arg, found)


def test_bas_alignment_helper_and_short_sequences():
    from mrdlib.metrics.beats import alignment
    raises_named(lambda: alignment(np.zeros(0), np.ones(2), 0.05), "alignment", "0 and 2 beats")
    raises_named(lambda: alignment(np.ones(1), np.ones(2), 0), "sigma_s", "found 0")
    for T in (1, 2, 3):                                  # no speed minimum: the decided 0.0
        for variant in metrics.BAS_VARIANTS:
            with pytest.warns(metrics.MetricWarning, match="no motion beats"):
                assert metrics.beat_align_score(walk(T), [0.0], 60, variant) == 0.0
    assert metrics.joint_speed(walk(1), 60).shape == (0,)


@FAST
@given(st.sampled_from(sorted(metrics.BAS_VARIANTS)), st.integers(0, 5))
def test_bas_is_frame_rate_consistent_and_list_invariant(variant, seed):
    P = walk(90, seed=seed)
    beats = np.arange(0.1, 1.4, 0.37)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", metrics.MetricWarning)
        a = metrics.beat_align_score(P, beats, 60, variant)
        assert a == metrics.beat_align_score(P, list(beats), np.float32(60), variant)
        assert metrics.mean_beat_align_score([P, P], [beats, beats], 60, variant) == a


# ---- PFC and foot skating -----------------------------------------------------------------------
PFC_BAD = {
    "fps 0": (lambda: metrics.pfc(P60, fps=0), "pfc fps", "found 0"),
    "fps negative": (lambda: metrics.pfc(P60, fps=-30), "pfc fps", "found -30"),
    "fps nan": (lambda: metrics.pfc(P60, fps=np.nan), "pfc fps", "found nan"),
    "fps str": (lambda: metrics.pfc(P60, fps="30"), "pfc fps", r"'30' \(str\)"),
    "0 frames": (lambda: metrics.pfc(np.zeros((0, 24, 3))), "joints", "found 0"),
    "1 frame": (lambda: metrics.pfc(walk(1)), "joints at 30 fps", "at least 3 frames, found 1"),
    "2 frames at 60 fps": (lambda: metrics.pfc(walk(4), fps=60), "joints at 30 fps", "found 2"),
    "shape": (lambda: metrics.pfc(np.zeros((10, 24, 2))), "joints", r"\(10, 24, 2\)"),
    "nan": (lambda: metrics.pfc(nan_at(P60)), "joints", "1 NaN/inf"),
    "skating fps": (lambda: metrics.foot_skating_ratio(P60, fps=0), "foot_skating_ratio fps",
                    "found 0"),
    "skating floor str": (lambda: metrics.foot_skating_ratio(P60, floor="0"), "floor", "'0'"),
    "skating floor nan": (lambda: metrics.foot_skating_ratio(P60, floor=np.nan), "floor", "nan"),
    "skating 1 frame": (lambda: metrics.foot_skating_ratio(walk(1)), "joints", "found 1"),
}


@pytest.mark.parametrize("case", PFC_BAD, ids=list(PFC_BAD))
def test_pfc_and_skating_refuse_bad_arguments(case):
    call, arg, found = PFC_BAD[case]
    raises_named(call, arg, found)


def test_pfc_three_frames_is_the_minimum():
    assert metrics.pfc(walk(3)) >= 0
    assert metrics.foot_skating_ratio(walk(2), floor=np.float32(0.0)) in (0.0, 0.5, 1.0)


# ---- kinetic and geometric features -------------------------------------------------------------
FEATURES = {"kinetic": metrics.kinetic_features, "geometric": metrics.geometric_features}
FEATURE_BAD = {
    "fps 0": (dict(fps=0), "fps", "found 0"),
    "fps negative": (dict(fps=-60), "fps", "found -60"),
    "fps nan": (dict(fps=np.nan), "fps", "found nan"),
    "fps inf": (dict(fps=np.inf), "fps", "found inf"),
    "fps str": (dict(fps="60"), "fps", r"'60' \(str\)"),
    "fps None": (dict(fps=None), "fps", "None"),
    "fps 0 corrected": (dict(fps=0, protocol="corrected"), "fps", "found 0"),
    "0 frames": (dict(joints=np.zeros((0, 24, 3))), "joints", "at least 2 frames, found 0"),
    "1 frame": (dict(joints=walk(1)), "joints", "at least 2 frames, found 1"),
    "shape": (dict(joints=np.zeros((10, 24, 2))), "joints", r"\(10, 24, 2\)"),
    "nan": (dict(joints=nan_at(walk(10))), "joints", "1 NaN/inf"),
    "protocol": (dict(protocol="bailandoo"), "protocol", "'bailandoo'"),
}


@pytest.mark.parametrize("kind", FEATURES)
@pytest.mark.parametrize("case", FEATURE_BAD, ids=list(FEATURE_BAD))
def test_kinetic_and_geometric_features_refuse_bad_arguments(kind, case):
    kw, arg, found = FEATURE_BAD[case]
    kw = dict(kw)
    joints = kw.pop("joints", walk(10))
    raises_named(lambda: FEATURES[kind](joints, **kw), arg, found)
    if arg == "fps":
        assert f"{kind}_features fps" in raises_named(lambda: FEATURES[kind](joints, **kw),
                                                      arg, found)


def test_two_frames_are_enough_for_features():
    k = metrics.kinetic_features(walk(2)).reshape(24, 3)
    assert np.all(k[:, 2] == 0) and np.isfinite(k).all()       # no acceleration: EE is 0
    assert metrics.geometric_features(walk(2)).shape == (32,)


def test_quality_metrics_and_feature_inputs_name_what_was_found():
    from mrdlib import metrics
    from mrdlib.errors import DataError
    joints = [np.zeros((40, 24, 3)) + np.arange(40)[:, None, None] * 0.01 for _ in range(3)]
    with pytest.raises(DataError, match="fps"):
        metrics.quality_metrics(joints, joints, fps=0)
    with pytest.raises(DataError, match="expected joint positions .* found"):
        metrics.kinetic_features("joints")
