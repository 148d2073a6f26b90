"""Physical plausibility: EDGE's Physical Foot Contact score (PFC) and LODGE's foot skating ratio.

PFC (EDGE, Tseng et al. 2023; the evaluation protocol's PFC), on joints at 30 fps, DT = 1/30 s,
y-up::

    a_t   = ||root acceleration_t|| with its upward component clamped at >= 0, / max_t a_t
    v^f_t = horizontal displacement of foot joint f between frames t and t+1 (m per frame)
    PFC   = 10000 * mean_t( min(v^Lankle, v^Ltoe) * min(v^Rankle, v^Rtoe) * a_t ),  t = 1 .. S-2

A sequence that floats with both feet sliding while its root accelerates scores high; a static
pose has no acceleration and scores 0 (decided: ``max_t a_t = 0`` gives 0, not 0/0).

Foot skating ratio (the GMD/LODGE definition): the fraction of frame pairs on which a toe is near
the floor (below 5 cm in both frames) while sliding horizontally faster than 0.5 m/s both at that
frame and on average over a 5-frame window.
"""
from __future__ import annotations

import numpy as np
from scipy.ndimage import uniform_filter1d

from ..errors import DataError, check_positive
from ..skeleton import PFC_FOOT_JOINTS
from .protocols import as_joints, resample_joints

PFC_FPS = 30
PFC_SCALE = 10000.0
UP_AXIS = 1
HORIZONTAL_AXES = (0, 2)
#: LODGE / GMD skating thresholds: toe height (m), horizontal speed (m/s), averaging window
#: (frames).
SKATE_TOES = (10, 11)
SKATE_HEIGHT = 0.05
SKATE_SPEED = 0.5
SKATE_WINDOW = 5


def pfc(joints, fps: float = PFC_FPS) -> float:
    """EDGE's PFC of one sequence (the published table value is the mean over sequences).

    joints: (T, J, 3) metres, y-up, at ``fps`` > 0 (resampled linearly to 30 fps first if
    different); at least 3 frames at 30 fps (an acceleration needs three). Returns a float >= 0.
    """
    check_positive("pfc fps", fps, "a positive, finite frame rate")
    P = as_joints(joints, "joints")
    P = resample_joints(P, fps, PFC_FPS)
    as_joints(P, "joints at 30 fps", min_frames=3)
    dt = 1.0 / PFC_FPS
    root_v = (P[1:, 0] - P[:-1, 0]) / dt                    # (S-1, 3)
    root_a = (root_v[1:] - root_v[:-1]) / dt                # (S-2, 3)
    root_a[:, UP_AXIS] = np.maximum(root_a[:, UP_AXIS], 0)  # pushing up off the floor is allowed
    a = np.linalg.norm(root_a, axis=-1)
    if a.max() == 0:
        return 0.0                                          # static root: no contact violation
    a = a / a.max()
    feet = P[:, list(PFC_FOOT_JOINTS)][..., list(HORIZONTAL_AXES)]   # (S, 4, 2) LA, LT, RA, RT
    foot_v = np.linalg.norm(feet[2:] - feet[1:-1], axis=-1)          # (S-2, 4) metres per frame
    v_left = np.minimum(foot_v[:, 0], foot_v[:, 1])
    v_right = np.minimum(foot_v[:, 2], foot_v[:, 3])
    return float(PFC_SCALE * np.mean(v_left * v_right * a))


def foot_skating_ratio(joints, fps: float = 30, floor: float | None = None) -> float:
    """LODGE's foot skating ratio of one sequence, in [0, 1].

    joints: (T, J, 3) metres, y-up, T >= 2, at ``fps`` > 0. floor: the floor height in metres, a
    finite number; ``None`` takes the lowest joint of the whole sequence (the data need not be on
    y = 0).
    """
    check_positive("foot_skating_ratio fps", fps, "a positive, finite frame rate")
    P = as_joints(joints, "joints", min_frames=2)
    floor = P[..., UP_AXIS].min() if floor is None else _finite_number("floor", floor)
    toes = P[:, list(SKATE_TOES)]                                        # (T, 2, 3)
    speed = np.linalg.norm(np.diff(toes[..., list(HORIZONTAL_AXES)], axis=0), axis=-1) * fps
    speed_avg = uniform_filter1d(speed, size=SKATE_WINDOW, axis=0, mode="constant", origin=0)
    low = toes[..., UP_AXIS] - floor < SKATE_HEIGHT
    contact = low[:-1] & low[1:]                                         # (T-1, 2)
    skating = contact & (speed > SKATE_SPEED) & (speed_avg > SKATE_SPEED)
    return float(skating.any(axis=1).mean())


def _finite_number(name: str, value) -> float:
    """``float(value)`` for a finite real number, else DataError naming ``name`` (O(1))."""
    try:
        out = float(value)
    except (TypeError, ValueError):
        out = None
    if isinstance(value, (str, bytes, bool)) or out is None or not np.isfinite(out):
        raise DataError(f"{name}: expected a finite number of metres (or None), found {value!r}")
    return out
