"""The motion representation: ``Motion`` (local rotations + root + fps) and EDGE's 151-D vector.

151-D layout per frame (EDGE), named once here::

    [ 4 foot contacts (joints 7, 8, 10, 11) | 3 root position | 24 x 6D local rotation ]

6D = first two rows of each rotation matrix. A foot is in contact when its FK speed is below
``CONTACT_SPEED`` (EDGE: 0.01 m per frame at 30 fps = 0.3 m/s).

Shapes: ``T`` frames, ``J`` = 24 joints, ``D`` = 151.
"""
from __future__ import annotations

import json
import os
from dataclasses import dataclass, field

import numpy as np

from . import rotations as rot
from .errors import DataError, check_finite, check_positive, describe
from .skeleton import FOOT_JOINTS, MIRROR, forward_kinematics

N_JOINTS = 24
N_CONTACTS = len(FOOT_JOINTS)
CONTACT_SLICE = slice(0, 4)
ROOT_SLICE = slice(4, 7)
ROT_SLICE = slice(7, 7 + 6 * N_JOINTS)
MOTION_DIM = 4 + 3 + 6 * N_JOINTS  # 151
CONTACT_SPEED = 0.3  # m/s; EDGE's 0.01 m per 30 fps frame
MODEL_FPS = 30
#: Most frames ``Motion.resample`` makes (about 0.6 KiB each, 0.6 GiB in all): 4.6 hours at 60 fps,
#: 69 minutes at 240 fps (audio is capped at 30). More, as from a rate of 1e7 fps or a motion at
#: 1e-308 fps, is a DataError instead of a MemoryError or an OverflowError.
MAX_RESAMPLE_FRAMES = 1_000_000



def joints_from_vector(vectors):
    """(..., T, 151) motion vectors, numpy or torch (unnormalised) -> (..., T, 24, 3) joint
    positions by FK, metres: the one place the vector layout meets the skeleton."""
    six = vectors[..., ROT_SLICE].reshape(*vectors.shape[:-1], N_JOINTS, 6)
    return forward_kinematics(rot.rotation_6d_to_matrix(six), vectors[..., ROOT_SLICE])

@dataclass
class Motion:
    """A dance: local joint rotations (T, 24, 3) axis-angle radians, root (T, 3) metres y-up, fps.

    Optional ``meta`` (free-form dict: source file, style, ...) travels with crops.
    Checked (DataError): real arrays of those shapes, finite values, fps a positive finite number,
    meta a dict. T = 0 is allowed (an empty dance): every method returns an empty result.
    """

    rotations: np.ndarray
    root: np.ndarray
    fps: float
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        self.rotations = _float_array("Motion.rotations", self.rotations)
        self.root = _float_array("Motion.root", self.root)
        if self.rotations.ndim == 2 and self.rotations.shape[1] == 3 * N_JOINTS:
            self.rotations = self.rotations.reshape(-1, N_JOINTS, 3)
        if self.rotations.ndim != 3 or self.rotations.shape[1:] != (N_JOINTS, 3):
            raise DataError(f"Motion.rotations: expected (T, {N_JOINTS}, 3) axis-angle, "
                            f"found shape {self.rotations.shape}")
        if self.root.shape != (len(self.rotations), 3):
            raise DataError(f"Motion.root: expected ({len(self.rotations)}, 3), "
                            f"found {self.root.shape}")
        check_positive("Motion.fps", self.fps, "a positive, finite frame rate")
        if not isinstance(self.meta, dict):
            raise DataError(f"Motion.meta: expected a dict, found {describe(self.meta)}")
        check_finite("Motion.rotations", self.rotations)
        check_axis_angle("Motion.rotations", self.rotations)
        check_finite("Motion.root", self.root)
        check_root_range("Motion.root", self.root)

    # ---- basic views -------------------------------------------------------------------------
    def __len__(self) -> int:
        return len(self.rotations)

    @property
    def n_frames(self) -> int:
        return len(self.rotations)

    @property
    def duration(self) -> float:
        """Seconds."""
        return len(self) / self.fps

    def matrices(self) -> np.ndarray:
        """(T, 24, 3, 3) local rotation matrices."""
        return rot.axis_angle_to_matrix(self.rotations)

    def joints(self) -> np.ndarray:
        """(T, 24, 3) global joint positions by FK, metres, y-up."""
        return forward_kinematics(self.rotations, self.root)

    def copy(self, **changes) -> "Motion":
        kw = dict(rotations=self.rotations.copy(), root=self.root.copy(), fps=self.fps,
                  meta=dict(self.meta))
        kw.update(changes)
        return Motion(**kw)

    # ---- EDGE's 151-D vector ----------------------------------------------------------------
    def foot_joints(self) -> np.ndarray:
        """(T, 4, 3) positions of FOOT_JOINTS by FK, metres (a block of frames at a time)."""
        feet = np.empty((len(self), N_CONTACTS, 3))
        for a, b in frame_blocks(len(self)):
            feet[a:b] = forward_kinematics(self.rotations[a:b], self.root[a:b])[:, FOOT_JOINTS]
        return feet

    def foot_contacts(self) -> np.ndarray:
        """(T, 4) 0/1 contacts of joints 7, 8, 10, 11 (speed below CONTACT_SPEED)."""
        return _contacts_of_feet(self.foot_joints(), self.fps)

    def to_vector(self) -> np.ndarray:
        """(T, 151) float32 ``[contacts | root | 6D rotations]``, built a block of frames at a
        time (the same values as converting the whole song at once)."""
        T = len(self)
        out = np.empty((T, MOTION_DIM), np.float32)
        out[:, CONTACT_SLICE] = self.foot_contacts()
        out[:, ROOT_SLICE] = self.root
        for a, b in frame_blocks(T):
            six = rot.axis_angle_to_6d(self.rotations[a:b])              # (b - a, 24, 6)
            out[a:b, ROT_SLICE] = six.reshape(b - a, 6 * N_JOINTS)
        return out

    @classmethod
    def from_vector(cls, vector, fps: float = MODEL_FPS, meta: dict | None = None) -> "Motion":
        """Inverse of ``to_vector`` (contacts are dropped; they are recomputed from FK).
        The whole vector must be finite; T = 0 gives an empty Motion."""
        v = np.asarray(vector) if isinstance(vector, np.ndarray) and vector.dtype.kind in "biuf" \
            else _float_array("motion vector", vector)       # float32 stays float32 (no copy)
        if v.ndim != 2 or v.shape[1] != MOTION_DIM:
            raise DataError(f"motion vector: expected (T, {MOTION_DIM}), found shape {v.shape}")
        check_finite("motion vector", v)
        if meta is not None and not isinstance(meta, dict):
            raise DataError(f"Motion.from_vector meta: expected a dict or None, "
                            f"found {describe(meta)}")
        T = len(v)
        aa = np.empty((T, N_JOINTS, 3))
        for a, b in frame_blocks(T):        # temporaries bounded by a block, not the song
            six = v[a:b, ROT_SLICE].astype(np.float64).reshape(-1, N_JOINTS, 6)
            aa[a:b] = rot.matrix_to_axis_angle(rot.rotation_6d_to_matrix(six))
        root = v[:, ROOT_SLICE].astype(np.float64)     # a copy: keeps no view of the vector alive
        return cls(aa, root, fps, dict(meta or {}))

    # ---- edits --------------------------------------------------------------------------------
    def crop(self, start: int, stop: int | None = None) -> "Motion":
        """Frames [start, stop), integers with 0 <= start < stop <= T (a crop is never empty)."""
        _check_index("Motion.crop start", start)
        if stop is not None:
            _check_index("Motion.crop stop", stop)
        stop = len(self) if stop is None else stop
        if not (0 <= start < stop <= len(self)):
            raise DataError(f"crop: expected 0 <= start < stop <= {len(self)}, "
                            f"found {start}, {stop}")
        return Motion(self.rotations[start:stop], self.root[start:stop], self.fps, dict(self.meta))

    def resample(self, fps: float) -> "Motion":
        """Resample to ``fps``: slerp for rotations, linear for the root. Duration is kept:
        output frame k sits at time k / fps for k < round(T * fps / self.fps), at least 1 frame.
        1 frame gives max(1, round(fps / self.fps)) copies of it; 0 frames give 0 at ``fps``."""
        check_positive("Motion.resample fps", fps, "a positive, finite frame rate")
        if fps == self.fps:
            return self.copy()
        if len(self) == 0:
            return Motion(self.rotations.copy(), self.root.copy(), fps, dict(self.meta))
        frames = len(self) * fps / self.fps             # inf for 2 frames at fps 1e-308
        if not frames <= MAX_RESAMPLE_FRAMES:
            raise DataError(f"Motion.resample fps: expected a frame rate giving at most "
                            f"{MAX_RESAMPLE_FRAMES} frames ({len(self)} frames at "
                            f"{self.fps:g} fps), found {fps!r} fps, giving {frames:.4g} frames")
        n_out = max(1, int(round(frames)))
        t = np.arange(n_out) / fps * self.fps           # in input frames
        t = np.clip(t, 0, len(self) - 1)
        i0 = np.floor(t).astype(int)
        i1 = np.minimum(i0 + 1, len(self) - 1)
        w = t - i0
        out = np.empty((n_out, N_JOINTS, 3))
        for a, b in frame_blocks(n_out):         # a block of output frames at a time
            lo, hi = int(i0[a:b].min()), int(i1[a:b].max()) + 1
            q = rot.axis_angle_to_quaternion(self.rotations[lo:hi])
            qi = rot.slerp(q[i0[a:b] - lo], q[i1[a:b] - lo],
                           np.broadcast_to(w[a:b, None], (b - a, N_JOINTS)))
            out[a:b] = rot.quaternion_to_axis_angle(qi)
        root = self.root[i0] * (1 - w)[:, None] + self.root[i1] * w[:, None]
        return Motion(out, root, fps, dict(self.meta))

    def on_ground(self) -> "Motion":
        """Shift vertically so the lowest joint over the whole sequence touches y = 0.
        0 frames: nothing to shift, an (empty) copy."""
        if len(self) == 0:
            return self.copy()
        lowest = self.joints()[..., 1].min()
        root = self.root.copy()
        root[:, 1] -= lowest
        return self.copy(root=root)

    def mirror(self) -> "Motion":
        """Left-right mirror (reflect x): swap partner joints, axis-angle (x, y, z) -> (x, -y, -z).
        Any number of frames, 0 included."""
        r = self.rotations[:, list(MIRROR)] * np.array([1.0, -1.0, -1.0])
        root = self.root * np.array([-1.0, 1.0, 1.0])
        return self.copy(rotations=r, root=root)

    @staticmethod
    def concatenate(motions) -> "Motion":
        """Frames of several motions of one frame rate, one after another (no alignment)."""
        if not hasattr(motions, "__iter__"):                # a single Motion is not iterable
            raise DataError(f"concatenate: expected a list of Motion, found {describe(motions)}")
        motions = list(motions)
        if not motions:
            raise DataError("concatenate: expected at least one Motion, found none")
        for i, m in enumerate(motions):
            if not isinstance(m, Motion):
                raise DataError(f"concatenate: expected Motion objects, found {describe(m)} "
                                f"at position {i}")
        fps = {m.fps for m in motions}
        if len(fps) != 1:
            raise DataError(f"concatenate: expected one frame rate, found {sorted(fps)}")
        return Motion(np.concatenate([m.rotations for m in motions]),
                      np.concatenate([m.root for m in motions]), motions[0].fps,
                      dict(motions[0].meta))


def foot_contacts(joints, fps: float) -> np.ndarray:
    """(T, 24, 3) joints -> (T, 4) float 0/1 contact of FOOT_JOINTS: speed < CONTACT_SPEED.
    The speed of frame t is ||p[t+1] - p[t]|| * fps; the last frame repeats the one before.
    0 frames give (0, 4); 1 frame counts as in contact (no speed to measure)."""
    check_positive("foot_contacts fps", fps, "a positive, finite frame rate")
    joints = np.asarray(joints)
    if joints.ndim != 3 or joints.shape[1] <= max(FOOT_JOINTS) or joints.shape[2] != 3:
        raise DataError(f"foot_contacts joints: expected (T, J, 3) with J > {max(FOOT_JOINTS)}, "
                        f"found shape {joints.shape}")
    feet = joints[:, list(FOOT_JOINTS)]
    check_finite("foot_contacts joints", feet)
    return _contacts_of_feet(feet, fps)


def _contacts_of_feet(feet: np.ndarray, fps: float) -> np.ndarray:
    """(T, 4, 3) foot positions -> (T, 4) 0/1 contacts (see ``foot_contacts``)."""
    if len(feet) < 2:
        return np.ones((len(feet), N_CONTACTS), dtype=np.float64)
    speed = np.linalg.norm(np.diff(feet, axis=0), axis=-1) * fps
    speed = np.concatenate([speed, speed[-1:]], axis=0)
    return (speed < CONTACT_SPEED).astype(np.float64)


class MotionNormalizer:
    """Min-max normaliser of motion vectors to [-1, 1] (scikit-learn shape: ``fit`` -> ``min_``,
    ``max_``). Dimensions that never vary map to 0."""

    def __init__(self, eps: float = 1e-6):
        self.eps = eps

    def fit(self, vectors) -> "MotionNormalizer":
        v = np.concatenate([np.asarray(x, np.float64).reshape(-1, MOTION_DIM)
                            for x in _as_list(vectors)])
        if len(v) == 0:
            raise DataError("MotionNormalizer.fit: expected at least one frame, found none")
        check_finite("MotionNormalizer.fit vectors", v)
        self.min_ = v.min(0).astype(np.float32)
        self.max_ = v.max(0).astype(np.float32)
        return self

    def _scale(self, like):
        """(lo, range, varies) as arrays or tensors like ``like``; ``varies`` is False for the
        dimensions that never vary in the fitted data (range below ``eps``)."""
        span = self.max_ - self.min_
        varies = span >= self.eps
        rng = np.where(varies, span, 1.0).astype(np.float32)
        lo = self.min_
        if hasattr(like, "detach"):
            import torch
            return (torch.as_tensor(lo, dtype=like.dtype, device=like.device),
                    torch.as_tensor(rng, dtype=like.dtype, device=like.device),
                    torch.as_tensor(varies, device=like.device))
        return lo, rng, varies

    def transform(self, x):
        """(..., 151) -> (..., 151) in [-1, 1] over the fitted range; numpy or torch. A dimension
        that never varied maps to 0 whatever its value (a small stray value there would otherwise
        be divided by ~0 and reach the model as a huge input)."""
        lo, rng, varies = self._scale(x)
        y = 2 * (x - lo) / rng - 1
        return y * varies if hasattr(y, "detach") else np.where(varies, y, 0).astype(y.dtype)

    def inverse_transform(self, x):
        """Inverse of ``transform``: a dimension that never varied returns its fitted value."""
        lo, rng, varies = self._scale(x)
        y = (x + 1) / 2 * rng + lo
        if hasattr(y, "detach"):
            import torch
            return torch.where(varies, y, lo)
        return np.where(varies, y, lo).astype(y.dtype)

    def state_dict(self) -> dict:
        return {"min": self.min_.tolist(), "max": self.max_.tolist(), "eps": self.eps}

    @classmethod
    def from_state_dict(cls, state: dict) -> "MotionNormalizer":
        n = cls(eps=float(state.get("eps", 1e-6)))
        n.min_ = np.asarray(state["min"], np.float32)
        n.max_ = np.asarray(state["max"], np.float32)
        if n.min_.shape != (MOTION_DIM,) or n.max_.shape != (MOTION_DIM,):
            raise DataError(f"normaliser: expected {MOTION_DIM} min/max values, "
                            f"found {n.min_.shape}")
        return n

    def save(self, path) -> None:
        from .io_utils import atomic_write_text
        atomic_write_text(path, json.dumps(self.state_dict()))

    @classmethod
    def load(cls, path) -> "MotionNormalizer":
        if not os.path.exists(path):
            raise DataError(f"{path}: normaliser file not found")
        try:
            state = json.loads(open(path).read())
        except json.JSONDecodeError as e:
            raise DataError(f"{path}: expected a JSON normaliser, "
                            f"found invalid JSON ({e})") from None
        return cls.from_state_dict(state)


#: The farthest a root (or joint) may be from the origin, in metres (100 km): a dancer is never
#: that far, and beyond it float32 rendering and the metrics' squared velocities lose or overflow
#: (a root at 9e299 m rendered a blank image and exited 0).
MAX_METRES = 1e5


def check_root_range(name: str, root) -> None:
    """DataError naming ``name`` unless every coordinate of the finite array ``root`` is within
    ``MAX_METRES`` of the origin."""
    if root.size and max(float(root.max()), -float(root.min())) > MAX_METRES:
        largest = max(float(root.max()), -float(root.min()))
        raise DataError(f"{name}: expected positions within {MAX_METRES:g} m of the origin, "
                        f"found {largest:g} m")


def check_axis_angle(name: str, aa) -> None:
    """DataError naming ``name`` unless every axis-angle vector of the finite float array ``aa``
    has a norm that is finite in float64 (below about 1e154 rad): a larger one overflows every
    conversion (to matrices, quaternions, 6D), far from the file or argument it came from."""
    if aa.size == 0:
        return
    if max(float(aa.max()), -float(aa.min())) < 7e153:   # 3 x (7e153)^2 < 1.8e308: finite; no
        return                                           # (T, 24) temporary on the common path
    with np.errstate(over="ignore"):
        largest = np.einsum("...i,...i->...", aa, aa).max()
    if not np.isfinite(largest):
        raise DataError(f"{name}: expected axis-angle vectors of finite norm (below about "
                        f"1e154 rad), found a norm that overflows (largest |entry| "
                        f"{np.abs(aa).max():.3g})")


def frame_blocks(n_frames: int):
    """(start, stop) blocks of ``rotations.BLOCK`` frames covering ``n_frames`` (one empty block
    for 0 frames): whole-song conversions run a block at a time."""
    step = rot.BLOCK
    return [(a, min(n_frames, a + step)) for a in range(0, max(n_frames, 1), step)]


def _float_array(name: str, x) -> np.ndarray:
    """``x`` as float64 (no copy for float64 arrays); DataError for non-numeric input."""
    try:
        a = np.asarray(x)
        if a.dtype.kind not in "biufO":                 # strings, complex, dates
            raise TypeError
        return np.asarray(a, dtype=np.float64)
    except (TypeError, ValueError):
        raise DataError(f"{name}: expected an array of real numbers, found {describe(x)}") from None


def _check_index(name: str, value) -> None:
    """Refuse a frame index that is not an integer (bools too), O(1)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise DataError(f"{name}: expected an integer frame index, found {describe(value)}")


def _as_list(x):
    if isinstance(x, np.ndarray):
        return [x]
    return list(x)
