"""Feature protocols and input checks shared by the metric modules.

The published numbers (Bailando, Lodge, MotionRAG-Diff) come from one feature-extractor lineage
(fairmotion -> aistplusplus_api -> Bailando -> LODGE) and carry its quirks: fixed time steps of
1/60 s (kinetic) and 1/120 s (geometric) whatever the data's frame rate, and an operator-precedence
bug in the "energy expenditure" feature. ``bailando`` reproduces them (comparable with the tables);
``lodge`` adds LODGE's FineDance step (joints made root-relative per frame); ``corrected`` uses the
data's real frame time and the fixed formula, and is **not comparable** with any published number.
The module docstrings of ``mrdlib.metrics`` spell out each metric's formula.

Shapes: ``T`` frames, ``J`` joints (24 SMPL or 22 FineDance body), ``3`` = (x, y, z) metres, y-up.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import DataError, check_positive, describe

#: The largest joint coordinate the metrics take (100 km): squares of larger velocities overflow
#: (pfc on 1e300 returned NaN).
from ..motion import MAX_METRES  # noqa: F401  (named once, in motion)

#: Joint counts the protocol knows: SMPL (AIST++) and FineDance's 22-joint body.
SUPPORTED_JOINTS = (22, 24)


class MetricWarning(UserWarning):
    """A metric was computed on degenerate input and took its documented fallback value."""


@dataclass(frozen=True)
class FeatureProtocol:
    """How kinetic and geometric features are computed.

    kinetic_dt / geometric_dt: fixed frame time in seconds, or ``None`` for the data's ``1/fps``.
    ee_bug: reproduce ``v1 = P[k] - P[k-1] / dt`` in the energy-expenditure feature.
    root_relative: after zero start, make joints 1.. relative to the root per frame (LODGE).
    native_fps: the frame rate the protocol's sets are built at (30 fps output is resampled to it).
    """

    name: str
    kinetic_dt: float | None
    geometric_dt: float | None
    ee_bug: bool
    root_relative: bool
    native_fps: float
    comparable: bool
    description: str

    def kinetic_step(self, fps: float) -> float:
        return self.kinetic_dt if self.kinetic_dt is not None else 1.0 / fps

    def geometric_step(self, fps: float) -> float:
        return self.geometric_dt if self.geometric_dt is not None else 1.0 / fps

    @property
    def label(self) -> str:
        """A one-line label for tables: says whether the numbers compare with published ones."""
        note = "comparable with published tables" if self.comparable else \
            "NOT comparable with published tables"
        return f"protocol={self.name} ({note})"


PROTOCOLS = {
    "bailando": FeatureProtocol(
        "bailando", kinetic_dt=1 / 60, geometric_dt=1 / 120, ee_bug=True, root_relative=False,
        native_fps=60, comparable=True,
        description="AIST++ as in Bailando: dt 1/60 and 1/120 fixed, energy-expenditure bug kept"),
    "lodge": FeatureProtocol(
        "lodge", kinetic_dt=1 / 60, geometric_dt=1 / 120, ee_bug=True, root_relative=True,
        native_fps=30, comparable=True,
        description="FineDance as in LODGE: bailando's features on 30 fps data, joints 1.. "
                    "root-relative per frame after zero start"),
    "corrected": FeatureProtocol(
        "corrected", kinetic_dt=None, geometric_dt=None, ee_bug=False, root_relative=False,
        native_fps=60, comparable=False,
        description="physically corrected (dt = 1/fps, fixed acceleration); NOT comparable"),
}


def get_protocol(protocol) -> FeatureProtocol:
    """The ``FeatureProtocol`` named ``protocol`` (or ``protocol`` itself if it is one)."""
    if isinstance(protocol, FeatureProtocol):
        return protocol
    try:
        return PROTOCOLS[protocol]
    except (KeyError, TypeError):
        raise DataError(f"protocol: expected one of {tuple(PROTOCOLS)}, "
                        f"found {protocol!r}") from None




def as_joints(joints, name: str = "joints", min_frames: int = 1) -> np.ndarray:
    """Validate one sequence of joint positions and return it as a float64 (T, J, 3) array.

    Accepts numpy, torch (detached) or a ``Motion`` (its FK joints). Raises ``DataError`` naming
    ``name`` for a wrong shape, an unsupported joint count, too few frames, or NaN/inf.
    """
    if hasattr(joints, "joints") and callable(joints.joints):  # a Motion
        joints = joints.joints()
    if hasattr(joints, "detach"):
        joints = joints.detach().cpu().numpy()
    try:
        a = np.asarray(joints, dtype=np.float64)
    except (TypeError, ValueError):
        raise DataError(f"{name}: expected joint positions of shape (T, J, 3) in metres, found "
                        f"{describe(joints)}") from None
    if a.ndim != 3 or a.shape[2] != 3 or a.shape[1] not in SUPPORTED_JOINTS:
        raise DataError(f"{name}: expected joint positions of shape (T, J, 3) with J in "
                        f"{SUPPORTED_JOINTS}, found shape {a.shape}")
    if a.shape[0] < min_frames:
        raise DataError(f"{name}: expected at least {min_frames} "
                        f"{'frame' if min_frames == 1 else 'frames'}, found {a.shape[0]}")
    if not np.isfinite(a).all():
        bad = int((~np.isfinite(a)).sum())
        raise DataError(f"{name}: expected finite joint positions, found {bad} NaN/inf values "
                        f"of {a.size}")
    largest = float(np.abs(a).max()) if a.size else 0.0
    if largest > MAX_METRES:
        raise DataError(f"{name}: expected joint positions within {MAX_METRES:g} m of the "
                        f"origin, found {largest:g} m")
    return a


def as_joint_list(sequences, name: str, min_frames: int = 1) -> list[np.ndarray]:
    """Validate a list of (T_i, J, 3) sequences (lengths may differ, J may not)."""
    if hasattr(sequences, "shape") and len(getattr(sequences, "shape")) == 3:
        raise DataError(f"{name}: expected a list of (T, J, 3) sequences, found one array of shape "
                        f"{tuple(sequences.shape)} (wrap it in a list)")
    seqs = [as_joints(s, f"{name}[{i}]", min_frames) for i, s in enumerate(sequences)]
    if not seqs:
        raise DataError(f"{name}: expected at least one sequence, found none")
    counts = sorted({s.shape[1] for s in seqs})
    if len(counts) > 1:
        raise DataError(f"{name}: expected one joint count for all sequences, found {counts}")
    return seqs


def zero_start(joints: np.ndarray, protocol: FeatureProtocol) -> np.ndarray:
    """Zero start (the evaluation protocol): ``P - P[0, root]`` on all axes; for ``lodge`` then
    joints 1.. relative to the root of their own frame. Returns a new (T, J, 3) array."""
    T, J, _ = joints.shape
    # the same as joints - joints[0:1, 0:1, :], flattened so numpy's inner loop is long
    p = (joints.reshape(T, J * 3) - np.tile(joints[0, 0], J)).reshape(T, J, 3)
    if protocol.root_relative:
        p[:, 1:] = p[:, 1:] - p[:, 0:1]
    return p


def resample_joints(joints: np.ndarray, fps: float, target_fps: float) -> np.ndarray:
    """Linear resampling of joint positions in time, keeping the duration: output frame k sits at
    time k / target_fps for k < round(T * target_fps / fps). (T, J, 3) -> (T', J, 3)."""
    check_positive("fps", fps)
    check_positive("target_fps", target_fps)
    if fps == target_fps:
        return joints
    T = len(joints)
    n_out = max(1, int(round(T * target_fps / fps)))
    t = np.clip(np.arange(n_out) * (fps / target_fps), 0, T - 1)   # in input frames
    i0 = np.floor(t).astype(int)
    i1 = np.minimum(i0 + 1, T - 1)
    w = (t - i0)[:, None, None]
    return joints[i0] * (1 - w) + joints[i1] * w
