import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from mrdlib.data import aistpp
from mrdlib.errors import DataError
from mrdlib.motion import MOTION_DIM, Motion, MotionNormalizer, foot_contacts

poses = arrays(np.float64, (6, 24, 3), elements=st.floats(-2.0, 2.0, allow_nan=False))
roots = arrays(np.float64, (6, 3), elements=st.floats(-3.0, 3.0, allow_nan=False))


@settings(max_examples=40, deadline=None)
@given(poses, roots)
def test_vector_round_trip(aa, root):
    m = Motion(aa, root, 30)
    v = m.to_vector()
    assert v.shape == (6, MOTION_DIM) and v.dtype == np.float32
    back = Motion.from_vector(v)
    np.testing.assert_allclose(back.joints(), m.joints(), atol=1e-4)


@settings(max_examples=40, deadline=None)
@given(poses, roots)
def test_mirror_twice_is_identity(aa, root):
    m = Motion(aa, root, 30)
    np.testing.assert_allclose(m.mirror().mirror().joints(), m.joints(), atol=1e-12)


def test_mirror_reflects_joints():
    rng = np.random.default_rng(0)
    m = Motion(rng.normal(size=(5, 24, 3)) * 0.4, rng.normal(size=(5, 3)), 30)
    from mrdlib.skeleton import MIRROR
    j, jm = m.joints(), m.mirror().joints()
    # the skeleton itself is not exactly symmetric: compare against the mirrored template tolerance
    np.testing.assert_allclose(jm[:, list(MIRROR), 0], -j[..., 0], atol=0.06)
    np.testing.assert_allclose(jm[:, list(MIRROR), 1], j[..., 1], atol=0.06)


def test_resample_keeps_duration_and_poses(real_paths):
    m = aistpp.load_motion(real_paths[0])
    m30 = m.resample(30)
    assert m30.fps == 30 and m30.n_frames == len(m) // 2
    np.testing.assert_allclose(m30.joints(), m.joints()[::2], atol=1e-6)  # frames coincide
    m120 = m.resample(120)
    np.testing.assert_allclose(m120.joints()[::2], m.joints(), atol=1e-6)


def test_on_ground_crop_concatenate():
    rng = np.random.default_rng(1)
    m = Motion(rng.normal(size=(10, 24, 3)) * 0.3, rng.normal(size=(10, 3)), 30)
    g = m.on_ground()
    assert g.joints()[..., 1].min() == pytest.approx(0.0, abs=1e-12)
    c = Motion.concatenate([m.crop(0, 4), m.crop(4)])
    np.testing.assert_array_equal(c.rotations, m.rotations)
    with pytest.raises(DataError, match="crop"):
        m.crop(5, 3)
    with pytest.raises(DataError, match="frame rate"):
        Motion.concatenate([m, m.resample(60)])


def test_contacts_follow_foot_speed():
    T = 30
    root = np.zeros((T, 3))
    root[15:, 0] = np.linspace(0, 3, 15)    # still, then moving at 6 m/s
    c = Motion(np.zeros((T, 24, 3)), root, 30).foot_contacts()
    assert c[:14].all() and not c[16:-1].any()
    assert foot_contacts(np.zeros((1, 24, 3)), 30).shape == (1, 4)


def test_bad_motion_inputs_are_named():
    with pytest.raises(DataError, match="rotations"):
        Motion(np.zeros((4, 22, 3)), np.zeros((4, 3)), 30)
    with pytest.raises(DataError, match="root"):
        Motion(np.zeros((4, 24, 3)), np.zeros((3, 3)), 30)
    bad = np.zeros((4, 24, 3))
    bad[1, 2, 0] = np.nan
    with pytest.raises(DataError, match="NaN"):
        Motion(bad, np.zeros((4, 3)), 30)
    with pytest.raises(DataError, match="fps"):
        Motion(np.zeros((4, 24, 3)), np.zeros((4, 3)), 0)


def test_normalizer_round_trip_and_range(tmp_path):
    rng = np.random.default_rng(2)
    v = rng.normal(size=(3, 20, MOTION_DIM)).astype(np.float32)
    v[..., 5] = 1.0  # a constant dimension
    n = MotionNormalizer().fit(v)
    z = n.transform(v)
    assert z.min() >= -1 - 1e-5 and z.max() <= 1 + 1e-5
    np.testing.assert_allclose(n.inverse_transform(z), v, atol=1e-5)
    zt = n.transform(torch.tensor(v))
    assert isinstance(zt, torch.Tensor)
    np.testing.assert_allclose(zt.numpy(), z, atol=1e-6)
    n.save(tmp_path / "norm.json")
    n2 = MotionNormalizer.load(tmp_path / "norm.json")
    np.testing.assert_allclose(n2.transform(v), z)
    (tmp_path / "bad.json").write_text("{not json")
    with pytest.raises(DataError, match="bad.json"):
        MotionNormalizer.load(tmp_path / "bad.json")


def test_atomic_writes_leave_normal_permissions_and_nothing_on_failure(tmp_path):
    import os

    from mrdlib.io_utils import atomic_path, atomic_write_text
    old = os.umask(0o022)
    try:
        atomic_write_text(tmp_path / "a.txt", "hello")
    finally:
        os.umask(old)
    assert os.stat(tmp_path / "a.txt").st_mode & 0o777 == 0o644   # not mkstemp's 0600
    with pytest.raises(RuntimeError):
        with atomic_path(tmp_path / "b.txt") as tmp:
            open(tmp, "w").write("half")
            raise RuntimeError("interrupted")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt"]


def test_normaliser_maps_a_dimension_that_never_varied_to_zero_whatever_its_value():
    """A dimension constant in the fitted data (e.g. a joint angle the dances never use) maps to
    0 for any input and back to its fitted value: a small stray value there (stage 1's seam
    smoothing leaves up to 0.2) used to be divided by ~1e-6 and reach the model as ~4e5."""
    import torch

    from mrdlib.motion import MotionNormalizer
    rng = np.random.default_rng(0)
    v = rng.uniform(-2, 3, (40, 151))
    v[:, 99] = 0.25                                   # never varies
    n = MotionNormalizer().fit(v)
    x = rng.uniform(-2, 3, (7, 151))
    x[:, 99] = [0.25, 0.0, 0.21, -3.0, 1e3, 0.25, 0.3]
    y = n.transform(x)
    assert np.all(y[:, 99] == 0) and np.abs(np.delete(y, 99, axis=1)).max() < 2.5
    np.testing.assert_allclose(y[:, 0], 2 * (x[:, 0] - v[:, 0].min()) / np.ptp(v[:, 0]) - 1,
                               rtol=1e-5)
    back = n.inverse_transform(y)
    np.testing.assert_allclose(back[:, 99], 0.25)
    np.testing.assert_allclose(np.delete(back, 99, axis=1), np.delete(x, 99, axis=1), rtol=1e-5,
                               atol=1e-5)
    t = n.transform(torch.as_tensor(x, dtype=torch.float32))
    assert float(t[:, 99].abs().max()) == 0.0
    np.testing.assert_allclose(n.inverse_transform(t).numpy(), back, rtol=1e-5, atol=1e-5)
