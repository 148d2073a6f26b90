"""Kinetic features (FID_k, Div_k): 3 numbers per joint, joint-major -> (3 J,) = 72
(66 for 22 joints).

The extractor of fairmotion / aistplusplus_api / Bailando, vectorised over frames and joints
(the evaluation protocol's kinetic features). Symbols, per joint, frames i = 1 .. T-1:

    W_i   = {k = i+m : m in [-2, 2], 1 <= k <= T-1}                  velocity window
    v_i   = sum_{k in W_i} (P[k] - P[k-1]) / (|W_i| dt)                windowed velocity
    KE_h  = 1/(T-1) sum_i ||(v_x, v_z)||^2,   KE_v = 1/(T-1) sum_i v_y^2    (no 1/2, no mass)
    W'_i  = {k = i+m : m in [-2, 2], 1 <= k <= T-2}                  acceleration window
    a_k   = (v2_k - v1_k) / dt,  v2_k = (P[k+1] - P[k]) / dt,
            v1_k = P[k] - P[k-1] / dt      <- the published operator-precedence bug
    EE    = 1/(T-1) sum_{i: W'_i not empty} || mean_{k in W'_i} a_k ||

With the bug, a motionless joint has EE = (1/dt^2 - 1/dt) |P| = 3540 |P| at dt = 1/60: EE measures
distance from the origin, which is why zero start (subtracting the first root position) is part of
the metric. ``protocol="corrected"`` uses ``v1_k = (P[k] - P[k-1]) / dt`` and dt = 1/fps.

Window sums are formed without a loop over frames: displacements telescope
(sum_{k=lo..hi} P[k] - P[k-1] = P[hi] - P[lo-1]) and accelerations are summed as five shifted
slices of a zero-padded array; both agree with the per-frame reference to rounding
(tests/test_metrics_reference.py).
"""
from __future__ import annotations

import numpy as np

from ..errors import check_positive
from .protocols import as_joints, get_protocol, zero_start

#: Half-width of the velocity / acceleration windows (frames), fixed by the protocol.
WINDOW_HALF_WIDTH = 2
#: Kinetic features per joint: horizontal kinetic energy, vertical kinetic energy, EE.
N_PER_JOINT = 3


def velocity_window_bounds(first: int, last: int, T: int) -> tuple[np.ndarray, np.ndarray]:
    """First and last k of the window ``[i-2, i+2] ∩ [first, last]`` for every i = 1 .. T-1."""
    i = np.arange(1, T)
    h = WINDOW_HALF_WIDTH
    return np.maximum(i - h, first), np.minimum(i + h, last)


def _component_first(P: np.ndarray) -> np.ndarray:
    """(T, J, 3) -> contiguous (3, T, J): per-component blocks make the frame arithmetic fast."""
    return np.ascontiguousarray(P.transpose(2, 0, 1))


def kinetic_energy(P: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Horizontal and vertical "kinetic energy" per joint. P: (T, J, 3) -> ((J,), (J,)).

    The window sum of displacements telescopes: sum_{k=lo..hi} (P[k] - P[k-1]) = P[hi] - P[lo-1].
    """
    Q = _component_first(P)
    T = Q.shape[1]
    lo, hi = velocity_window_bounds(1, T - 1, T)
    v = Q[:, hi] - Q[:, lo - 1]
    v /= ((hi - lo + 1) * dt)[None, :, None]                       # v_i, (3, T-1, J)
    v *= v
    ke_h = (v[0] + v[2]).sum(0) / (T - 1.0)                        # KE_h = mean ||(v_x, v_z)||^2
    ke_v = v[1].sum(0) / (T - 1.0)                                 # KE_v = mean v_y^2
    return ke_h, ke_v


def energy_expenditure(P: np.ndarray, dt: float, bug: bool = True) -> np.ndarray:
    """Mean windowed acceleration magnitude per joint (with the published bug if ``bug``).
    P: (T, J, 3) -> (J,)."""
    Q = _component_first(P)
    T, h = Q.shape[1], WINDOW_HALF_WIDTH
    if T < 3:
        return np.zeros(Q.shape[2])                                # every W' is empty
    # a_k for k = 1 .. T-2 stored at column k + h of a zero-padded array, so that the window
    # sum of frame i is the sum of the five columns i .. i + 2h (zeros outside W'_i).
    padded = np.zeros((3, T + 2 * h, Q.shape[2]))
    a = padded[:, 1 + h:T - 1 + h]
    np.subtract(Q[:, 2:], Q[:, 1:-1], out=a)
    a /= dt                                                        # v2_k = (P[k+1] - P[k]) / dt
    v1 = Q[:, 1:-1] - Q[:, :-2] / dt if bug else (Q[:, 1:-1] - Q[:, :-2]) / dt
    a -= v1
    a /= dt                                                        # a_k = (v2_k - v1_k) / dt
    sums = padded[:, 1:T] + padded[:, 2:T + 1]
    for m in range(3, 2 * h + 2):
        sums += padded[:, m:T - 1 + m]
    lo, hi = velocity_window_bounds(1, T - 2, T)                   # T >= 3: no W' is empty
    sums /= (hi - lo + 1)[None, :, None]                           # mean over W'_i
    return np.sqrt(sums[0] ** 2 + sums[1] ** 2 + sums[2] ** 2).sum(0) / (T - 1.0)


def kinetic_features(joints, fps: float = 60, protocol: str = "bailando") -> np.ndarray:
    """Kinetic feature vector of one sequence.

    joints: (T, J, 3) metres, y-up, J = 24 or 22, T >= 2 (velocity needs two frames; with
         T = 2 there is no acceleration and EE is 0, the reference's empty-window value).
    fps: the data's frame rate, a positive finite number; used only by ``protocol="corrected"``
         (the published protocols fix dt = 1/60 s whatever the rate), checked always.
    Returns (3 J,) float64 ``[KE_h(0), KE_v(0), EE(0), KE_h(1), ...]``; zero start applied inside.
    """
    check_positive("kinetic_features fps", fps, "a positive, finite frame rate")
    proto = get_protocol(protocol)
    P = zero_start(as_joints(joints, "joints", min_frames=2), proto)
    dt = proto.kinetic_step(fps)
    ke_h, ke_v = kinetic_energy(P, dt)
    ee = energy_expenditure(P, dt, bug=proto.ee_bug)
    return np.stack([ke_h, ke_v, ee], axis=1).reshape(-1)          # joint-major
