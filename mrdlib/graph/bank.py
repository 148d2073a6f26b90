"""The clip bank: the nodes of the motion graph (MotionRAG-Diff Sec. 3.2), stored as arrays.

A bank cuts every take of a motion database into clips, either fixed windows (``clip_len``
frames, stride = length, so clip ``i + 1`` of a take is the natural successor of clip ``i``) or
beat-aligned windows (``beats_per_clip`` beats each, variable length). For Algorithm 1 it keeps, per
clip, only what the edge test reads: the first frame and the last ``max_tail`` frames of the
**root-relative, heading-normalised** joint positions and velocities. Comparing absolute positions
would forbid almost every transition for dancers who travel.

Structure of arrays (``N`` clips, ``J`` = 24 joints, ``K`` = ``max_tail`` frames, ``E`` embedding):

    take (N,) int   start (N,) int   stop (N,) int        frames [start, stop) of take ``take``
    head_pos, head_vel (N, J, 3) float32                  first frame, metres / metres per second
    tail_pos, tail_vel (N, K, J, 3) float32               last K frames, oldest first
    emb (N, E) float32 or None                            embedding of every clip (L2-normalised)

The source takes (``Motion`` at 30 fps) stay in ``takes`` so the stitcher can copy frames.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Callable, Sequence

import numpy as np

from .. import rotations as rot
from ..errors import DataError
from ..motion import MODEL_FPS, Motion
from ..windows import beat_bounds, bounds_inside

#: Frames of positions/velocities kept at the end of each clip (Algorithm 1's N is at most this).
MAX_TAIL = 8


def heading_normalised_features(motion: Motion) -> tuple[np.ndarray, np.ndarray]:
    """Root-relative, heading-normalised joint positions and velocities of a whole take.

    Per frame ``t`` with root ``r_t`` and yaw ``psi_t`` (heading of the pelvis)::

        p~_t = Ry(psi_t)^T (p_t - [r_t.x, 0, r_t.z])        (height kept)
        v~_t = Ry(psi_t)^T (p_{t+1} - p_{t-1}) * fps / 2    (central differences of global p)

    The velocity is taken on global positions before rotating, so it still holds the body's
    travel (a dancer running forward differs from one standing still) but not its facing.

    Returns ``(pos, vel)``, each (T, J, 3) float64, metres and metres per second.
    """
    joints = motion.joints()                                       # (T, J, 3)
    yaw = rot.heading_angle(rot.axis_angle_to_matrix(motion.rotations[:, 0]))   # (T,)
    inv = np.swapaxes(rot.yaw_matrix(yaw), -1, -2)                 # (T, 3, 3) = Ry^T
    offset = motion.root * np.array([1.0, 0.0, 1.0])               # (T, 3) horizontal root
    pos = np.einsum("tab,tjb->tja", inv, joints - offset[:, None])
    if len(joints) > 1:
        vel_global = np.gradient(joints, axis=0) * motion.fps      # central, one-sided at ends
    else:
        vel_global = np.zeros_like(joints)
    vel = np.einsum("tab,tjb->tja", inv, vel_global)
    return pos, vel


@dataclass
class ClipBank:
    """Clips of a motion database with the arrays Algorithm 1 and the search read (see module doc).

    Build with ``ClipBank.from_motions``; attach embeddings with ``embed`` or ``with_embeddings``.
    """

    takes: list
    take: np.ndarray
    start: np.ndarray
    stop: np.ndarray
    head_pos: np.ndarray
    head_vel: np.ndarray
    tail_pos: np.ndarray
    tail_vel: np.ndarray
    emb: np.ndarray | None = None
    segmentation: str = "fixed"
    clip_len: int = 0                    # nominal clip length in frames (fixed: exact)
    names: tuple = ()
    _vectors: dict = field(default_factory=dict, repr=False, compare=False)

    # ---- construction -------------------------------------------------------------------------
    @classmethod
    def from_motions(cls, motions: Sequence[Motion], clip_len: int = 30, *,
                     stride: int | None = None, beats: Sequence | None = None,
                     beats_per_clip: int = 4, names: Sequence[str] | None = None,
                     fps: float = MODEL_FPS) -> "ClipBank":
        """Cut ``motions`` (any frame rate; resampled to ``fps``) into clips.

        ``clip_len``: frames per clip for fixed windows (at ``fps``). ``beats``: per take, beat
        times in **seconds**; when given, clips are beat-aligned windows of ``beats_per_clip``
        beats and ``clip_len`` is their nominal length (used to embed them).
        """
        motions = list(motions)
        if not motions:
            raise DataError("ClipBank.from_motions: expected at least one Motion, found none")
        if clip_len < 2:
            raise DataError(f"ClipBank.from_motions: expected clip_len >= 2 frames, "
                            f"found {clip_len}")
        if beats is not None and len(beats) != len(motions):
            raise DataError(f"ClipBank.from_motions: expected one beat array per motion "
                            f"({len(motions)}), found {len(beats)}")
        names = tuple(names) if names is not None else tuple(
            str(m.meta.get("name", f"take{i:03d}")) for i, m in enumerate(motions))
        takes, rows = [], []
        for i, m in enumerate(motions):
            if not isinstance(m, Motion):
                raise DataError(f"ClipBank.from_motions: motions[{i}]: expected a Motion, "
                                f"found {type(m).__name__}")
            m = m if m.fps == fps else m.resample(fps)
            takes.append(m)
            if beats is None:
                w = bounds_inside(len(m), clip_len, stride)
            else:
                bf = np.rint(np.asarray(beats[i], dtype=np.float64) * fps)
                w = beat_bounds(bf, len(m), beats_per_clip)
            rows.append(np.column_stack([np.full(len(w), i), w]))
        table = np.concatenate(rows).astype(np.int64) if rows else np.zeros((0, 3), np.int64)
        if len(table) == 0:
            raise DataError(f"ClipBank.from_motions: no clip of {clip_len} frames fits in the "
                            f"{len(motions)} motions (longest has "
                            f"{max(len(t) for t in takes)} frames at {fps} fps)")
        take, start, stop = table[:, 0], table[:, 1], table[:, 2]
        n, k = len(table), MAX_TAIL
        head_pos = np.zeros((n, 24, 3), np.float32)
        head_vel = np.zeros_like(head_pos)
        tail_pos = np.zeros((n, k, 24, 3), np.float32)
        tail_vel = np.zeros_like(tail_pos)
        for t_id, m in enumerate(takes):
            sel = np.flatnonzero(take == t_id)
            if len(sel) == 0:
                continue
            pos, vel = heading_normalised_features(m)
            head_pos[sel], head_vel[sel] = pos[start[sel]], vel[start[sel]]
            # last K frames of each clip, oldest first; clips shorter than K repeat their start
            idx = stop[sel, None] - k + np.arange(k)[None, :]          # (n_t, K)
            idx = np.maximum(idx, start[sel, None])
            tail_pos[sel], tail_vel[sel] = pos[idx], vel[idx]
        return cls(takes=takes, take=take, start=start, stop=stop, head_pos=head_pos,
                   head_vel=head_vel, tail_pos=tail_pos, tail_vel=tail_vel,
                   segmentation="fixed" if beats is None else "beats", clip_len=int(clip_len),
                   names=names)

    # ---- views --------------------------------------------------------------------------------
    def __len__(self) -> int:
        return len(self.take)

    @property
    def lengths(self) -> np.ndarray:
        """(N,) frames per clip."""
        return self.stop - self.start

    def natural_successor(self) -> np.ndarray:
        """(N,) index of the clip that starts where clip i stops in the same take, or -1."""
        key = self.take * (1 << 32) + self.start
        order = np.argsort(key, kind="stable")
        want = self.take * (1 << 32) + self.stop
        pos = np.searchsorted(key[order], want)
        pos = np.minimum(pos, len(key) - 1)
        found = key[order][pos] == want
        return np.where(found, order[pos], -1)

    def clip_motion(self, i: int) -> Motion:
        """Clip ``i`` as a ``Motion`` (frames copied from its take)."""
        return self.takes[int(self.take[i])].crop(int(self.start[i]), int(self.stop[i]))

    def take_vectors(self, t: int) -> np.ndarray:
        """(T, 151) EDGE vector of take ``t`` (computed once, cached)."""
        if t not in self._vectors:
            self._vectors[t] = self.takes[t].to_vector()
        return self._vectors[t]

    def clip_vectors(self, idx=None, length: int | None = None) -> np.ndarray:
        """(n, L, 151) float32 motion vectors of clips ``idx`` (default all), each resampled
        (linearly, per frame) to ``length`` frames (default ``clip_len``) when its own length
        differs: the fixed-size input an embedding model needs."""
        idx = np.arange(len(self)) if idx is None else np.asarray(idx)
        length = self.clip_len if length is None else int(length)
        out = np.zeros((len(idx), length, 151), np.float32)
        for row, i in enumerate(idx):
            v = self.take_vectors(int(self.take[i]))[self.start[i]:self.stop[i]]
            out[row] = v if len(v) == length else resample_frames(v, length)
        return out

    # ---- embeddings ---------------------------------------------------------------------------
    def with_embeddings(self, emb) -> "ClipBank":
        """A copy of the bank whose ``emb`` is ``emb`` (N, E), L2-normalised here."""
        emb = np.asarray(emb, dtype=np.float32)
        if emb.ndim != 2 or len(emb) != len(self):
            raise DataError(f"ClipBank.with_embeddings: expected ({len(self)}, E) embeddings, "
                            f"found shape {emb.shape}")
        return replace(self, emb=l2_normalise(emb))

    def embed(self, motion_fn: Callable[[np.ndarray], np.ndarray], batch: int = 256,
              length: int | None = None) -> "ClipBank":
        """Embed every clip with ``motion_fn((n, L, 151) float32) -> (n, E)`` in batches."""
        parts = [np.asarray(motion_fn(self.clip_vectors(np.arange(s, min(s + batch, len(self))),
                                                       length)))
                 for s in range(0, len(self), batch)]
        return self.with_embeddings(np.concatenate(parts))

    def subset(self, idx) -> "ClipBank":
        """The clips ``idx`` (same takes)."""
        idx = np.asarray(idx)
        return replace(self, take=self.take[idx], start=self.start[idx], stop=self.stop[idx],
                       head_pos=self.head_pos[idx], head_vel=self.head_vel[idx],
                       tail_pos=self.tail_pos[idx], tail_vel=self.tail_vel[idx],
                       emb=None if self.emb is None else self.emb[idx], _vectors=self._vectors)


def l2_normalise(x: np.ndarray, eps: float = 1e-8) -> np.ndarray:
    """Rows divided by their Euclidean norm (zero rows stay zero)."""
    x = np.asarray(x, dtype=np.float32)
    return x / np.maximum(np.linalg.norm(x, axis=-1, keepdims=True), eps)


def resample_frames(x: np.ndarray, n_out: int) -> np.ndarray:
    """Linear resampling of ``x`` (T, ...) along axis 0 to ``n_out`` frames, end points kept."""
    x = np.asarray(x)
    if len(x) == n_out:
        return x.copy()
    if len(x) == 1 or n_out == 1:
        return np.repeat(x[:1], n_out, axis=0)
    t = np.linspace(0.0, len(x) - 1, n_out)
    i0 = np.floor(t).astype(int)
    i1 = np.minimum(i0 + 1, len(x) - 1)
    w = (t - i0).reshape(-1, *([1] * (x.ndim - 1)))
    return (x[i0] * (1 - w) + x[i1] * w).astype(x.dtype)
