"""Edges of the motion graph by the paper's Algorithm 1 (MotionRAG-Diff Sec. 3.2), vectorised.

Map from the paper's symbols to the arrays here, for a transition from clip ``i`` to clip ``j``
(``J`` joints, positions/velocities root-relative and heading-normalised, see ``bank.py``)::

    M_p, M_v   (J, 3)  mean of clip i's last N frames' positions / velocities
    T_p, T_v   (J,)    per-joint thresholds = || last frame of i - M ||, clipped to [floor, cap]
    S_p, S_v   (J,)    per-joint distance between clip i's last frame and clip j's first frame
    edge i -> j        if  #{joints with S_p < T_p and S_v < T_v}  >=  T  (``min_joints``)

The threshold says how much clip i itself moves over its last frames: a clip in fast motion
tolerates a larger jump. The floor keeps a static clip from getting zero thresholds (and no
edges), the cap keeps a wild clip from accepting anything.

Also: the natural successor (next clip of the same take) is always an edge, with zero cost; no
self-edges and no edges into windows of the same take that overlap clip i. Every synthetic edge
gets a continuity cost ``mean_j (S_p/T_p + S_v/T_v) / 2`` (0 = a perfect match, < 1 for joints
that pass), which the search adds to its transition penalty.

The all-pairs test runs in row chunks with numpy (one batched matrix product per chunk), never a
per-pair Python loop (TANGO's loop caps its graph at about 1800 nodes); ``algorithm1_pair`` is the
literal per-pair version, kept for teaching and as the test's reference.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import DataError
from .bank import MAX_TAIL, ClipBank

_EPS = 1e-9   # guards S / T when a floor of 0 leaves a threshold at 0


@dataclass(frozen=True)
class GraphConfig:
    """Algorithm 1's parameters. Distances in metres, speeds in metres per second (30 fps).

    n_mean: N, frames averaged for M_p, M_v (TANGO: about 4).
    min_joints: T, joints that must pass both tests (TANGO: 45 of 55; ~80% of 24 is 19-20).
    pos_floor, pos_cap / vel_floor, vel_cap: bounds of the per-joint thresholds T_p / T_v.
    chunk: rows of the all-pairs test computed at once (memory ~ 24 * chunk * N * 4 bytes;
    small chunks keep the batched product in cache and out of BLAS threading).
    """

    n_mean: int = 4
    min_joints: int = 16
    pos_floor: float = 0.10
    pos_cap: float = 0.25
    vel_floor: float = 0.8
    vel_cap: float = 3.0
    chunk: int = 16

    def __post_init__(self):
        if not 1 <= self.n_mean <= MAX_TAIL:
            raise DataError(f"GraphConfig.n_mean: expected 1..{MAX_TAIL} frames, "
                            f"found {self.n_mean}")
        if not 1 <= self.min_joints <= 24:
            raise DataError(f"GraphConfig.min_joints: expected 1..24 joints, "
                            f"found {self.min_joints}")
        if not (0 <= self.pos_floor <= self.pos_cap and 0 <= self.vel_floor <= self.vel_cap):
            raise DataError("GraphConfig: expected 0 <= floor <= cap for positions and velocities, "
                            f"found pos [{self.pos_floor}, {self.pos_cap}], "
                            f"vel [{self.vel_floor}, {self.vel_cap}]")

    @classmethod
    def tiny(cls) -> "GraphConfig":
        return cls()

    @classmethod
    def paper(cls) -> "GraphConfig":
        # Larger databases have more near matches: a stricter joint count (TANGO's ~80%) and
        # lower floors; a guess to tune on real AIST++/FineDance (report the kept fraction).
        return cls(min_joints=19, pos_floor=0.08, vel_floor=0.7)


@dataclass(frozen=True)
class Edges:
    """Directed edges as arrays sorted by (src, dst): ``src``, ``dst`` (E,) int64 clip indices,
    ``cost`` (E,) float64 continuity cost (0 for natural edges), ``natural`` (E,) bool."""

    src: np.ndarray
    dst: np.ndarray
    cost: np.ndarray
    natural: np.ndarray

    def __len__(self) -> int:
        return len(self.src)

    @classmethod
    def from_arrays(cls, src, dst, cost, natural) -> "Edges":
        src, dst = np.asarray(src, np.int64), np.asarray(dst, np.int64)
        order = np.lexsort((dst, src))
        return cls(src[order], dst[order], np.asarray(cost, np.float64)[order],
                   np.asarray(natural, bool)[order])

    def subset(self, mask) -> "Edges":
        return Edges(self.src[mask], self.dst[mask], self.cost[mask], self.natural[mask])


# ---- the per-clip terms -------------------------------------------------------------------------

def tail_means(bank: ClipBank, n_mean: int) -> tuple[np.ndarray, np.ndarray]:
    """M_p, M_v: (N, J, 3) means of every clip's last ``n_mean`` frames."""
    return (bank.tail_pos[:, -n_mean:].astype(np.float64).mean(axis=1),
            bank.tail_vel[:, -n_mean:].astype(np.float64).mean(axis=1))


def thresholds(bank: ClipBank, config: GraphConfig) -> tuple[np.ndarray, np.ndarray]:
    """T_p, T_v: (N, J) per-joint thresholds = ||last frame - M||, clipped to [floor, cap]."""
    m_p, m_v = tail_means(bank, config.n_mean)
    t_p = np.linalg.norm(bank.tail_pos[:, -1] - m_p, axis=-1)
    t_v = np.linalg.norm(bank.tail_vel[:, -1] - m_v, axis=-1)
    return (np.clip(t_p, config.pos_floor, config.pos_cap),
            np.clip(t_v, config.vel_floor, config.vel_cap))


def forbidden_targets(bank: ClipBank, rows: np.ndarray) -> np.ndarray:
    """(len(rows), N) bool: j overlaps clip i in the same take (self included)."""
    same = bank.take[rows, None] == bank.take[None, :]
    overlap = (bank.start[None, :] < bank.stop[rows, None]) & \
              (bank.start[rows, None] < bank.stop[None, :])
    return same & overlap


# ---- Algorithm 1, literal form (one pair) --------------------------------------------------------

@dataclass(frozen=True)
class PairTest:
    """All of Algorithm 1's quantities for one pair (for notebooks and the reference test)."""

    M_p: np.ndarray
    M_v: np.ndarray
    T_p: np.ndarray
    T_v: np.ndarray
    S_p: np.ndarray
    S_v: np.ndarray
    n_pass: int
    is_edge: bool
    cost: float


def algorithm1_pair(bank: ClipBank, i: int, j: int, config: GraphConfig) -> PairTest:
    """Algorithm 1 for the single transition i -> j, written line by line (no vectorisation).
    Does not apply the same-take rules (see ``forbidden_targets``)."""
    last_p = bank.tail_pos[i, -1].astype(np.float64)               # (J, 3)
    last_v = bank.tail_vel[i, -1].astype(np.float64)
    M_p = bank.tail_pos[i, -config.n_mean:].astype(np.float64).mean(axis=0)
    M_v = bank.tail_vel[i, -config.n_mean:].astype(np.float64).mean(axis=0)
    T_p = np.clip(np.linalg.norm(last_p - M_p, axis=-1), config.pos_floor, config.pos_cap)
    T_v = np.clip(np.linalg.norm(last_v - M_v, axis=-1), config.vel_floor, config.vel_cap)
    S_p = np.linalg.norm(last_p - bank.head_pos[j].astype(np.float64), axis=-1)
    S_v = np.linalg.norm(last_v - bank.head_vel[j].astype(np.float64), axis=-1)
    n_pass = 0
    for k in range(len(T_p)):
        if S_p[k] < T_p[k] and S_v[k] < T_v[k]:
            n_pass += 1
    cost = float(np.mean(S_p / np.maximum(T_p, _EPS) + S_v / np.maximum(T_v, _EPS)) / 2)
    return PairTest(M_p, M_v, T_p, T_v, S_p, S_v, n_pass, n_pass >= config.min_joints, cost)


def pair_loop_edges(bank: ClipBank, config: GraphConfig, rows=None) -> list[tuple[int, int]]:
    """Synthetic edges (i, j) by a literal double loop over pairs: the O(N^2) Python baseline
    (TANGO's way), restricted to source rows ``rows`` if given. Slow on purpose."""
    rows = range(len(bank)) if rows is None else rows
    out = []
    for i in rows:
        bad = forbidden_targets(bank, np.array([i]))[0]
        for j in range(len(bank)):
            if not bad[j] and algorithm1_pair(bank, i, j, config).is_edge:
                out.append((int(i), j))
    return out


# ---- Algorithm 1, vectorised ---------------------------------------------------------------------

def _sq_dist_per_joint(aj: np.ndarray, bj: np.ndarray, b_sq: np.ndarray) -> np.ndarray:
    """(J, C, 3), (J, 3, N), (J, N) -> (J, C, N) squared distances per joint,
    ``||a - b||^2 = |a|^2 + |b|^2 - 2 a.b``: one batched matrix product per chunk (float32 on
    centred features, which keeps the rounding far below the thresholds' squares)."""
    d = np.matmul(aj, bj)                                           # (J, C, N)
    d *= -2.0
    d += np.einsum("jck,jck->jc", aj, aj)[:, :, None]
    d += b_sq[:, None, :]
    return d


def _centred(x: np.ndarray, centre: np.ndarray) -> np.ndarray:
    return (x.astype(np.float64) - centre).astype(np.float32)


def synthetic_edges(bank: ClipBank,
                    config: GraphConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """All pairs that pass Algorithm 1, same-take overlaps excluded, in row chunks of numpy.
    Returns ``(src, dst, cost)`` with the continuity cost of each edge (from the same float32
    distances; ``continuity_cost`` recomputes it in float64)."""
    t_p, t_v = thresholds(bank, config)                              # (N, J)
    heads = {}
    for name, last, head in (("p", bank.tail_pos[:, -1], bank.head_pos),
                             ("v", bank.tail_vel[:, -1], bank.head_vel)):
        centre = head.astype(np.float64).mean(axis=0)                # (J, 3) per-joint centre
        a = _centred(last, centre).transpose(1, 0, 2)                # (J, N, 3)
        b = np.ascontiguousarray(_centred(head, centre).transpose(1, 2, 0))   # (J, 3, N)
        heads[name] = (np.ascontiguousarray(a), b, np.einsum("jkn,jkn->jn", b, b))
    tp2 = (t_p.T ** 2).astype(np.float32)                            # (J, N)  T_p^2
    tv2 = (t_v.T ** 2).astype(np.float32)                            # (J, N)  T_v^2
    ap, bp, bp2 = heads["p"]
    av, bv, bv2 = heads["v"]
    n = len(bank)
    srcs, dsts, costs = [], [], []
    for s in range(0, n, config.chunk):
        e = min(s + config.chunk, n)
        rows = np.arange(s, e)
        dp2 = _sq_dist_per_joint(ap[:, s:e], bp, bp2)                 # (J, C, N)  S_p^2
        dv2 = _sq_dist_per_joint(av[:, s:e], bv, bv2)                 # (J, C, N)  S_v^2
        ok = dp2 < tp2[:, s:e, None]
        ok &= dv2 < tv2[:, s:e, None]
        count = np.zeros(ok.shape[1:], np.uint8)                                 # (C, N)
        for j in range(len(ok)):
            count += ok[j]
        passed = (count >= config.min_joints) & ~forbidden_targets(bank, rows)
        r, c = np.nonzero(passed)
        srcs.append(rows[r])
        dsts.append(c)
        # continuity cost of the passing pairs from the same squared distances, (J, n_pass)
        s_p = np.sqrt(np.maximum(dp2[:, r, c], 0)) / np.maximum(t_p[rows[r]].T, _EPS)
        s_v = np.sqrt(np.maximum(dv2[:, r, c], 0)) / np.maximum(t_v[rows[r]].T, _EPS)
        costs.append((s_p + s_v).mean(axis=0) / 2)
    return (np.concatenate(srcs).astype(np.int64), np.concatenate(dsts).astype(np.int64),
            np.concatenate(costs))


def continuity_cost(bank: ClipBank, config: GraphConfig, src, dst, thr=None) -> np.ndarray:
    """(E,) ``mean_j (S_p/T_p + S_v/T_v) / 2`` for the given pairs (computed directly)."""
    t_p, t_v = thresholds(bank, config) if thr is None else thr
    s_p = np.linalg.norm(bank.tail_pos[src, -1].astype(np.float64) - bank.head_pos[dst], axis=-1)
    s_v = np.linalg.norm(bank.tail_vel[src, -1].astype(np.float64) - bank.head_vel[dst], axis=-1)
    return np.mean(s_p / np.maximum(t_p[src], _EPS) + s_v / np.maximum(t_v[src], _EPS), axis=-1) / 2


def build_edges(bank: ClipBank, config: GraphConfig | None = None) -> Edges:
    """Natural successor edges (cost 0) plus Algorithm 1's synthetic edges (continuity cost)."""
    config = config or GraphConfig()
    src, dst, cost = synthetic_edges(bank, config)
    succ = bank.natural_successor()
    nat_src = np.flatnonzero(succ >= 0)
    nat_dst = succ[nat_src]
    keep = succ[src] != dst         # a natural successor that also passes is kept once, as natural
    src, dst, cost = src[keep], dst[keep], cost[keep]
    return Edges.from_arrays(np.concatenate([src, nat_src]), np.concatenate([dst, nat_dst]),
                             np.concatenate([cost, np.zeros(len(nat_src))]),
                             np.concatenate([np.zeros(len(src), bool),
                                             np.ones(len(nat_src), bool)]))
