import json
import os

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.spatial.transform import Rotation

from mrdlib.data import aistpp
from mrdlib.errors import DataError
from mrdlib.skeleton import SMPL24, forward_kinematics

REF = os.path.join(os.path.dirname(__file__), "..", "..", "shared", "reference",
                   "smpl24_skeleton.json")

poses = arrays(np.float64, (3, 24, 3), elements=st.floats(-2.5, 2.5, allow_nan=False))


def independent_fk(aa, root):
    """FK with scipy Rotation objects, joint by joint, frame by frame (the reference)."""
    out = np.zeros(aa.shape[:-1] + (3,))
    for t in range(len(aa)):
        world = [None] * 24
        for j, p in enumerate(SMPL24.parents):
            local = Rotation.from_rotvec(aa[t, j])
            if p < 0:
                world[j] = local
                out[t, j] = root[t]
            else:
                out[t, j] = world[p].apply(np.array(SMPL24.offsets[j])) + out[t, p]
                world[j] = world[p] * local
    return out


def test_numbers_match_reference_file():
    if not os.path.exists(REF):
        pytest.skip("shared reference not present")
    ref = json.load(open(REF))
    assert list(SMPL24.names) == ref["names"]
    assert list(SMPL24.parents) == ref["parents"]
    np.testing.assert_allclose(SMPL24.offsets, ref["offsets_m"], atol=0)


def test_fk_matches_independent_implementation_on_real_aistpp(real_paths):
    for path in real_paths:
        m = aistpp.load_motion(path)
        sl = slice(0, len(m), max(1, len(m) // 40))
        ours = forward_kinematics(m.rotations[sl], m.root[sl])
        np.testing.assert_allclose(ours, independent_fk(m.rotations[sl], m.root[sl]), atol=1e-5)


def test_zero_pose_is_summed_offsets():
    j = forward_kinematics(np.zeros((1, 24, 3)), np.zeros((1, 3)))[0]
    for i in range(24):
        expected, k = np.zeros(3), i
        while k >= 0:
            expected += SMPL24.offsets[k]
            k = SMPL24.parents[k]
        np.testing.assert_allclose(j[i], expected, atol=1e-12)


@settings(max_examples=40, deadline=None)
@given(poses)
def test_bone_lengths_preserved(aa):
    j = forward_kinematics(aa, np.zeros((3, 3)))
    for i, p in enumerate(SMPL24.parents[1:], start=1):
        np.testing.assert_allclose(np.linalg.norm(j[:, i] - j[:, p], axis=-1),
                                   SMPL24.bone_lengths()[i], atol=1e-9)


@settings(max_examples=40, deadline=None)
@given(poses, arrays(np.float64, (3,), elements=st.floats(-3, 3)),
       arrays(np.float64, (3,), elements=st.floats(-5, 5)))
def test_global_root_transform_moves_joints_rigidly(aa, g, shift):
    root = np.zeros((3, 3))
    j = forward_kinematics(aa, root)
    G = Rotation.from_rotvec(g)
    aa2 = aa.copy()
    aa2[:, 0] = (G * Rotation.from_rotvec(aa[:, 0])).as_rotvec()
    j2 = forward_kinematics(aa2, root + shift)
    np.testing.assert_allclose(j2, G.apply(j.reshape(-1, 3)).reshape(j.shape) + shift, atol=1e-8)


def test_torch_batched_differentiable_and_matrix_input():
    aa = np.random.default_rng(0).normal(size=(2, 4, 24, 3)) * 0.5
    root = np.random.default_rng(1).normal(size=(2, 4, 3))
    ref = forward_kinematics(aa, root)
    assert ref.shape == (2, 4, 24, 3)
    np.testing.assert_allclose(forward_kinematics(aa[1], root[1]), ref[1])  # batched == single
    t = torch.tensor(aa, requires_grad=True)
    out = forward_kinematics(t, torch.tensor(root))
    assert isinstance(out, torch.Tensor)
    np.testing.assert_allclose(out.detach().numpy(), ref, atol=1e-10)
    out.sum().backward()
    assert torch.isfinite(t.grad).all()
    from mrdlib.rotations import axis_angle_to_matrix
    np.testing.assert_allclose(forward_kinematics(axis_angle_to_matrix(aa), root), ref, atol=1e-12)


def test_bad_shapes_are_named():
    with pytest.raises(DataError, match="rotations"):
        forward_kinematics(np.zeros((4, 22, 3)), np.zeros((4, 3)))
    with pytest.raises(DataError, match="root"):
        forward_kinematics(np.zeros((4, 24, 3)), np.zeros((5, 3)))
