import os
import pickle

import numpy as np
import pytest

from mrdlib.data import aistpp, finedance, safe_pickle
from mrdlib.errors import DataError, UnsafePickleError
from mrdlib.motion import Motion


class _Evil:
    def __reduce__(self):
        return (os.system, ("touch /tmp/mrdlib_pwned_marker",))


def test_hostile_pickle_is_refused_without_running(tmp_path):
    marker = "/tmp/mrdlib_pwned_marker"
    if os.path.exists(marker):
        os.remove(marker)
    path = tmp_path / "gBR_sBM_cAll_d01_mBR0_ch01.pkl"
    path.write_bytes(pickle.dumps({"smpl_poses": _Evil()}))
    with pytest.raises(UnsafePickleError, match=str(path.name)) as e:
        aistpp.load_motion(path)
    assert isinstance(e.value, ValueError)
    assert "posix.system" in str(e.value) or "os.system" in str(e.value)
    assert not os.path.exists(marker)


def test_eval_and_builtins_refused():
    payload = b"cbuiltins\neval\n(S'1+1'\ntR."
    with pytest.raises(UnsafePickleError, match="builtins.eval"):
        safe_pickle.loads(payload, "x.pkl")


def test_real_aistpp_loads(real_paths):
    for p in real_paths:
        m = aistpp.load_motion(p)
        assert m.fps == 60 and m.rotations.shape[1:] == (24, 3)
        raw = pickle.load(open(p, "rb"))  # the same file through plain pickle
        np.testing.assert_allclose(m.root, raw["smpl_trans"] / raw["smpl_scaling"], rtol=1e-6)
        assert 0.5 < np.median(m.joints()[:, 15, 1] - m.joints()[:, 7, 1]) < 2.0  # head above ankle


def test_aistpp_save_load_round_trip(tmp_path, real_paths):
    m = aistpp.load_motion(real_paths[0])
    out = tmp_path / "a.pkl"
    aistpp.save_motion(out, m, scaling=93.0)
    m2 = aistpp.load_motion(out)
    np.testing.assert_allclose(m2.joints(), m.joints(), atol=1e-5)
    assert pickle.load(open(out, "rb"))["smpl_scaling"][0] == pytest.approx(93.0)


@pytest.mark.parametrize("content, pattern", [
    ({"smpl_trans": np.zeros((3, 3))}, "smpl_poses"),
    ({"smpl_poses": np.zeros((3, 70)), "smpl_trans": np.zeros((3, 3))}, r"\(T, 72\)"),
    ({"smpl_poses": np.zeros((0, 72)), "smpl_trans": np.zeros((0, 3))}, "empty"),
    ({"smpl_poses": np.full((3, 72), np.nan), "smpl_trans": np.zeros((3, 3))}, "NaN"),
    ({"smpl_poses": np.zeros((3, 72)), "smpl_trans": np.zeros((4, 3))}, "smpl_trans"),
    ([1, 2, 3], "dict"),
])
def test_aistpp_bad_content(tmp_path, content, pattern):
    p = tmp_path / "bad.pkl"
    p.write_bytes(pickle.dumps(content, protocol=4))
    with pytest.raises(DataError, match=pattern) as e:
        aistpp.load_motion(p)
    assert "bad.pkl" in str(e.value)


def test_wrong_file_type_and_missing(tmp_path):
    with pytest.raises(DataError, match=r"\.pkl"):
        aistpp.load_motion(tmp_path / "x.txt")
    with pytest.raises(DataError, match="not found"):
        aistpp.load_motion(tmp_path / "nope.pkl")
    (tmp_path / "junk.pkl").write_bytes(b"not a pickle at all")
    with pytest.raises(DataError, match="junk.pkl"):
        aistpp.load_motion(tmp_path / "junk.pkl")
    with pytest.raises(DataError, match=r"\(T, 315\)"):
        np.save(tmp_path / "f.npy", np.zeros((4, 300)))
        finedance.load_motion(tmp_path / "f.npy")


def test_finedance_round_trip_body_joints(tmp_path):
    rng = np.random.default_rng(0)
    aa = rng.normal(size=(12, 24, 3)) * 0.4
    aa[:, 22:] = 0  # FineDance has no SMPL hand joints
    m = Motion(aa, rng.normal(size=(12, 3)), 30)
    finedance.save_motion(tmp_path / "001.npy", m)
    arr = np.load(tmp_path / "001.npy")
    assert arr.shape == (12, 315) and arr.dtype == np.float32
    m2 = finedance.load_motion(tmp_path / "001.npy")
    assert m2.fps == 30
    np.testing.assert_allclose(m2.joints(), m.joints(), atol=1e-5)


def test_names_music_and_splits(tmp_path):
    assert aistpp.music_id("gBR_sBM_cAll_d04_mBR2_ch08") == "mBR2"
    assert (aistpp.music_path("gBR_sBM_cAll_d04_mBR2_ch08", "/d")
            .endswith(os.path.join("wav", "mBR2.wav")))
    with pytest.raises(DataError, match="sequence name"):
        aistpp.music_id("not_a_name")
    (tmp_path / "motions").mkdir()
    (tmp_path / "splits").mkdir()
    for n in ("gBR_sBM_cAll_d01_mBR0_ch01", "gBR_sBM_cAll_d02_mBR0_ch02"):
        aistpp.save_motion(tmp_path / "motions" / f"{n}.pkl",
                           Motion(np.zeros((2, 24, 3)), np.zeros((2, 3)), 60))
    (tmp_path / "splits" / "crossmodal_train.txt").write_text("gBR_sBM_cAll_d01_mBR0_ch01\n"
                                                              "gBR_sBM_cAll_d02_mBR0_ch02\n")
    (tmp_path / "ignore_list.txt").write_text("gBR_sBM_cAll_d02_mBR0_ch02\n")
    ds = aistpp.AISTDataset(tmp_path)
    assert ds.names("train") == ["gBR_sBM_cAll_d01_mBR0_ch01"]
    assert ds.all_names() == ["gBR_sBM_cAll_d01_mBR0_ch01"]
    assert ds.load("gBR_sBM_cAll_d01_mBR0_ch01").n_frames == 2
    assert len(finedance.TEST_TRACKS) == 20
