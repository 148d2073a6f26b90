"""Dance of the synthetic dance world: key poses on the beat grid, planted feet, dancer habits.

A style's *moves* are bars of key poses (joint-angle offsets from a dancer's neutral stance) placed
on the musical grid, ``r`` keys per beat (r = 1/2 half-time, 1, or 2 double-time); one-key-per-beat
moves get the style's *groove*, an extra key on each off-beat (sink on the beat, rise between).
Between two keys the pose follows an ease curve with zero velocity and acceleration at both keys,
so every joint stops at a key: the dance's kinematic beats (local minima of the mean joint speed,
Bailando's BAS) fall on the music's beats, shifted only by the dancer's timing lag and jitter.

    pose(t) = K_i + (K_{i+1} - K_i) s(u) + lift_k sin^2(pi s_k) L
          u = (t - tau_i) / (tau_{i+1} - tau_i)

``s`` is smootherstep of a "snap"-delayed ``u`` (a style/dancer holds a pose, then hits the next),
``L`` the lift of the swing leg on the beat-level *support track* (index k). Each support interval
names its support: ``L`` (left foot swings, right foot planted), ``R``, or ``B`` (both planted: the
legs' left-right asymmetry is held, and two-bone IK keeps the second foot where it landed). Feet
are kept flat by the ankles; the root is solved so that the lowest foot joint stays on the floor
(y = 0) and the supporting ankle does not slide (x, z pinned while it supports), which also makes
the root travel with the steps. (Key-framing with ease curves, support-foot pinning and analytic
two-bone IK are textbook character-animation techniques; the code is written for this course.)

Glossary: ``T`` frames, ``K`` keys, 24 SMPL joints, Euler angles (x, y, z) in radians with local
rotation ``R = Rx(x) Ry(y) Rz(z)`` (z applied first). In SMPL's rest frame +x is the body's left,
+z its front, y up: hip x < 0 swings the leg forward, knee x > 0 bends it, spine x > 0 bends
forward, left shoulder z < 0 lowers the left arm from the T-pose, left elbow y < 0 bends the
forearm forward (the right side mirrors: y and z change sign).
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from .. import rotations as rot
from ..motion import Motion
from ..skeleton import MIRROR, NAMES, forward_kinematics

_J = {n: i for i, n in enumerate(NAMES)}
_SHORT = {"pelvis": "pelvis", "lhip": "left_hip", "rhip": "right_hip", "spine1": "spine1",
          "lknee": "left_knee", "rknee": "right_knee", "spine2": "spine2", "spine3": "spine3",
          "neck": "neck", "lcollar": "left_collar", "rcollar": "right_collar", "head": "head",
          "lsh": "left_shoulder", "rsh": "right_shoulder", "lelb": "left_elbow",
          "relb": "right_elbow", "lwri": "left_wrist", "rwri": "right_wrist"}
J = {k: _J[v] for k, v in _SHORT.items()}
L_ANKLE, R_ANKLE, L_TOE, R_TOE = (_J["left_ankle"], _J["right_ankle"], _J["left_foot"],
                                  _J["right_foot"])
_LEG_PAIRS = ((J["lhip"], J["rhip"]), (J["lknee"], J["rknee"]))
_MIRROR_SIGN = np.array([1.0, -1.0, -1.0])


def pose(**joints) -> np.ndarray:
    """(24, 3) Euler offsets from keyword joints, e.g. ``pose(lknee=(0.3, 0, 0))``.
    ``arms=(sh, elb)`` / ``legs=(hip_x, knee_x)`` set both sides symmetrically."""
    p = np.zeros((24, 3))
    arms = joints.pop("arms", None)
    legs = joints.pop("legs", None)
    if arms is not None:
        sh, elb = arms
        p[J["lsh"]] += sh
        p[J["rsh"]] += np.asarray(sh) * _MIRROR_SIGN
        p[J["lelb"]] += elb
        p[J["relb"]] += np.asarray(elb) * _MIRROR_SIGN
    if legs is not None:
        hip_x, knee_x = legs
        p[[J["lhip"], J["rhip"]], 0] += hip_x
        p[[J["lknee"], J["rknee"]], 0] += knee_x
    for name, v in joints.items():
        p[J[name]] += v
    return p


def mirror_pose(p: np.ndarray) -> np.ndarray:
    """Left-right mirror of (..., 24, 3) Euler poses (swap sides; y, z change sign)."""
    return p[..., list(MIRROR), :] * _MIRROR_SIGN


def euler_to_matrix(e: np.ndarray) -> np.ndarray:
    """(..., 3) Euler (x, y, z) -> (..., 3, 3) ``Rx(x) Ry(y) Rz(z)``."""
    cx, cy, cz = np.cos(e[..., 0]), np.cos(e[..., 1]), np.cos(e[..., 2])
    sx, sy, sz = np.sin(e[..., 0]), np.sin(e[..., 1]), np.sin(e[..., 2])
    R = np.empty(e.shape[:-1] + (3, 3))
    R[..., 0, 0] = cy * cz
    R[..., 0, 1] = -cy * sz
    R[..., 0, 2] = sy
    R[..., 1, 0] = sx * sy * cz + cx * sz
    R[..., 1, 1] = -sx * sy * sz + cx * cz
    R[..., 1, 2] = -sx * cy
    R[..., 2, 0] = -cx * sy * cz + sx * sz
    R[..., 2, 1] = cx * sy * sz + sx * cz
    R[..., 2, 2] = cx * cy
    return R


# ---- moves ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Move:
    """One bar of dance: ``keys`` (4 r, 24, 3) Euler offsets at bar positions j / r beats; per
    interval j -> j + 1 (the last one leads into the next bar's first key): ``support`` in
    "L"/"R"/"B" (which foot swings; B = both planted), ``lift`` (swing-foot lift, 0..1.5) and
    ``turn`` (heading change, radians). ``lift_hip`` / ``lift_knee`` shape the swing (radians per
    unit lift). ``affinity`` is the section type (0 verse, 1 chorus, 2 break) it suits."""

    name: str
    keys: np.ndarray
    support: tuple
    lift: tuple
    turn: tuple
    keys_per_beat: float = 1.0
    lift_hip: float = -0.5
    lift_knee: float = 1.0
    affinity: int = 0

    def __post_init__(self):
        n = len(self.keys)
        assert n == int(round(4 * self.keys_per_beat)), (self.name, n)
        assert len(self.support) == len(self.lift) == len(self.turn) == n, self.name

    def mirrored(self) -> "Move":
        swap = {"L": "R", "R": "L", "B": "B"}
        return replace(self, keys=mirror_pose(self.keys),
                       support=tuple(swap[s] for s in self.support),
                       turn=tuple(-t for t in self.turn))


def _move(name, keys, support, lift=None, turn=None, r=1.0, **kw) -> Move:
    n = len(keys)
    return Move(name, np.stack(keys), tuple(support), tuple(lift or [0.0] * n),
                tuple(turn or [0.0] * n), r, **kw)


def _bounce(hip=-0.2, knee=0.4, **kw):
    return pose(legs=(hip, knee), **kw)


@dataclass(frozen=True)
class DanceStyle:
    """A style's movement vocabulary and manner: moves, posture offset (24, 3), snap (0 smooth ..
    0.5 held-then-hit) and the groove added to one-key-per-beat moves: ``groove_on`` on the beat
    keys (sink), ``groove_off`` on the off-beat keys it inserts (rise), both (24, 3) Euler."""

    code: str
    moves: tuple
    posture: np.ndarray
    snap: float = 0.0
    groove_on: np.ndarray = field(default_factory=lambda: np.zeros((24, 3)))
    groove_off: np.ndarray = field(default_factory=lambda: np.zeros((24, 3)))


def _br_moves():
    guard = ((-0.6, 0, 0.3), (0, -1.2, 0))
    k0 = _bounce(-0.25, 0.5, spine1=(0.15, 0, 0), arms=((-0.3, 0, 0.5), (0, -0.5, 0)))
    cross = pose(lhip=(-0.45, 0, -0.22), lknee=(0.15, 0, 0), rknee=(0.2, 0, 0),
                 spine1=(0.25, 0.2, 0), arms=((-0.9, 0, 0.2), (0, -0.9, 0)))
    kick0 = _bounce(-0.15, 0.35, arms=guard)
    kick = pose(lhip=(-1.0, 0, 0.05), lknee=(0.05, 0, 0), rknee=(0.15, 0, 0), spine1=(-0.1, 0, 0),
                rsh=(-0.7, 0, 0), lsh=(0.5, 0, 0), arms=guard)
    down = _bounce(-0.35, 0.7, spine1=(0.3, 0, 0), lsh=(-0.8, 0, 0), rsh=(0.6, 0, 0),
                   arms=((0, 0, 0), (0, -1.0, 0)))
    up = _bounce(-0.05, 0.1, lsh=(0.6, 0, 0), rsh=(-0.8, 0, 0), arms=((0, 0, 0), (0, -1.0, 0)))
    tuck = _bounce(-0.2, 0.4, spine1=(0.2, 0, 0), arms=((-0.6, 0, 0.3), (0, -1.5, 0)))
    q = np.pi / 2
    return (
        _move("br_cross", [k0, cross, k0, mirror_pose(cross)], "LLRR", [1.0, 0.7, 1.0, 0.7],
              lift_knee=1.3),
        _move("br_kick", [kick0, kick, kick0, mirror_pose(kick)], "LLRR", [0.4] * 4, affinity=1),
        _move("br_bounce", [down, up, down, up], "LRLR", [0.8] * 4, lift_knee=1.3, affinity=2),
        _move("br_turn",
              [tuck, tuck + pose(spine1=(0, 0.2, 0)), tuck, tuck + pose(spine1=(0, -0.2, 0))],
              "LRLR", [0.6] * 4, [q, q, q, q], affinity=1),
    )


def _ho_moves():
    jack_dn = _bounce(-0.25, 0.5, spine1=(0.35, 0, 0), spine2=(0.15, 0, 0), head=(-0.2, 0, 0),
                      arms=((-0.3, 0, 0), (0, -0.6, 0)))
    jack_up = pose(spine1=(-0.15, 0, 0), spine2=(-0.05, 0, 0), head=(0.1, 0, 0),
                   arms=((0.2, 0, 0), (0, 0, 0)))
    rest = _bounce(-0.1, 0.2, arms=((0.1, 0, 0), (0, -0.2, 0)))
    out = pose(lhip=(0, 0, 0.22), rhip=(0, 0, -0.04), spine1=(0, 0, -0.1), lsh=(0, 0, 0.4))
    skate0 = _bounce(-0.15, 0.3)
    skate = pose(lhip=(-0.3, 0, 0.35), lknee=(0.3, 0, 0), spine1=(0.1, 0, -0.2), lsh=(0.5, 0, 0),
                 rsh=(-0.8, 0, 0))
    pump_dn = _bounce(-0.3, 0.6, arms=((0, 0, -0.1), (0, -0.4, 0)))
    pump_l = pose(lsh=(0, 0, 2.3), lelb=(0, -0.4, 0), spine1=(-0.1, 0, 0.1))
    return (
        _move("ho_jack", [jack_dn, jack_up, jack_dn, jack_up], "LRLR", [0.8] * 4),
        _move("ho_shuffle", [rest, out, rest, mirror_pose(out)], "LRRL", [0.7] * 4),
        _move("ho_skate", [skate0, skate, skate0, mirror_pose(skate)], "LLRR", [0.8, 0.4, 0.8, 0.4],
              affinity=2),
        _move("ho_pump", [pump_dn, pump_l, pump_dn, mirror_pose(pump_l)] * 2, "LBRB" * 2,
              [0.7, 0, 0.7, 0] * 2, r=2.0, affinity=1),
    )


def _js_moves():
    first = pose(arms=((-0.6, 0, 0.4), (0, -0.6, 0)), legs=(-0.05, 0.05))
    dev = pose(lhip=(-1.3, -0.3, 0.1), lknee=(-0.2, 0, 0), rknee=(-0.15, 0, 0), spine1=(-0.1, 0, 0),
               head=(-0.15, 0, 0), arms=((0, 0, 1.15), (0, 0.3, 0)))
    second = pose(arms=((0, 0, 1.15), (0, 0.3, 0)))
    step = second + pose(lhip=(0, 0, 0.25), spine1=(0, 0, -0.1))
    high = pose(arms=((0, 0, 2.0), (0, 0.2, 0)), spine1=(-0.1, 0, 0))
    prep = _bounce(-0.3, 0.5, arms=((-1.1, 0, 0.5), (0, -0.9, 0)))
    passe = pose(lhip=(-0.9, -0.5, 0.5), lknee=(1.6, 0, 0), rknee=(-0.2, 0, 0),
                 spine1=(-0.05, 0, 0), arms=((-1.3, 0, 0.6), (0, -1.2, 0)))
    plie = _bounce(-0.35, 0.6, arms=((-0.4, 0, 0.2), (0, -0.3, 0)))
    rise = pose(legs=(0.1, -0.2), arms=((0, 0, 2.5), (0, 0.3, 0)), spine1=(-0.15, 0, 0),
                head=(-0.2, 0, 0))
    return (
        _move("js_developpe", [first, dev], "LL", r=0.5, lift_hip=-0.3, lift_knee=0.6),
        _move("js_chasse", [second, step, high, step], "LRLR", [0.3, 0.2, 0.3, 0.2], affinity=1),
        _move("js_pirouette", [prep, passe], "LL", turn=[2 * np.pi, 0.0], r=0.5, affinity=1),
        _move("js_port_de_bras", [plie, rise], "BB", r=0.5, affinity=2),
    )


def _lo_moves():
    point_r = _bounce(-0.2, 0.4, rsh=(-0.6, 0, -1.9), relb=(0, -0.35, 0), lsh=(-0.5, 0, 0.3),
                      lelb=(0, -1.0, 0))
    both_up = pose(arms=((-0.3, 0, 1.7), (0, 0.3, 0)), spine1=(-0.1, 0, 0))
    lock = pose(arms=((-0.9, 0, 0.4), (0, -1.6, 0)))
    lock_in = _bounce(-0.25, 0.5, arms=((-1.0, 0, 0.5), (0, -1.7, 0)), lwri=(0, 0, 0.6),
                      rwri=(0, 0, -0.6))
    lock_out = pose(legs=(0.0, 0.05), arms=((-0.4, 0, 1.0), (0, -0.8, 0)), lwri=(0, 0, -0.6),
                    rwri=(0, 0, 0.6))
    stand = pose(arms=((-0.6, 0, 0.6), (0, 0, 0)))
    drop = _bounce(-0.9, 1.6, spine1=(0.4, 0, 0), arms=((0, 0, 1.2), (0, 0, 0)))
    half = _bounce(-0.5, 0.9, arms=((-1.3, 0, 0.9), (0, -0.7, 0)))
    swing = ((0, 0, 0), (0, -0.8, 0))
    fwd = pose(lhip=(-0.3, 0, 0), rhip=(0.1, 0, 0), lsh=(-0.8, 0, 0), rsh=(0.6, 0, 0), arms=swing)
    close = pose(arms=swing)
    back = pose(lhip=(0.3, 0, 0), rhip=(-0.1, 0, 0), lsh=(0.6, 0, 0), rsh=(-0.8, 0, 0), arms=swing)
    return (
        _move("lo_point", [point_r, mirror_pose(point_r), both_up, lock], "LRLR",
              [0.3, 0.3, 0.5, 0.5]),
        _move("lo_lock", [lock_in, lock_out] * 4, "B" * 8, r=2.0, affinity=1),
        _move("lo_knee_drop", [stand, drop, stand, half], "BBBB", affinity=2),
        _move("lo_scooby", [close, fwd, close, back], "LRLR", [0.8] * 4, lift_hip=0.15,
              lift_knee=1.3, affinity=1),
    )


DANCE_STYLES = {
    "BR": DanceStyle("BR", _br_moves(), pose(spine1=(0.15, 0, 0), legs=(-0.1, 0.2)), snap=0.15,
                     groove_on=pose(legs=(-0.2, 0.4), spine1=(0.1, 0, 0), lcollar=(0, 0, -0.1),
                                    rcollar=(0, 0, 0.1)),
                     groove_off=pose(legs=(0.1, -0.2), arms=((0.3, 0, 0.2), (0, -0.3, 0)))),
    "HO": DanceStyle("HO", _ho_moves(), pose(legs=(-0.05, 0.1)), snap=0.0,
                     groove_on=pose(legs=(-0.25, 0.5), spine1=(0.15, 0, 0), head=(0.1, 0, 0)),
                     groove_off=pose(legs=(0.05, -0.1), spine1=(-0.1, 0, 0), head=(-0.1, 0, 0),
                                     arms=((-0.2, 0, 0.15), (0, 0, 0)))),
    "JS": DanceStyle("JS", _js_moves(), pose(spine1=(-0.05, 0, 0), head=(-0.05, 0, 0)), snap=0.0,
                     groove_on=pose(legs=(-0.1, 0.2)), groove_off=pose(legs=(0.05, -0.1))),
    "LO": DanceStyle("LO", _lo_moves(), pose(legs=(-0.1, 0.2)), snap=0.3,
                     groove_on=pose(legs=(-0.15, 0.3), arms=((0, 0, 0), (0, -0.3, 0))),
                     groove_off=pose(legs=(0.05, -0.1), arms=((-0.3, 0, 0.3), (0, 0.2, 0)))),
}

#: Everyone's neutral stance: arms down by the sides, knees soft.
NEUTRAL = pose(arms=((0, 0, -1.25), (0, -0.35, 0)), legs=(-0.12, 0.25), spine1=(0.05, 0, 0),
               head=(-0.05, 0, 0))


# ---- dancers -------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Dancer:
    """A dancer's habits, the same in every song: amplitude factor, timing lag (s; > 0 late) and
    jitter (s, per key), extra snap, posture offset (24, 3), leading foot, nodding habit,
    per-style move preferences (weights)."""

    id: int
    amplitude: float
    lag: float
    jitter: float
    snap: float
    posture: np.ndarray = field(repr=False)
    lead_left: bool = True
    nod: float = 0.0
    preference: dict = field(default_factory=dict, repr=False)

    @classmethod
    def sample(cls, dancer_id: int) -> "Dancer":
        """The dancer of that id (deterministic: the same habits in every song)."""
        rng = np.random.default_rng([int(dancer_id), 90210])
        posture = pose(spine1=(rng.normal(0, 0.05), rng.normal(0, 0.04), 0),
                       head=(rng.normal(0, 0.05), 0, rng.normal(0, 0.05)),
                       arms=((rng.normal(0, 0.08), 0, rng.normal(0, 0.1)),
                             (0, -abs(rng.normal(0, 0.25)), 0)),
                       lhip=(0, 0, abs(rng.normal(0, 0.03))),
                       rhip=(0, 0, -abs(rng.normal(0, 0.03))),
                       legs=(-abs(rng.normal(0, 0.05)), abs(rng.normal(0, 0.1))))
        pref = {code: rng.dirichlet(np.full(len(style.moves), 3.0))
                for code, style in sorted(DANCE_STYLES.items())}
        return cls(int(dancer_id), float(np.exp(rng.normal(0, 0.12))), float(rng.normal(0, 0.015)),
                   float(rng.uniform(0.005, 0.015)), float(rng.uniform(-0.05, 0.1)), posture,
                   bool(rng.random() < 0.6), float(rng.uniform(0.0, 0.12)), pref)

    def summary(self) -> dict:
        """JSON-friendly description."""
        return {"id": self.id, "amplitude": round(self.amplitude, 4), "lag_s": round(self.lag, 4),
                "jitter_s": round(self.jitter, 4), "snap": round(self.snap, 4),
                "lead_foot": "left" if self.lead_left else "right", "nod": round(self.nod, 4)}


# ---- choreography --------------------------------------------------------------------------------
@dataclass(frozen=True)
class Choreography:
    """Which move each bar dances (index into the style's moves) and whether it is mirrored."""

    move_index: np.ndarray
    mirrored: np.ndarray

    def labels(self, style: DanceStyle) -> list:
        return [style.moves[i].name + ("~" if m else "")
                for i, m in zip(self.move_index, self.mirrored)]


def choreograph(style: DanceStyle, dancer: Dancer, section_type, phrase_index, rng) -> Choreography:
    """One move per phrase (music sections and moves change together): moves that suit the
    section type are 3x likelier, weighted by the dancer's preferences; bars alternate the
    leading side, starting with the dancer's lead foot."""
    n_moves = len(style.moves)
    affinity = np.array([m.affinity for m in style.moves])
    pref = dancer.preference[style.code]
    move_of_phrase = {}
    prev = -1
    for ph in np.unique(phrase_index):
        s = section_type[np.argmax(phrase_index == ph)]
        w = pref * np.where(affinity == s, 3.0, 1.0)
        if prev >= 0 and n_moves > 1:
            w[prev] *= 0.3                              # avoid repeating the last phrase's move
        prev = int(rng.choice(n_moves, p=w / w.sum()))
        move_of_phrase[int(ph)] = prev
    idx = np.array([move_of_phrase[int(p)] for p in phrase_index])
    bar_in_phrase = np.zeros(len(phrase_index), dtype=int)
    for b in range(1, len(phrase_index)):
        bar_in_phrase[b] = bar_in_phrase[b - 1] + 1 if phrase_index[b] == phrase_index[b - 1] else 0
    mirrored = (bar_in_phrase % 2 == 1) ^ (not dancer.lead_left)
    return Choreography(idx, mirrored)


# ---- keys -> frames ------------------------------------------------------------------------------
def smootherstep(u):
    """6u^5 - 15u^4 + 10u^3: 0 -> 1 with zero velocity and acceleration at both ends."""
    return u * u * u * (u * (6 * u - 15) + 10)


def _enforce_support(keys: np.ndarray, support: np.ndarray) -> np.ndarray:
    """Across a "B" interval (both feet planted) keep the left-right asymmetric part of the legs
    (and the pelvis' roll and yaw) of the key before it: only symmetric changes (bounce) remain,
    which hardly move one foot against the other (``_plant_second_foot`` removes the rest).
    ``keys`` (K, 24, 3), ``support`` (K,) mode of the interval after each key."""
    keys = keys.copy()
    for k in np.flatnonzero(support[:-1] == "B") if len(support) > 1 else []:
        nxt = keys[k + 1]
        parts = []
        for li, ri in _LEG_PAIRS:
            asym_prev = (keys[k, li] - keys[k, ri] * _MIRROR_SIGN) / 2
            sym_next = (nxt[li] + nxt[ri] * _MIRROR_SIGN) / 2
            parts.append((li, ri, asym_prev, sym_next))
        for li, ri, asym_prev, sym_next in parts:
            nxt[li] = sym_next + asym_prev
            nxt[ri] = (sym_next - asym_prev) * _MIRROR_SIGN
        nxt[0, 1:] = keys[k, 0, 1:]
    return keys


@dataclass(frozen=True)
class KeyTrack:
    """All keys of a dance. Pose keys: times ``tau`` (K,) s, ``poses`` (K, 24, 3) absolute Euler,
    ``snap`` (K - 1,). Support keys (a subset of the pose keys, ``support_key`` (K,) bool, at
    least every beat): per support interval (S - 1,) ``support`` L/R/B, ``lift``, ``lift_shape``
    (S - 1, 2) and the heading at each support key (S,)."""

    tau: np.ndarray
    poses: np.ndarray
    snap: np.ndarray
    support_key: np.ndarray
    support: np.ndarray
    lift: np.ndarray
    lift_shape: np.ndarray
    heading: np.ndarray

    @property
    def support_tau(self) -> np.ndarray:
        return self.tau[self.support_key]


def build_keys(style: DanceStyle, dancer: Dancer, choreo: Choreography, bar_start: np.ndarray,
               beat_period: float, bar_energy: np.ndarray, rng) -> KeyTrack:
    """Place every bar's keys on the beat grid. Moves of one key per beat get the style's groove:
    an extra key on every off-beat (the body rises there and sinks on the beat). Energy e in
    [0, 1] scales the move amplitude (x (0.8 + 0.8 e)) and the lifts; the dancer's amplitude,
    posture, lag and jitter apply."""
    taus, poses, is_sup, sup, lift, turn, shape = [], [], [], [], [], [], []
    base = NEUTRAL + style.posture + dancer.posture
    for b, start in enumerate(bar_start):
        move = style.moves[choreo.move_index[b]]
        if choreo.mirrored[b]:
            move = move.mirrored()
        n = len(move.keys)
        step = beat_period / move.keys_per_beat
        gain = dancer.amplitude * (0.8 + 0.8 * bar_energy[b])
        keys = base + gain * move.keys
        keys[:, J["head"], 0] += dancer.nod * np.where(np.arange(n) % 2 == 0, 1.0, -0.3)
        t = start + step * np.arange(n)
        flags = np.ones(n, dtype=bool)
        if move.keys_per_beat == 1.0:
            # groove: sink on the beat, rise on the off-beat (a key half-way to the next key)
            nxt = np.concatenate([keys[1:], keys[:1]])
            mid = (keys + nxt) / 2 + gain * style.groove_off
            keys = keys + gain * style.groove_on
            keys = np.stack([keys, mid], 1).reshape(2 * n, 24, 3)
            t = np.stack([t, t + step / 2], 1).ravel()
            flags = np.stack([flags, ~flags], 1).ravel()
        taus.append(t)
        poses.append(keys)
        is_sup.append(flags)
        sup += list(move.support)
        lift += list(np.asarray(move.lift) * (0.7 + 0.6 * bar_energy[b]))
        turn += list(move.turn)
        shape += [(move.lift_hip, move.lift_knee)] * n
    tau = np.concatenate(taus)
    # timing habit: a constant lag plus per-key jitter, kept well inside each interval
    gap = np.diff(tau).min()
    tau = tau + dancer.lag + np.clip(rng.normal(0.0, dancer.jitter, len(tau)),
                                     -0.2 * gap, 0.2 * gap)
    support_key = np.concatenate(is_sup)
    n_sup = int(support_key.sum())
    support = np.asarray(sup[: n_sup - 1])
    turn = np.asarray(turn[: n_sup - 1], dtype=np.float64)
    turn[support == "B"] = 0.0
    # support mode of every pose interval: that of the support interval containing it
    sup_of_key = np.cumsum(support_key) - 1
    pose_support = np.append(support, "B")[np.minimum(sup_of_key, n_sup - 1)]
    keys = _enforce_support(np.concatenate(poses), pose_support)
    snap = np.full(len(tau) - 1, np.clip(style.snap + dancer.snap, 0.0, 0.6))
    return KeyTrack(tau, keys, snap, support_key, support,
                    np.asarray(lift[: n_sup - 1]), np.asarray(shape[: n_sup - 1]),
                    np.concatenate([[0.0], np.cumsum(turn)]))


def _phase(tau: np.ndarray, t: np.ndarray, snap):
    """Interval index i (T,) and eased progress s (T,) of each frame time in the keys ``tau``."""
    i = np.clip(np.searchsorted(tau, t, side="right") - 1, 0, len(tau) - 2)
    u = np.clip((t - tau[i]) / (tau[i + 1] - tau[i]), 0.0, 1.0)
    a = snap[np.minimum(i, len(snap) - 1)] if np.ndim(snap) else snap
    return i, smootherstep(np.clip((u - a) / (1.0 - a), 0.0, 1.0))


def _rotation_between(v: np.ndarray, w: np.ndarray) -> np.ndarray:
    """(N, 3, 3) smallest rotations taking the directions of v (N, 3) onto those of w."""
    cross = np.cross(v, w)
    sin = np.linalg.norm(cross, axis=-1, keepdims=True)
    angle = np.arctan2(sin, np.sum(v * w, axis=-1, keepdims=True))
    return rot.axis_angle_to_matrix(cross / np.maximum(sin, 1e-12) * angle)


def _leg_ik(mats: np.ndarray, frames: np.ndarray, side: np.ndarray, target: np.ndarray,
            iterations: int = 3):
    """Two-bone IK of one leg per frame: bend the knee (about the thigh's x axis) to the
    hip-ankle distance of ``target``, then turn the hip to point at it.

    ``mats`` (T, 24, 3, 3) local rotations (root at the origin), ``frames`` (N,) frame indices,
    ``side`` (N,) 0 left / 1 right leg, ``target`` (N, 3) ankle positions in the root-at-origin
    frame. Returns the corrections: knee flexion (N,) rad and hip local rotation (N, 3, 3)."""
    hips, knees, ankles = np.array([J["lhip"], J["rhip"]]), np.array([J["lknee"], J["rknee"]]), \
        np.array([L_ANKLE, R_ANKLE])
    m = mats[frames]
    n = len(frames)
    g0 = m[:, 0]
    g_hip = g0 @ m[np.arange(n), hips[side]]
    pos = forward_kinematics(m, np.zeros((n, 3)))
    H = pos[np.arange(n), hips[side]]
    a = pos[np.arange(n), knees[side]] - H
    b = pos[np.arange(n), ankles[side]] - pos[np.arange(n), knees[side]]
    l1, l2 = np.linalg.norm(a, axis=-1), np.linalg.norm(b, axis=-1)
    flex = np.zeros(n)
    hip_delta = np.broadcast_to(np.eye(3), (n, 3, 3)).copy()
    goal = target - H
    d = np.clip(np.linalg.norm(goal, axis=-1), np.abs(l1 - l2) + 1e-4, l1 + l2 - 1e-4)
    for _ in range(iterations):
        c = np.linalg.norm(a + b, axis=-1)
        inner = np.arccos(np.clip((l1 ** 2 + l2 ** 2 - c ** 2) / (2 * l1 * l2), -1, 1))
        inner_goal = np.arccos(np.clip((l1 ** 2 + l2 ** 2 - d ** 2) / (2 * l1 * l2), -1, 1))
        delta = inner - inner_goal
        axis = g_hip[:, :, 0]
        b = (rot.axis_angle_to_matrix(axis * delta[:, None]) @ b[..., None])[..., 0]
        flex += delta
        turn = _rotation_between(a + b, goal)
        a = (turn @ a[..., None])[..., 0]
        b = (turn @ b[..., None])[..., 0]
        g_hip = turn @ g_hip
        hip_delta = np.swapaxes(g0, -1, -2) @ turn @ g0 @ hip_delta
    return flex, hip_delta


def _plant_second_foot(mats: np.ndarray, sup: np.ndarray, planted: np.ndarray, s2: np.ndarray,
                       k: np.ndarray) -> None:
    """While both feet are planted ("B"), the root is solved from one ankle; IK keeps the other at
    its offset from the first (captured when the interval began), so it cannot slide. In the
    support interval after such a run the correction fades out (that foot is then either in the
    air or the pinned one, and the root absorbs it). Edits ``mats`` (T, 24, 3, 3) in place."""
    n = len(sup)
    both = sup == "B"
    if not both.any():
        return
    local = forward_kinematics(mats, np.zeros((n, 3)))
    ankles = local[:, [L_ANKLE, R_ANKLE]]                                    # (T, 2, 3)
    f = np.arange(n)
    start = np.where(both & ~np.concatenate([[False], both[:-1]]), f, 0)
    np.maximum.accumulate(start, out=start)                        # first frame of each B run
    other = 1 - planted
    offset = ankles[start, other[start]] - ankles[start, planted[start]]
    fb = f[both]
    target = ankles[fb, planted[fb]] + offset[fb]
    flex_b, hip_b = _leg_ik(mats, fb, other[fb], target)
    flex = np.zeros(n)
    hip_aa = np.zeros((n, 3))
    side = other.copy()
    flex[fb] = flex_b
    hip_aa[fb] = rot.matrix_to_axis_angle(hip_b)
    # fade-out: frames of the support interval right after a B run keep the run's last correction
    last = np.where(both, f, -1)
    np.maximum.accumulate(last, out=last)
    after = (~both) & (last >= 0)
    after &= k == k[np.maximum(last, 0)] + 1
    fa = f[after]
    w = 1.0 - s2[fa]
    flex[fa] = flex[last[fa]] * w
    hip_aa[fa] = hip_aa[last[fa]] * w[:, None]
    side[fa] = side[last[fa]]
    on = both | after
    hips = np.where(side == 0, J["lhip"], J["rhip"])[on]
    knees = np.where(side == 0, J["lknee"], J["rknee"])[on]
    fo = f[on]
    zero = np.zeros(len(fo))
    mats[fo, knees] = euler_to_matrix(np.stack([flex[on], zero, zero], -1)) @ mats[fo, knees]
    mats[fo, hips] = rot.axis_angle_to_matrix(hip_aa[on]) @ mats[fo, hips]


def render_dance(track: KeyTrack, n_frames: int, fps: float, meta: dict | None = None):
    """Frames of a key track -> (Motion, contacts (T, 2) bool [left, right] planted).

    Steps: interpolate Euler poses (+ swing-leg lift on the support track) -> local matrices,
    heading on the root -> ankles flatten the feet -> FK with the root at the origin -> root y
    puts the lowest foot joint on the floor, root x/z keeps the supporting ankle fixed (switching
    support at support keys, where everything is at rest).
    """
    t = np.arange(n_frames) / fps
    i, s = _phase(track.tau, t, track.snap)
    e = track.poses[i] + (track.poses[i + 1] - track.poses[i]) * s[:, None, None]     # (T, 24, 3)
    stau = track.support_tau
    k, s2 = _phase(stau, t, 0.0)
    bump = np.sin(np.pi * s2) ** 2 * track.lift[k]                                  # (T,)
    sup = track.support[k]
    for side, hip, knee in (("L", J["lhip"], J["lknee"]), ("R", J["rhip"], J["rknee"])):
        swing = (sup == side) * bump
        e[:, hip, 0] += swing * track.lift_shape[k, 0]
        e[:, knee, 0] += swing * track.lift_shape[k, 1]
    heading = track.heading[k] + (track.heading[k + 1] - track.heading[k]) * s2
    mats = euler_to_matrix(e)                                                       # (T, 24, 3, 3)
    yaw = rot.yaw_matrix(heading)
    mats[:, 0] = yaw @ mats[:, 0]
    # support ankle per frame: L swing -> right ankle planted, R swing -> left; B keeps the last
    planted = _carry_forward(np.where(sup == "L", 1, np.where(sup == "R", 0, -1)), first=0)
    _plant_second_foot(mats, sup, planted, s2, k)
    # flat feet: the ankle cancels the shin's rotation, leaving the heading (+ pointed toes in
    # the air: x > 0 lowers the toes)
    for side, hip, knee, ankle in (("L", J["lhip"], J["lknee"], L_ANKLE),
                                   ("R", J["rhip"], J["rknee"], R_ANKLE)):
        shin = mats[:, 0] @ mats[:, hip] @ mats[:, knee]
        point = euler_to_matrix(np.stack([0.5 * (sup == side) * bump, 0 * t, 0 * t], -1))
        mats[:, ankle] = np.swapaxes(shin, -1, -2) @ yaw @ point
    local = forward_kinematics(mats, np.zeros((n_frames, 3)))                        # (T, 24, 3)
    feet = local[:, [L_ANKLE, R_ANKLE, L_TOE, R_TOE], 1]
    root = np.zeros((n_frames, 3))
    root[:, 1] = -feet.min(axis=1)
    ankle_xz = local[:, [L_ANKLE, R_ANKLE]][:, :, [0, 2]]                           # (T, 2, 2)
    f = np.arange(n_frames)
    own = ankle_xz[f, planted]
    prev = np.concatenate([planted[:1], planted[:-1]])
    anchor = own[0] + np.cumsum(own - ankle_xz[f, prev], axis=0)
    root[:, [0, 2]] = anchor - own
    contacts = np.stack([(sup != "L"), (sup != "R")], axis=1)
    motion = Motion(rot.matrix_to_axis_angle(mats), root, fps, dict(meta or {}))
    return motion, contacts


def _carry_forward(x: np.ndarray, first: int) -> np.ndarray:
    """Replace -1 entries with the last non-negative value before them (``first`` at the start)."""
    x = x.copy()
    if x[0] < 0:
        x[0] = first
    idx = np.where(x >= 0, np.arange(len(x)), 0)
    np.maximum.accumulate(idx, out=idx)
    return x[idx]
