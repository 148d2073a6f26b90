"""AIST++ motion files and folder layout (Li et al., "AI Choreographer", ICCV 2021).

A motion pickle holds ``smpl_poses`` (T, 72) axis-angle, ``smpl_trans`` (T, 3) in scaled units,
``smpl_scaling`` (1,), ``smpl_loss`` (float); 60 fps, y-up. Metres = ``smpl_trans / smpl_scaling``.

Folder layout (the real dataset and ``data_stubs/aistpp``)::

    motions/<seq>.pkl  wav/<music_id>.wav  splits/crossmodal_{train,val,test}.txt  ignore_list.txt

Sequence names follow ``g<GENRE>_s<BM|FM>_cAll_d<NN>_m<GENRE><k>_ch<NN>``.
"""
from __future__ import annotations

import os
import re
from dataclasses import dataclass

import numpy as np

from ..errors import DataError, check_finite, describe_keys, real_array
from ..io_utils import atomic_write_bytes, check_regular_file
from ..motion import N_JOINTS, Motion, check_axis_angle, check_root_range
from . import safe_pickle

FPS = 60
SEQ_PATTERN = re.compile(r"^g(?P<genre>[A-Z]{2})_s(?P<situation>[A-Z]{2})_c(?P<camera>\w+?)_"
                         r"d(?P<dancer>\d{2})_m(?P<music>[A-Z]{2}\d+)_ch(?P<choreo>\d{2})$")
SPLITS = ("train", "val", "test")


def _field(d: dict, key: str, path: str):
    if key not in d:
        raise DataError(f"{path}: expected key {key!r} in the AIST++ motion dict, found keys "
                        f"{describe_keys(d)}")
    return d[key]


def load_motion(path) -> Motion:
    """Read an AIST++ motion pickle -> ``Motion`` at 60 fps, metres, y-up (safe unpickling).

    Raises DataError naming the file for anything but a dict of real-valued ``smpl_poses``
    (T, 72), ``smpl_trans`` (T, 3) and optional ``smpl_scaling`` (one positive number).
    """
    path = os.fspath(path)
    if not path.endswith(".pkl"):
        raise DataError(f"{path}: expected an AIST++ motion pickle (.pkl), found "
                        f"{os.path.splitext(path)[1] or 'no extension'}")
    d = safe_pickle.load(path)
    if not isinstance(d, dict):
        raise DataError(f"{path}: expected a dict of arrays, found {type(d).__name__}")
    poses = real_array(f"{path}: smpl_poses", _field(d, "smpl_poses", path))
    trans = real_array(f"{path}: smpl_trans", _field(d, "smpl_trans", path))
    scaling = real_array(f"{path}: smpl_scaling", d.get("smpl_scaling", [1.0])).reshape(-1)
    if poses.ndim != 2 or poses.shape[1] != 3 * N_JOINTS:
        raise DataError(f"{path}: smpl_poses: expected shape (T, {3 * N_JOINTS}), "
                        f"found {poses.shape}")
    if len(poses) == 0:
        raise DataError(f"{path}: smpl_poses: expected at least one frame, found an empty sequence")
    if trans.shape != (len(poses), 3):
        raise DataError(f"{path}: smpl_trans: expected shape ({len(poses)}, 3), "
                        f"found {trans.shape}")
    if scaling.size != 1 or not np.isfinite(scaling[0]) or scaling[0] <= 0:
        raise DataError(f"{path}: smpl_scaling: expected one positive number, "
                        f"found {scaling[:4].tolist()}{' ...' if scaling.size > 4 else ''}")
    check_finite(f"{path}: smpl_poses", poses)
    check_axis_angle(f"{path}: smpl_poses", poses.reshape(-1, N_JOINTS, 3))
    check_finite(f"{path}: smpl_trans", trans)
    with np.errstate(over="ignore"):
        root = trans / scaling[0]
    check_finite(f"{path}: smpl_trans / smpl_scaling (the root in metres)", root)
    check_root_range(f"{path}: smpl_trans / smpl_scaling (the root in metres)", root)
    name = os.path.splitext(os.path.basename(path))[0]
    return Motion(poses.reshape(-1, N_JOINTS, 3), root, FPS,
                  meta={"source": path, "name": name, "format": "aistpp"})


def motion_dict(motion: Motion, scaling: float = 1.0) -> dict:
    """The AIST++ dict of a motion (resampled to 60 fps if needed)."""
    m = motion if motion.fps == FPS else motion.resample(FPS)
    return {
        "smpl_loss": 0.0,
        "smpl_poses": m.rotations.reshape(len(m), 3 * N_JOINTS).astype(np.float32),
        "smpl_scaling": np.asarray([scaling], dtype=np.float32),
        "smpl_trans": (m.root * scaling).astype(np.float32),
    }


def save_motion(path, motion: Motion, scaling: float = 1.0) -> None:
    """Write ``motion`` as an AIST++ pickle (60 fps; protocol 4; atomic; deterministic bytes)."""
    atomic_write_bytes(path, safe_pickle.dumps(motion_dict(motion, scaling)))


def parse_name(seq_name: str) -> dict:
    """Fields of an AIST++ sequence name: genre, situation, camera, dancer, music, choreo."""
    m = SEQ_PATTERN.match(seq_name)
    if not m:
        raise DataError(f"sequence name: expected g<GENRE>_s<BM|FM>_cAll_d<NN>_m<GENRE><k>_ch<NN>, "
                        f"found {seq_name!r}")
    return m.groupdict()


def music_id(seq_name: str) -> str:
    """``gBR_sBM_cAll_d04_mBR2_ch08`` -> ``mBR2``."""
    return "m" + parse_name(seq_name)["music"]


def music_path(seq_name: str, root) -> str:
    """The wav of a sequence: ``<root>/wav/<music_id>.wav``."""
    return os.path.join(os.fspath(root), "wav", music_id(seq_name) + ".wav")


def _read_lines(path) -> list[str]:
    check_regular_file(path, "a text file of sequence names")
    with open(path) as f:
        return [ln.strip() for ln in f if ln.strip() and not ln.startswith("#")]


def read_split(root, name: str) -> list[str]:
    """Sequence names of ``splits/crossmodal_<name>.txt`` (name in train/val/test)."""
    if name not in SPLITS:
        raise DataError(f"split: expected one of {SPLITS}, found {name!r}")
    return _read_lines(os.path.join(os.fspath(root), "splits", f"crossmodal_{name}.txt"))


def read_ignore_list(root) -> list[str]:
    """Sequences AIST++ marks as bad (``ignore_list.txt``); empty if the file is absent."""
    path = os.path.join(os.fspath(root), "ignore_list.txt")
    return _read_lines(path) if os.path.exists(path) else []


@dataclass
class AISTDataset:
    """An index over an AIST++ folder: ``names(split)``, ``motion_path``, ``music_path``,
    ``load(name)``. Ignored sequences are left out of every split."""

    root: str

    def __post_init__(self):
        self.root = os.fspath(self.root)
        if not os.path.isdir(os.path.join(self.root, "motions")):
            raise DataError(f"{self.root}: expected an AIST++ folder with motions/, found none")
        self.ignored = set(read_ignore_list(self.root))

    def all_names(self) -> list[str]:
        files = sorted(os.listdir(os.path.join(self.root, "motions")))
        return [f[:-4] for f in files if f.endswith(".pkl") and f[:-4] not in self.ignored]

    def names(self, split: str | None = None) -> list[str]:
        if split is None:
            return self.all_names()
        return [n for n in read_split(self.root, split) if n not in self.ignored]

    def motion_path(self, name: str) -> str:
        return os.path.join(self.root, "motions", name + ".pkl")

    def music_path(self, name: str) -> str:
        return music_path(name, self.root)

    def genre(self, name: str) -> str:
        return parse_name(name)["genre"]

    def load(self, name: str) -> Motion:
        return load_motion(self.motion_path(name))


def paired_items(root, split: str, sr: int = 22050) -> list:
    """The sequences of one split as items like the synthetic world's songs: ``name``, ``audio``
    (mono float32 at ``sr``), ``sr`` and ``motion`` (resampled to 30 fps). Used by training."""
    from types import SimpleNamespace

    from ..audio import load_audio
    ds = AISTDataset(root)
    names = ds.names(split)
    if not names:
        raise DataError(f"{root}: expected AIST++ sequences in the {split!r} split, found none")
    return [SimpleNamespace(name=n, audio=load_audio(ds.music_path(n), sr), sr=sr,
                            motion=ds.load(n).resample(30)) for n in names]
