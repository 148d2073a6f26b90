"""Foot contact after stage 2 (ours; the paper's stage 2 has no clean-up): keep the feet stage 1
planted where they were, and above the floor.

A few denoising steps leave small frame-to-frame changes in the legs; on a planted foot they read
as sliding (EDGE's foot-contact consistency, ``metrics.planted_foot_speed``). The reference is
stage 1's ``motion_mg``, whose clips were recorded with real contacts: where a foot joint of
``motion_mg`` is planted (near the floor and slow: ``metrics.physics`` rules), the refined dance's
root is moved horizontally by the opposite of that joint's horizontal step,

    root[t] <- root[t] - sum_{s <= t} mean_{c planted at s} ( p_c[s] - p_c[s-1] )_xz

so planted feet stay put and the body's path bends by the accumulated correction (the standard
root-only skate clean-up; legs are not re-solved by IK). Then every frame whose lowest joint lies
below the floor is lifted by that depth (ground penetration). Units: metres, frames at ``fps``.
"""
from __future__ import annotations

import numpy as np

from ..motion import CONTACT_SPEED, Motion
from ..skeleton import FOOT_JOINTS

PLANT_HEIGHT = 0.05          #: metres above the floor a planted foot joint may be


def planted_mask(joints: np.ndarray, fps: float, *, floor: float | None = None,
                 height: float = PLANT_HEIGHT, speed: float = CONTACT_SPEED) -> np.ndarray:
    """(T, F) bool: foot joint f planted between frames t-1 and t (both near the floor, and its
    speed below ``speed`` m/s); row 0 is False. joints (T, 24, 3), y up."""
    feet = np.asarray(joints)[:, list(FOOT_JOINTS)]                    # (T, F, 3)
    floor = float(feet[..., 1].min()) if floor is None else float(floor)
    low = feet[..., 1] - floor < height
    step = np.linalg.norm(np.diff(feet, axis=0), axis=-1) * fps        # (T-1, F)
    mask = np.zeros(low.shape, bool)
    mask[1:] = low[1:] & low[:-1] & (step < speed)
    return mask


def plant_feet(motion: Motion, reference: Motion, *, floor: float = 0.0) -> Motion:
    """``motion`` with the feet ``reference`` plants kept in place and no joint below ``floor``.

    motion, reference: the same number of frames at the same fps (stage 2 and stage 1)."""
    from ..errors import DataError
    if len(motion) != len(reference) or motion.fps != reference.fps:
        raise DataError(f"plant_feet: expected two motions of one length and fps, found "
                        f"{len(motion)} frames at {motion.fps} and {len(reference)} at "
                        f"{reference.fps}")
    if len(motion) < 2:
        return motion
    fps = float(motion.fps)
    planted = planted_mask(reference.joints(), fps, floor=floor)       # (T, F)
    joints = motion.joints()
    feet = joints[:, list(FOOT_JOINTS)]
    step = np.zeros((len(motion), 2))
    d = np.diff(feet[:, :, [0, 2]], axis=0)                            # (T-1, F, 2)
    n = planted[1:].sum(axis=1)                                        # (T-1,)
    has = n > 0
    step[1:][has] = (d * planted[1:, :, None]).sum(axis=1)[has] / n[has, None]
    root = motion.root.copy()
    root[:, [0, 2]] -= np.cumsum(step, axis=0)
    lowest = joints[..., 1].min(axis=1)                                # (T,)
    root[:, 1] += np.maximum(floor - lowest, 0.0)
    meta = dict(motion.meta)
    meta["feet_planted"] = True
    return Motion(motion.rotations, root, motion.fps, meta=meta)
