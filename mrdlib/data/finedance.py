"""FineDance motion files (Li et al., ICCV 2023; Lodge's splits).

A motion is a ``(T, 315)`` float npy at 30 fps: root translation (3) + 52 joints x 6D rotation
(first two rows of each matrix). The 22 body joints map onto SMPL's first 22; SMPL's two hand
joints (22, 23) are set to identity (FineDance's hands are separate finger joints).
"""
from __future__ import annotations

import os

import numpy as np

from .. import rotations as rot
from ..errors import DataError, check_finite
from ..io_utils import atomic_path, check_regular_file
from ..motion import N_JOINTS, Motion, check_root_range

FPS = 30
N_FINEDANCE_JOINTS = 52
VECTOR_DIM = 3 + 6 * N_FINEDANCE_JOINTS  # 315
N_BODY = 22
#: Lodge's 20 FineDance test tracks.
TEST_TRACKS = ("063", "132", "143", "036", "098", "198", "130", "012", "211", "193", "179", "065",
               "137", "161", "092", "120", "037", "109", "204", "144")
_IDENTITY_6D = np.array([1.0, 0, 0, 0, 1.0, 0])
MAX_NPY_HEADER = 10_000   #: bytes of a .npy header (numpy's own default limit)


def _read_npy(path: str) -> np.ndarray:
    """The real-valued ``(T, 315)`` array of a .npy; its header is checked before the data is read
    (dtype, shape, and a size the file can hold), and pickled (object) arrays are refused."""
    fmt = np.lib.format
    try:
        with open(path, "rb") as f:
            version = fmt.read_magic(f)
            read_header = {(1, 0): fmt.read_array_header_1_0,
                           (2, 0): fmt.read_array_header_2_0}.get(version)
            if read_header is None:
                raise ValueError(f"unsupported .npy format version {version}")
            # numpy reads a header of the declared length before checking it: check it first
            length_field = f.read(2 if version == (1, 0) else 4)
            header_length = int.from_bytes(length_field, "little")
            if header_length > MAX_NPY_HEADER:
                raise ValueError(f"a header of {header_length} bytes, expected at most "
                                 f"{MAX_NPY_HEADER}")
            f.seek(-len(length_field), os.SEEK_CUR)
            shape, _fortran, dtype = read_header(f)
            data_bytes = os.fstat(f.fileno()).st_size - f.tell()
    except Exception as e:  # not an npy (e.g. an npz or a pickle), or a garbled header
        raise DataError(f"{path}: expected a numeric .npy array, found unreadable data "
                        f"({type(e).__name__}: {str(e)[:200]})") from None
    if dtype.kind not in "iuf":
        extra = " (its imaginary part would be lost)" if dtype.kind == "c" else ""
        raise DataError(f"{path}: expected a (T, {VECTOR_DIM}) array of real numbers, found "
                        f"dtype {dtype}{extra}")
    if len(shape) != 2 or shape[1] != VECTOR_DIM:
        raise DataError(f"{path}: expected shape (T, {VECTOR_DIM}), found {shape}")
    if shape[0] * VECTOR_DIM * dtype.itemsize > data_bytes:
        raise DataError(f"{path}: expected {shape[0] * VECTOR_DIM * dtype.itemsize} bytes of data "
                        f"for shape {shape} {dtype}, found {data_bytes} (a truncated file)")
    try:
        return np.load(path, allow_pickle=False)
    except Exception as e:
        raise DataError(f"{path}: expected a numeric .npy array, found unreadable data "
                        f"({type(e).__name__}: {str(e)[:200]})") from None


def load_motion(path) -> Motion:
    """Read a FineDance ``(T, 315)`` npy -> ``Motion`` at 30 fps (no pickles are allowed)."""
    path = os.fspath(path)
    if not path.endswith(".npy"):
        raise DataError(f"{path}: expected a FineDance motion (.npy), found "
                        f"{os.path.splitext(path)[1] or 'no extension'}")
    check_regular_file(path, "a FineDance motion file")  # not a device, FIFO or folder
    a = _read_npy(path)
    if len(a) == 0:
        raise DataError(f"{path}: expected at least one frame, found an empty sequence")
    check_finite(path, a)
    a = a.astype(np.float64)
    six = a[:, 3:].reshape(len(a), N_FINEDANCE_JOINTS, 6)[:, :N_BODY]
    aa = np.zeros((len(a), N_JOINTS, 3))
    try:                                    # 6D rows whose norm overflows (values near 1e300)
        aa[:, :N_BODY] = rot.matrix_to_axis_angle(rot.rotation_6d_to_matrix(six))
    except DataError as e:
        raise DataError(f"{path}: the 6D rotations (columns 3-314): {e}") from None
    check_root_range(f"{path}: the root (columns 0-2)", a[:, :3])
    name = os.path.splitext(os.path.basename(path))[0]
    return Motion(aa, a[:, :3], FPS, meta={"source": path, "name": name, "format": "finedance"})


def motion_array(motion: Motion) -> np.ndarray:
    """``(T, 315)`` float32 FineDance array of a motion (resampled to 30 fps; hands identity)."""
    m = motion if motion.fps == FPS else motion.resample(FPS)
    six = np.tile(_IDENTITY_6D, (len(m), N_FINEDANCE_JOINTS, 1))
    six[:, :N_BODY] = rot.matrix_to_6d(m.matrices()[:, :N_BODY])
    return np.concatenate([m.root, six.reshape(len(m), -1)], axis=1).astype(np.float32)


def save_motion(path, motion: Motion) -> None:
    """Write ``motion`` as a FineDance npy (atomic)."""
    with atomic_path(path, suffix=".npy") as tmp:
        np.save(tmp, motion_array(motion), allow_pickle=False)


def music_path(track: str, root) -> str:
    """The wav of a FineDance track: ``<root>/music_wav/<track>.wav``."""
    return os.path.join(os.fspath(root), "music_wav", f"{track}.wav")


def split_tracks(root, split: str) -> list[str]:
    """Track ids of a split: "test" = Lodge's 20 tracks present under root; "train" = the rest."""
    if split not in ("train", "test"):
        raise DataError(f"split: expected 'train' or 'test', found {split!r}")
    folder = os.path.join(os.fspath(root), "motion")
    if not os.path.isdir(folder):
        raise DataError(f"{root}: expected a FineDance folder with motion/, found none")
    tracks = sorted(f[:-4] for f in os.listdir(folder) if f.endswith(".npy"))
    test = set(TEST_TRACKS)
    return [t for t in tracks if (t in test) == (split == "test")]


def track_names(root) -> list[str]:
    """Every track id under ``<root>/motion`` (sorted): the ground-truth pool of Lodge's tables."""
    folder = os.path.join(os.fspath(root), "motion")
    if not os.path.isdir(folder):
        raise DataError(f"{root}: expected a FineDance folder with motion/, found none")
    return sorted(f[:-4] for f in os.listdir(folder) if f.endswith(".npy"))


def paired_items(root, split: str, sr: int = 22050) -> list:
    """The tracks of one split ("train": every track outside Lodge's 20 test tracks; "test": those
    present) as items like the synthetic world's songs: ``name``, ``audio`` (mono float32 at
    ``sr``, from ``music_wav/<track>.wav``), ``sr`` and ``motion`` (30 fps). Used by training."""
    from types import SimpleNamespace

    from ..audio import load_audio
    root = os.fspath(root)
    tracks = split_tracks(root, split)
    if not tracks:
        which = "outside Lodge's 20 test tracks" if split == "train" else \
            f"among Lodge's 20 test tracks ({', '.join(TEST_TRACKS[:3])}, ...)"
        raise DataError(f"{root}: expected FineDance tracks {which} in motion/, found none")
    items = []
    for t in tracks:
        wav = music_path(t, root)
        if not os.path.isfile(wav):
            raise DataError(f"{wav}: expected the music of track {t} (music_wav/<track>.wav), "
                            f"found none")
        items.append(SimpleNamespace(name=t, audio=load_audio(wav, sr), sr=sr,
                                     motion=load_motion(os.path.join(root, "motion", t + ".npy"))))
    return items
