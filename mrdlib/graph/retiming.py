"""Beat-aware retiming of stage 1's dance: a smooth time warp that moves the dance's kinematic
beats onto the music's beats (our addition to Sec. 3.2; the paper retrieves and stitches only).

Retrieval picks clips whose content matches each music window, but nothing puts the clips' own
beats (the moments the body comes to rest: local minima of joint speed, the beats BAS counts) on
the music's beats. On music like the training world's, the contrastive model's windows happen to
line up; on other music they do not, and the dance hits the beats barely more often than chance.

The warp ``s(t)`` maps output time ``t`` to source time ``s`` of the stitched dance. It passes
through anchors ``(b_j, m_i)``: music beat ``b_j`` shows dance beat ``m_i``. The anchors are the
cheapest chain found by dynamic programming over (music beat, dance beat) pairs no further apart
than ``max_drift_s``:

    cost = sum over consecutive anchors  rate_weight * log(r)^2
                                        + skip_music * (music beats between them)
                                        + skip_dance * (dance beats between them)
    with r = (m_i - m_i') / (b_j - b_j')  the playback rate, min_rate <= r <= max_rate,

from the anchor (0, 0) to the anchor (D, D) (D the last frame's time), so the dance keeps its
length and never drifts more than ``max_drift_s`` from the window retrieval chose for it.
Between anchors ``s(t)`` is monotone cubic (PCHIP), so the playback rate changes smoothly.
Rotations are slerped and the root interpolated at the warped times.

Units: seconds; frames at ``fps``. ``B`` music beats, ``M`` dance beats.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .. import rotations as rot
from ..errors import MrdError
from ..motion import Motion, frame_blocks


@dataclass(frozen=True)
class RetimeConfig:
    """Settings of the warp (see the module docstring): seconds and rates (1 = as recorded)."""

    max_drift_s: float = 0.3
    min_rate: float = 0.83
    max_rate: float = 1.2
    rate_weight: float = 4.0
    skip_music: float = 1.0
    skip_dance: float = 0.25
    max_skip: int = 3             #: beats of either kind between two consecutive anchors

    def __post_init__(self):
        if not (0 < self.min_rate <= 1 <= self.max_rate):
            raise MrdError(f"RetimeConfig: expected 0 < min_rate <= 1 <= max_rate, found "
                           f"{self.min_rate} and {self.max_rate}")
        if not self.max_drift_s > 0 or self.max_skip < 0:
            raise MrdError(f"RetimeConfig: expected max_drift_s > 0 and max_skip >= 0, found "
                           f"{self.max_drift_s} and {self.max_skip}")


@dataclass(frozen=True)
class Retiming:
    """A warp: ``anchors_out`` (A,) and ``anchors_src`` (A,) seconds (first (0, 0), last
    (D, D)), ``source_frames`` (T,) the fractional source frame shown at each output frame,
    ``matched`` the number of music beats given a dance beat (of ``n_music_beats``)."""

    anchors_out: np.ndarray
    anchors_src: np.ndarray
    source_frames: np.ndarray
    matched: int
    n_music_beats: int

    @property
    def rates(self) -> np.ndarray:
        """(T-1,) playback rate between consecutive output frames."""
        return np.diff(self.source_frames)


def _candidates(music: np.ndarray, dance: np.ndarray, drift: float) -> list[np.ndarray]:
    """For each music beat, the indices of dance beats within ``drift`` seconds."""
    lo = np.searchsorted(dance, music - drift, side="left")
    hi = np.searchsorted(dance, music + drift, side="right")
    return [np.arange(a, b) for a, b in zip(lo, hi)]


def beat_anchors(music_beats_s, dance_beats_s, duration_s: float,
                 config: RetimeConfig | None = None) -> tuple[np.ndarray, np.ndarray, int]:
    """The cheapest anchor chain: ``(anchors_out (A,), anchors_src (A,), matched)``."""
    cfg = config or RetimeConfig()
    D = float(duration_s)
    b = np.sort(np.asarray(music_beats_s, np.float64).ravel())
    m = np.sort(np.asarray(dance_beats_s, np.float64).ravel())
    b = b[(b > 0) & (b < D)]
    m = m[(m > 0) & (m < D)]
    cand = _candidates(b, m, cfg.max_drift_s)
    log_lo, log_hi = math.log(cfg.min_rate), math.log(cfg.max_rate)

    def step_cost(t0, s0, t1, s1, beats_between, dance_between):
        if t1 <= t0 or s1 <= s0:
            return math.inf
        lr = math.log((s1 - s0) / (t1 - t0))
        if lr < log_lo - 1e-12 or lr > log_hi + 1e-12:
            return math.inf
        return (cfg.rate_weight * lr * lr + cfg.skip_music * beats_between
                + cfg.skip_dance * dance_between)

    # Nodes: (j, i) for each music beat j and dance beat i in cand[j]; node -1 is the start.
    best: list[dict[int, tuple[float, tuple | None]]] = []
    for j in range(len(b)):
        row: dict[int, tuple[float, tuple | None]] = {}
        for i in cand[j]:
            i = int(i)
            # From the start: every earlier music / dance beat skipped.
            c0 = step_cost(0.0, 0.0, b[j], m[i], j, i)
            row[i] = (c0, None)
            for jp in range(max(0, j - cfg.max_skip - 1), j):
                for ip, (cp, _) in best[jp].items():
                    if ip >= i or i - ip - 1 > cfg.max_skip or not math.isfinite(cp):
                        continue
                    c = cp + step_cost(b[jp], m[ip], b[j], m[i], j - jp - 1, i - ip - 1)
                    if c < row[i][0]:
                        row[i] = (c, (jp, ip))
        best.append(row)
    # To the end anchor (D, D): the remaining beats skipped.
    end_cost = step_cost(0.0, 0.0, D, D, len(b), len(m))
    end_from: tuple | None = None
    for j in range(len(b)):
        for i, (c, _) in best[j].items():
            if not math.isfinite(c):
                continue
            ce = c + step_cost(b[j], m[i], D, D, len(b) - j - 1, len(m) - i - 1)
            if ce < end_cost:
                end_cost, end_from = ce, (j, i)
    chain = []
    node = end_from
    while node is not None:
        chain.append(node)
        node = best[node[0]][node[1]][1]
    chain.reverse()
    out = np.array([0.0] + [b[j] for j, _ in chain] + [D])
    src = np.array([0.0] + [m[i] for _, i in chain] + [D])
    return out, src, len(chain)


def warp_frames(anchors_out, anchors_src, n_frames: int, fps: float) -> np.ndarray:
    """(T,) fractional source frames: the monotone cubic through the anchors at ``t / fps``."""
    from scipy.interpolate import PchipInterpolator
    t = np.arange(int(n_frames)) / float(fps)
    if len(anchors_out) < 2 or anchors_out[-1] <= anchors_out[0]:
        return np.arange(int(n_frames), dtype=np.float64)
    s = PchipInterpolator(anchors_out, anchors_src, extrapolate=True)(t)
    return np.clip(s * fps, 0.0, n_frames - 1)


def sample_motion(motion: Motion, source_frames) -> Motion:
    """``motion`` shown at fractional frames (T',): rotations slerped, root interpolated.
    Done a block of ``rotations.BLOCK`` output frames at a time (the quaternions of only the
    frames a block reads): the same values as all frames at once, in memory that does not grow
    with the song."""
    f = np.asarray(source_frames, np.float64)
    L = len(motion)
    if L == 0 or f.ndim != 1 or not np.isfinite(f).all():
        raise MrdError(f"sample_motion: expected a non-empty motion and finite 1-D frames, found "
                       f"{L} frames and frames of shape {f.shape}")
    f = np.clip(f, 0.0, L - 1)
    i0 = np.floor(f).astype(np.int64)
    i1 = np.minimum(i0 + 1, L - 1)
    w = f - i0
    J = motion.rotations.shape[1]
    rotations = np.empty((len(f), J, 3), np.float64)
    root = np.empty((len(f), 3), np.float64)
    for a, b in frame_blocks(len(f)):
        j0, j1, wb = i0[a:b], i1[a:b], w[a:b]
        q0 = rot.axis_angle_to_quaternion(motion.rotations[j0])
        q1 = rot.axis_angle_to_quaternion(motion.rotations[j1])
        qi = rot.slerp(q0, q1, np.broadcast_to(wb[:, None], (b - a, J)))
        rotations[a:b] = rot.quaternion_to_axis_angle(qi)
        root[a:b] = motion.root[j0] * (1 - wb)[:, None] + motion.root[j1] * wb[:, None]
    return Motion(rotations, root, motion.fps)


def dance_beats(motion: Motion, variant: str = "bailando") -> np.ndarray:
    """``mrdlib.metrics.motion_beats(motion.joints(), motion.fps, variant)`` (the same values)
    with the joint speed computed a block of frames at a time: FK of ``rotations.BLOCK + 1``
    frames, never the (T, 24, 3) joints of the whole song."""
    from ..metrics.beats import speed_minima
    from ..skeleton import forward_kinematics
    speed = np.empty(max(len(motion) - 1, 0), np.float64)          # speed[t] = P[t+1] - P[t]
    for a, b in frame_blocks(len(speed)):
        P = forward_kinematics(motion.rotations[a:b + 1], motion.root[a:b + 1])
        speed[a:b] = np.linalg.norm(P[1:] - P[:-1], axis=-1).mean(axis=1)
    return speed_minima(speed, float(motion.fps), variant)


def beat_retime(motion: Motion, music_beats_s, config: RetimeConfig | None = None,
                dance_beats_s=None) -> tuple[Motion, Retiming]:
    """Warp ``motion`` so its kinematic beats land on ``music_beats_s`` -> (motion, Retiming).

    ``dance_beats_s``: the dance's beats (default: the strict local minima of its joint speed,
    ``mrdlib.metrics.motion_beats``, the beats BAS scores). The output has ``len(motion)`` frames.
    """
    T, fps = len(motion), float(motion.fps)
    if T < 2:
        frames = np.zeros(T)
        return motion, Retiming(np.zeros(1), np.zeros(1), frames, 0, 0)
    if dance_beats_s is None:
        dance_beats_s = dance_beats(motion)          # = motion_beats(motion.joints(), fps)
    D = (T - 1) / fps
    out, src, matched = beat_anchors(music_beats_s, dance_beats_s, D, config)
    frames = warp_frames(out, src, T, fps)
    n_music = int(np.sum((np.asarray(music_beats_s) > 0) & (np.asarray(music_beats_s) < D)))
    return sample_motion(motion, frames), Retiming(out, src, frames, matched, n_music)
