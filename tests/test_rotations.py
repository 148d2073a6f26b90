import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.spatial.transform import Rotation

from mrdlib import rotations as rot

aa_arrays = arrays(np.float64, (5, 3), elements=st.floats(-3.0, 3.0, allow_nan=False))


@settings(max_examples=60, deadline=None)
@given(aa_arrays)
def test_axis_angle_matrix_matches_scipy(aa):
    np.testing.assert_allclose(rot.axis_angle_to_matrix(aa), Rotation.from_rotvec(aa).as_matrix(),
                               atol=1e-10)


@settings(max_examples=60, deadline=None)
@given(aa_arrays)
def test_round_trips(aa):
    R = rot.axis_angle_to_matrix(aa)
    np.testing.assert_allclose(rot.quaternion_to_matrix(rot.matrix_to_quaternion(R)), R, atol=1e-9)
    np.testing.assert_allclose(rot.axis_angle_to_matrix(rot.matrix_to_axis_angle(R)), R, atol=1e-9)
    np.testing.assert_allclose(rot.rotation_6d_to_matrix(rot.matrix_to_6d(R)), R, atol=1e-7)
    np.testing.assert_allclose(rot.quaternion_to_matrix(rot.axis_angle_to_quaternion(aa)), R,
                               atol=1e-9)


@settings(max_examples=40, deadline=None)
@given(aa_arrays)
def test_torch_equals_numpy(aa):
    R = rot.axis_angle_to_matrix(aa)
    Rt = rot.axis_angle_to_matrix(torch.tensor(aa))
    assert isinstance(Rt, torch.Tensor)
    np.testing.assert_allclose(Rt.numpy(), R, atol=1e-10)
    np.testing.assert_allclose(rot.matrix_to_quaternion(torch.tensor(R)).numpy(),
                               rot.matrix_to_quaternion(R), atol=1e-10)


def test_6d_is_first_two_rows():
    R = Rotation.from_rotvec([0.3, -0.2, 0.9]).as_matrix()
    np.testing.assert_array_equal(rot.matrix_to_6d(R), R[:2].reshape(6))


def test_slerp_matches_scipy_and_endpoints():
    q = rot.axis_angle_to_quaternion(np.array([[0.2, 0.5, -0.1], [1.0, -0.4, 0.3]]))
    for t in (0.0, 0.25, 0.7, 1.0):
        ours = rot.quaternion_to_matrix(rot.slerp(q[0], q[1], t))
        from scipy.spatial.transform import Slerp
        ref = Slerp([0, 1], Rotation.from_quat(q[:, [1, 2, 3, 0]]))([t]).as_matrix()[0]
        np.testing.assert_allclose(ours, ref, atol=1e-10)


def test_gradients_flow_through_zero_rotation():
    aa = torch.zeros(2, 3, dtype=torch.float64, requires_grad=True)
    R = rot.axis_angle_to_matrix(aa)
    R[..., 0, 1].sum().backward()
    assert torch.isfinite(aa.grad).all() and aa.grad.abs().sum() > 0


def test_heading_of_yaw_matrix():
    for a in (-2.0, 0.0, 0.7, 3.0):
        assert rot.heading_angle(rot.yaw_matrix(np.float64(a))) == pytest.approx(a)
