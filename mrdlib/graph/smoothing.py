"""Stitching retrieved clips into one motion: root alignment and joint-angle smoothing
(MotionRAG-Diff Sec. 3.2, "joint-angle smoothing"; the blending follows GVR / inertialisation).

At every **synthetic** seam (an edge of the graph that is not the natural successor):

1. *Root alignment.* The next clip is turned about the up axis so its heading continues the
   previous clip's, and moved horizontally so its first root position is the previous clip's last
   one plus its last horizontal step. Its height is kept.
2. *Joint-angle smoothing* of the local rotations (root orientation included), over
   ``blend_s`` (about 0.2 s), selectable:

   - ``"offset"`` (inertialisation-like): ``q'_k = slerp(1, d, w_k) q_k`` with the offset
     ``d = q_pred q_first^-1`` where ``q_pred`` continues the previous clip one frame at its last
     angular velocity; ``w_k`` falls from 1 to 0 by smoothstep over the window;
   - ``"crossfade"``: ``q'_k = slerp(q_ext_k, q_k, s_k)`` from the previous clip extrapolated at
     constant angular velocity to the next clip, ``s_k`` rising by smoothstep;
   - ``"none"``: alignment only.

   The root height gets the same treatment (an additive offset / a linear crossfade).

Natural seams (consecutive clips of one take) are copied untouched: the clip gets the same rigid
root transform as the clip before it, so the original frames join exactly as recorded.

``seam_roughness`` measures the result: the largest joint velocity change (second difference of
FK positions, metres per frame^2) at each seam against the 99th percentile of the same quantity
inside clips.

Glossary: ``T`` frames, ``J`` = 24 joints, ``L`` frames of one clip, ``n`` blend frames.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import rotations as rot
from ..errors import MrdError
from ..motion import MODEL_FPS, Motion

METHODS = ("offset", "crossfade", "none")


@dataclass(frozen=True)
class SmoothingConfig:
    """``method`` one of METHODS; ``blend_s`` the smoothing window in seconds; ``align_root``."""

    method: str = "offset"
    blend_s: float = 0.2
    align_root: bool = True

    def __post_init__(self):
        if self.method not in METHODS:
            raise MrdError(f"SmoothingConfig.method: expected one of {METHODS}, "
                           f"found {self.method!r}")
        if not self.blend_s >= 0:
            raise MrdError(f"SmoothingConfig.blend_s: expected >= 0 seconds, found {self.blend_s}")

    @classmethod
    def tiny(cls) -> "SmoothingConfig":
        return cls()

    @classmethod
    def paper(cls) -> "SmoothingConfig":
        return cls()

    def blend_frames(self, fps: float) -> int:
        return int(round(self.blend_s * fps))


@dataclass(frozen=True)
class StitchResult:
    """The stitched ``motion``, the first frame of every clip ``starts`` (S,), and per boundary
    whether it was ``natural`` (S,) (the first entry, the start of the motion, is True)."""

    motion: Motion
    starts: np.ndarray
    natural: np.ndarray

    @property
    def seams(self) -> np.ndarray:
        """First frames of clips entered by a synthetic edge."""
        return self.starts[~self.natural]


def smoothstep(x):
    """3x^2 - 2x^3 on [0, 1] (clipped): 0 -> 0, 1 -> 1, zero slope at both ends."""
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3 - 2 * x)


# ---- step 1: root alignment ---------------------------------------------------------------------

@dataclass(frozen=True)
class RootTransform:
    """x' = Ry(yaw) (x - pivot) + target on horizontal positions (y untouched); yaw also turns the
    root orientation. Identity: yaw 0, pivot = target = 0."""

    yaw: float = 0.0
    pivot: tuple = (0.0, 0.0, 0.0)
    target: tuple = (0.0, 0.0, 0.0)

    def apply(self, rotations: np.ndarray, root: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self.yaw == 0.0 and self.pivot == self.target:      # identity: copy bit for bit
            return rotations.copy(), root.copy()
        ry = rot.yaw_matrix(np.float64(self.yaw))
        flat = np.array([1.0, 0.0, 1.0])
        new_root = (root - np.asarray(self.pivot) * flat) @ ry.T * flat + \
            np.asarray(self.target) * flat + root * np.array([0.0, 1.0, 0.0])
        r0 = ry @ rot.axis_angle_to_matrix(rotations[:, 0])
        new_rot = rotations.copy()
        new_rot[:, 0] = rot.matrix_to_axis_angle(r0)
        return new_rot, new_root


def alignment_to(prev_rot: np.ndarray, prev_root: np.ndarray, nxt_rot: np.ndarray,
                 nxt_root: np.ndarray) -> RootTransform:
    """The transform that makes the next clip continue the previous one: heading of the previous
    last frame, horizontal position = previous last + its last horizontal step."""
    yaw_prev = rot.heading_angle(rot.axis_angle_to_matrix(prev_rot[-1, 0]))
    yaw_next = rot.heading_angle(rot.axis_angle_to_matrix(nxt_rot[0, 0]))
    step = prev_root[-1] - prev_root[-2] if len(prev_root) > 1 else np.zeros(3)
    return RootTransform(float(yaw_prev - yaw_next), tuple(nxt_root[0]),
                         tuple(prev_root[-1] + step))


# ---- step 2: joint-angle smoothing --------------------------------------------------------------

def _q(aa):
    return rot.axis_angle_to_quaternion(aa)


def _angular_step(prev_q: np.ndarray) -> np.ndarray:
    """(J, 4) last per-frame rotation step ``q_{L-2}^-1 q_{L-1}`` of the previous clip."""
    if len(prev_q) < 2:
        return np.broadcast_to(np.array([1.0, 0, 0, 0]), prev_q.shape[1:]).copy()
    return rot.quaternion_multiply(rot.quaternion_conjugate(prev_q[-2]), prev_q[-1])


def _power(q: np.ndarray, w) -> np.ndarray:
    """q^w for unit quaternions (..., 4), w broadcastable to (...,): slerp(identity, q, w)."""
    ident = np.zeros_like(q)
    ident[..., 0] = 1.0
    return rot.slerp(ident, q, w)


def smooth_offset(prev_rot, prev_root, nxt_rot, nxt_root, n: int):
    """Decaying-offset smoothing of the next clip's first ``n`` frames (see module doc)."""
    n = min(n, len(nxt_rot))
    if n == 0:
        return nxt_rot, nxt_root
    pq, nq = _q(prev_rot), _q(nxt_rot[:n])                              # (L, J, 4), (n, J, 4)
    q_pred = rot.quaternion_multiply(pq[-1], _angular_step(pq))         # (J, 4)
    d = rot.quaternion_multiply(q_pred, rot.quaternion_conjugate(nq[0]))
    w = 1.0 - smoothstep(np.arange(n) / n)                              # (n,) 1 -> 0
    out_q = rot.quaternion_multiply(_power(np.broadcast_to(d, nq.shape), w[:, None]), nq)
    rot_out, root_out = nxt_rot.copy(), nxt_root.copy()
    rot_out[:n] = rot.quaternion_to_axis_angle(out_q)
    y_pred = prev_root[-1, 1] + (prev_root[-1, 1] - prev_root[-2, 1] if len(prev_root) > 1 else 0.0)
    root_out[:n, 1] += (y_pred - nxt_root[0, 1]) * w
    return rot_out, root_out


def smooth_crossfade(prev_rot, prev_root, nxt_rot, nxt_root, n: int):
    """Slerp crossfade from the previous clip continued at constant angular velocity into the
    next clip's first ``n`` frames (see module doc)."""
    n = min(n, len(nxt_rot))
    if n == 0:
        return nxt_rot, nxt_root
    pq, nq = _q(prev_rot), _q(nxt_rot[:n])
    step_aa = rot.quaternion_to_axis_angle(_angular_step(pq))           # (J, 3)
    k = np.arange(1, n + 1)[:, None, None]                              # frames after the seam
    ext = rot.quaternion_multiply(np.broadcast_to(pq[-1], nq.shape), _q(step_aa[None] * k))
    s = smoothstep(np.arange(1, n + 1) / (n + 1))                       # (n,) 0 -> 1
    out_q = rot.slerp(ext, nq, np.broadcast_to(s[:, None], nq.shape[:2]))
    rot_out, root_out = nxt_rot.copy(), nxt_root.copy()
    rot_out[:n] = rot.quaternion_to_axis_angle(out_q)
    dy = prev_root[-1, 1] - prev_root[-2, 1] if len(prev_root) > 1 else 0.0
    y_ext = prev_root[-1, 1] + dy * k[:, 0, 0]
    root_out[:n, 1] = (1 - s) * y_ext + s * nxt_root[:n, 1]
    return rot_out, root_out


# ---- the stitcher -------------------------------------------------------------------------------

def stitch(segments, natural, fps: float = MODEL_FPS,
           config: SmoothingConfig | None = None) -> StitchResult:
    """Join clips into one Motion.

    segments: list of ``Motion`` or ``(rotations (L, 24, 3), root (L, 3))``.
    natural: (S,) bool, ``natural[k]`` says segment k continues segment k-1 in its take
             (``natural[0]`` is ignored).
    """
    segments = list(segments)
    lengths = [len(s.rotations) if isinstance(s, Motion) else len(s[0]) for s in segments]
    return stitch_stream(iter(segments), lengths, natural, fps, config)


def _segment_arrays(s) -> tuple[np.ndarray, np.ndarray]:
    if isinstance(s, Motion):
        return np.asarray(s.rotations), np.asarray(s.root)
    return np.asarray(s[0], np.float64), np.asarray(s[1], np.float64)


def stitch_stream(segments, lengths, natural, fps: float = MODEL_FPS,
                  config: SmoothingConfig | None = None) -> StitchResult:
    """``stitch`` of segments made one at a time: ``segments`` an iterable (e.g. a generator)
    of ``Motion`` or ``(rotations, root)`` of ``lengths`` (S,) frames. Each segment is aligned,
    smoothed and written into the one output array as it comes, so memory holds the output and
    one segment, not every segment and a concatenated copy (the same bytes as ``stitch``)."""
    config = config or SmoothingConfig()
    lengths = np.asarray(lengths, np.int64)
    natural = np.asarray(natural, bool).copy()
    if len(lengths) == 0 or len(natural) != len(lengths):
        raise MrdError(f"stitch: expected >= 1 segments and one natural flag per segment, found "
                       f"{len(lengths)} segments and {len(natural)} flags")
    natural[0] = True
    n_blend = config.blend_frames(fps)
    starts = np.zeros(len(lengths), np.int64)
    starts[1:] = np.cumsum(lengths[:-1])
    total = int(lengths.sum())
    out_rot = out_root = None
    transform = RootTransform()
    k, end = -1, 0
    for k, seg in enumerate(segments):
        if k >= len(lengths):
            raise MrdError(f"stitch: expected {len(lengths)} segments, found more")
        r, p = _segment_arrays(seg)
        if len(r) != lengths[k] or len(p) != lengths[k]:
            raise MrdError(f"stitch: segment {k}: expected {lengths[k]} frames, found "
                           f"{len(r)} rotations and {len(p)} root positions")
        if k > 0 and not natural[k]:
            prev = slice(int(starts[k - 1]), end)
            prev_r, prev_p = out_rot[prev], out_root[prev]
            if config.align_root:
                transform = alignment_to(prev_r, prev_p, r, p)
            r, p = transform.apply(r, p)
            if config.method == "offset":
                r, p = smooth_offset(prev_r, prev_p, r, p, n_blend)
            elif config.method == "crossfade":
                r, p = smooth_crossfade(prev_r, prev_p, r, p, n_blend)
        elif k > 0:
            r, p = transform.apply(r, p)  # the previous clip's transform: the seam is as recorded
        if out_rot is None:                                  # segments are float64 here
            out_rot = np.empty((total,) + r.shape[1:], np.float64)
            out_root = np.empty((total,) + p.shape[1:], np.float64)
        end = int(starts[k]) + len(r)
        out_rot[starts[k]:end] = r
        out_root[starts[k]:end] = p
    if k + 1 != len(lengths):
        raise MrdError(f"stitch: expected {len(lengths)} segments, found {k + 1}")
    motion = Motion(out_rot, out_root, fps)
    return StitchResult(motion, starts, natural)


# ---- the seam measure ---------------------------------------------------------------------------

@dataclass(frozen=True)
class SeamReport:
    """``seam_values`` (S,) largest joint velocity change around each seam (m / frame^2);
    ``inside_p99`` the 99th percentile inside clips; ``ratio_mean`` = mean(seam) / p99,
    ``ratio_max`` = max(seam) / p99."""

    seam_values: np.ndarray
    inside_p99: float
    ratio_mean: float
    ratio_max: float


def velocity_change(joints) -> np.ndarray:
    """(T, J, 3) -> (T,) largest per-joint ``||v_t - v_{t-1}||`` with ``v_t = p_{t+1} - p_t``,
    centred on frame t (0 at both ends)."""
    p = np.asarray(joints, np.float64)
    out = np.zeros(len(p))
    if len(p) >= 3:
        out[1:-1] = np.linalg.norm(p[2:] - 2 * p[1:-1] + p[:-2], axis=-1).max(axis=-1)
    return out


def seam_roughness(joints, seams, window: int = 0) -> SeamReport:
    """Compare velocity changes at ``seams`` (first frames of clips entered by a synthetic edge)
    with those inside clips. A seam's value is the maximum over centres ``s-1 .. s+window``
    (``window`` = blend frames: smoothing moves the jump into that span); frames within that span
    of any seam are left out of the inside statistic."""
    a = velocity_change(joints)
    seams = np.asarray(seams, np.int64)
    near = np.zeros(len(a), bool)
    vals = []
    for s in seams:
        lo, hi = max(s - 1, 1), min(s + window, len(a) - 2)
        if hi >= lo:
            vals.append(a[lo:hi + 1].max())
        near[max(s - 2, 0):min(s + window + 2, len(a))] = True
    inside = a[1:-1][~near[1:-1]]
    p99 = float(np.percentile(inside, 99)) if len(inside) else float("nan")
    vals = np.asarray(vals)
    if len(vals) == 0 or not p99 > 0:
        return SeamReport(vals, p99, float("nan"), float("nan"))
    return SeamReport(vals, p99, float(vals.mean() / p99), float(vals.max() / p99))
