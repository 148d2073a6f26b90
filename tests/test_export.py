"""mrdlib.export: BVH read back by the independent ``bvh`` parser equals our FK; AIST++ and EDGE
pickles round-trip through our loaders."""
from __future__ import annotations

import numpy as np
import pytest

from mrdlib import export
from mrdlib.data import aistpp
from mrdlib.errors import DataError
from mrdlib.motion import Motion
from mrdlib.skeleton import SMPL24


@pytest.fixture(scope="module")
def real_motion(real_paths) -> Motion:
    """The first 4 s of a real AIST++ dance (conftest's ``real_paths``: data_stubs/aistpp_real)."""
    return aistpp.load_motion(real_paths[0]).crop(0, 240)


def _elementary(axis: str, degrees: np.ndarray) -> np.ndarray:
    """(T, 3, 3) rotations by ``degrees`` about the X, Y or Z axis (written out, not scipy)."""
    a = np.radians(degrees)
    c, s = np.cos(a), np.sin(a)
    one, zero = np.ones_like(a), np.zeros_like(a)
    rows = {"X": [[one, zero, zero], [zero, c, -s], [zero, s, c]],
            "Y": [[c, zero, s], [zero, one, zero], [-s, zero, c]],
            "Z": [[c, -s, zero], [s, c, zero], [zero, zero, one]]}[axis]
    return np.moveaxis(np.array(rows), -1, 0)


def _bvh_positions(text: str) -> tuple:
    """Joint positions (T, J, 3) from a BVH file, by our own small FK over the ``bvh`` package's
    parse: world = parent_world @ translate(offset) @ rotation(channels, in the listed order)."""
    import bvh

    mocap = bvh.Bvh(text)
    names = mocap.get_joints_names()
    T = mocap.nframes
    out = np.zeros((T, len(names), 3))
    world_R = {}
    for k, name in enumerate(names):
        chans = mocap.joint_channels(name)
        vals = np.asarray(mocap.frames_joint_channels(name, chans), dtype=float)   # (T, C)
        R = np.tile(np.eye(3), (T, 1, 1))
        pos = np.zeros((T, 3))
        for c, ch in enumerate(chans):
            if ch.endswith("rotation"):
                R = R @ _elementary(ch[0], vals[:, c])
            else:
                pos[:, "XYZ".index(ch[0])] = vals[:, c]
        parent = mocap.joint_parent(name)
        if parent is None:
            world_R[name] = R
            out[:, k] = pos + np.asarray(mocap.joint_offset(name), float)
        else:
            pk = names.index(parent.name)
            off = np.asarray(mocap.joint_offset(name), float)
            out[:, k] = out[:, pk] + world_R[parent.name] @ off
            world_R[name] = world_R[parent.name] @ R
    return names, out, mocap


def test_bvh_read_back_by_independent_parser_matches_fk_within_1mm(real_motion, tmp_path):
    path = export.write_bvh(tmp_path / "dance.bvh", real_motion)
    names, pos, mocap = _bvh_positions(open(path).read())
    assert mocap.nframes == len(real_motion)
    assert mocap.frame_time == pytest.approx(1 / real_motion.fps, abs=1e-7)
    order = [SMPL24.names.index(n) for n in names]
    ours = real_motion.joints()[:, order]
    err = np.abs(pos - ours).max()
    assert err < 1e-3, f"max joint error {err * 1000:.3f} mm"


def test_bvh_scale_and_any_fps(real_motion, tmp_path):
    m = real_motion.resample(24).crop(0, 20)
    path = export.write_bvh(tmp_path / "cm.bvh", m, scale=100.0)
    names, pos, mocap = _bvh_positions(open(path).read())
    assert mocap.frame_time == pytest.approx(1 / 24, abs=1e-7)
    order = [SMPL24.names.index(n) for n in names]
    assert np.abs(pos / 100.0 - m.joints()[:, order]).max() < 1e-3


def test_bvh_hierarchy_is_smpl(real_motion, tmp_path):
    import bvh
    mocap = bvh.Bvh(export.bvh_text(real_motion.crop(0, 2)))
    names = mocap.get_joints_names()
    assert sorted(names) == sorted(SMPL24.names)
    for n in names:
        p = mocap.joint_parent(n)
        want = SMPL24.parents[SMPL24.names.index(n)]
        assert (p is None and want < 0) or SMPL24.names[want] == p.name
        if want >= 0:
            np.testing.assert_allclose(mocap.joint_offset(n), SMPL24.offsets[SMPL24.names.index(n)],
                                       atol=1e-6)


def test_write_bvh_wrong_extension_names_the_file(real_motion, tmp_path):
    with pytest.raises(DataError, match="dance.txt"):
        export.write_bvh(tmp_path / "dance.txt", real_motion)
    assert not (tmp_path / "dance.txt").exists()


def test_aistpp_pickle_round_trip(real_motion, tmp_path):
    path = export.write_aistpp_pickle(tmp_path / "gBR_sBM_cAll_d04_mBR2_ch08.pkl", real_motion,
                                      scaling=95.0)
    back = aistpp.load_motion(path)
    assert back.fps == 60 and len(back) == len(real_motion)
    np.testing.assert_allclose(back.joints(), real_motion.joints(), atol=1e-4)


def test_edge_pickle_is_z_up_and_round_trips(real_motion, tmp_path):
    m = real_motion.resample(30)
    path = export.write_edge_pickle(tmp_path / "edge.pkl", m)
    from mrdlib.data import safe_pickle
    d = safe_pickle.load(path)
    assert set(d) == {"smpl_poses", "smpl_trans", "full_pose"}
    assert d["full_pose"].shape == (len(m), 24, 3)
    # z-up, EDGE's +90 degrees about x: (x, y, z) -> (x, -z, y); the head stays above the pelvis
    j = m.joints()
    np.testing.assert_allclose(d["full_pose"], np.stack([j[..., 0], -j[..., 2], j[..., 1]], -1),
                               atol=1e-4)
    head = SMPL24.index("head")
    assert np.mean(d["full_pose"][:, head, 2] > d["full_pose"][:, 0, 2]) > 0.5
    # full_pose is the FK of the stored z-up pose
    z_up = Motion(d["smpl_poses"].reshape(-1, 24, 3), d["smpl_trans"], 30)
    np.testing.assert_allclose(z_up.joints(), d["full_pose"], atol=1e-4)
    # our loaders read it back: EDGE's reader undoes the z-up turn; AIST++'s reader accepts the keys
    back = export.read_edge_pickle(path)
    np.testing.assert_allclose(back.joints(), m.joints(), atol=1e-4)
    raw = aistpp.load_motion(path)
    np.testing.assert_allclose(raw.joints(), d["full_pose"], atol=1e-4)


def test_edge_pickle_resamples_to_30_fps(real_motion, tmp_path):
    path = export.write_edge_pickle(tmp_path / "edge60.pkl", real_motion)      # 60 fps in
    back = export.read_edge_pickle(path)
    assert back.fps == 30 and len(back) == len(real_motion) // 2


def test_bvh_exact_at_gimbal_lock_without_warnings(tmp_path):
    """A middle (X) channel of +-90 degrees is ZXY's gimbal lock: the angles must still rebuild
    the same joint positions, and no warning may escape (notebooks store none)."""
    import warnings
    rots = np.zeros((3, 24, 3))
    rots[0, 18] = [np.pi / 2, 0, 0]                       # left elbow: 90 degrees about x
    rots[1, 18] = [-np.pi / 2, 0, 0]
    rots[2, 0] = [np.pi / 2, 0, 0]                        # the root itself
    rots[:, 16] = [0.0, 0.4, 0.3]
    m = Motion(rots, np.tile([0.0, 0.9, 0.0], (3, 1)), 30)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        text = export.bvh_text(m)
    names, pos, _ = _bvh_positions(text)
    order = [SMPL24.names.index(n) for n in names]
    assert np.abs(pos - m.joints()[:, order]).max() < 1e-3
