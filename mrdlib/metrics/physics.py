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

Planted-foot speed (EDGE-style foot-contact consistency): the median horizontal speed of the foot
joints on the frame pairs where they are planted (near the floor, hardly moving vertically); feet
that stay put while on the floor give 0. Below-floor fraction: the fraction of frames on which some
joint sinks more than 2 cm below the floor.
"""
from __future__ import annotations

import numpy as np
from scipy.ndimage import uniform_filter1d

from ..errors import DataError, check_positive
from ..motion import CONTACT_SPEED
from ..skeleton import FOOT_JOINTS, PFC_FOOT_JOINTS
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
#: planted_foot_speed: a foot joint is planted when less than this high (m) above the floor.
PLANT_HEIGHT = 0.05
#: below_floor_fraction: how deep (m) below the floor a joint may go before its frame counts.
FLOOR_DEPTH = 0.02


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


def planted_foot_speed(joints, fps: float, *, height_tol: float = PLANT_HEIGHT,
                       speed_tol: float = CONTACT_SPEED, floor: float | None = None) -> float:
    """Median horizontal speed (m/s) of the feet while planted, a float >= 0: a dance whose feet
    slide while on the floor scores high, one whose feet stay put scores 0.

    joints: (T, J, 3) metres, y-up, T >= 2, at ``fps`` > 0. The feet are ``FOOT_JOINTS`` (both
    ankles and toes); for each of them and each frame pair (t, t+1), with ``h = y - floor``::

        planted  <=>  h[t] < height_tol  and  h[t+1] < height_tol
                      and  |y[t+1] - y[t]| * fps < speed_tol
        speed     =   ||(x, z)[t+1] - (x, z)[t]|| * fps          (horizontal only: y is up)

    Returns the median ``speed`` over all planted (foot joint, frame pair) samples, and 0.0 when
    no foot is ever planted. floor: metres, a finite number; ``None`` takes the lowest foot joint
    of the whole sequence (a foot below the floor counts as near it). height_tol > 0 m (default
    5 cm); speed_tol > 0 m/s (default ``CONTACT_SPEED``, EDGE's 0.01 m per 30 fps frame).
    """
    check_positive("planted_foot_speed fps", fps, "a positive, finite frame rate")
    check_positive("planted_foot_speed height_tol", height_tol, "a positive, finite height in m")
    check_positive("planted_foot_speed speed_tol", speed_tol, "a positive, finite speed in m/s")
    P = as_joints(joints, "joints", min_frames=2)
    feet = P[:, list(FOOT_JOINTS)]                                       # (T, 4, 3)
    y = feet[..., UP_AXIS]
    floor = y.min() if floor is None else _finite_number("floor", floor)
    low = y - floor < height_tol
    still = np.abs(np.diff(y, axis=0)) * fps < speed_tol
    planted = low[:-1] & low[1:] & still                                 # (T-1, 4)
    if not planted.any():
        return 0.0
    speed = np.linalg.norm(np.diff(feet[..., list(HORIZONTAL_AXES)], axis=0), axis=-1) * fps
    return float(np.median(speed[planted]))


def below_floor_fraction(joints, *, floor: float = 0.0, depth: float = FLOOR_DEPTH) -> float:
    """Fraction of frames, in [0, 1], on which some joint is more than ``depth`` m below ``floor``:
    frame t counts when ``min_j y[t, j] < floor - depth`` (strict: a joint exactly ``depth``
    below does not count).

    joints: (T, J, 3) metres, y-up, T >= 1. floor: metres, default 0: the course's motions stand
    on y = 0 (``Motion.on_ground`` shifts a motion so that its lowest joint over the whole
    sequence touches y = 0), so measure a generated dance as it comes out of the model; after
    ``on_ground`` nothing is below 0 and the fraction is 0 by construction. depth >= 0 m (0: any
    joint below the floor counts).
    """
    P = as_joints(joints, "joints")
    floor = _finite_number("floor", floor, "a finite number of metres")
    depth = _finite_number("depth", depth, "a non-negative number of metres")
    if depth < 0:
        raise DataError(f"depth: expected a non-negative number of metres, found {depth!r}")
    return float((P[..., UP_AXIS].min(axis=1) < floor - depth).mean())


def _finite_number(name: str, value, what: str = "a finite number of metres (or None)") -> float:
    """``float(value)`` for a finite real number, else DataError naming ``name`` (O(1))."""
    try:
        out = float(value)
    except (TypeError, ValueError):
        out = None
    if isinstance(value, (str, bytes, bool)) or out is None or not np.isfinite(out):
        raise DataError(f"{name}: expected {what}, found {value!r}")
    return out
