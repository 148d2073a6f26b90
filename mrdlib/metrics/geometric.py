"""Geometric features (FID_g, Div_g): 32 boolean pose/motion tests averaged over frames -> (32,).

The "manual" features of Müller et al.'s relational motion features as used by aistplusplus_api and
Bailando (the evaluation protocol's geometric features), vectorised over frames 1 .. T-1. Each
test is one of

    plane(a, b, c, p, th):   n = (c - a) x (b - a);   n.(p - a) / |n| > th
    nplane(n1, n2, a, p, th): n = n2 - n1;            n.(p - a) / |n| > th
    angle(j1, j2, k1, k2, [lo, hi]):  lo < angle(j2 - j1, k2 - k1) in degrees < hi
    move(j1, j2, p, th):    v = (p - j1) - (p' - j1');  d = j2 - j1;  (v.d / |d|) / dt > th
    nmove(j1, j2, j3, p, th): as move with d = (j3 - j1) x (j2 - j1)
    fast(p, th):            |p - p'| / dt > th                   (' = previous frame)

and the table below calls them through the published four-joint wrappers, quirk included:
``f_move(j1, j2, j3, j4) = move(j1, j2, p=j3)`` (j4 is ignored),
``f_nmove(j1..j4) = nmove(j1, j2, j3, p=j4)``. Thresholds are multiples of fixed SMPL-template
lengths (humerus ``hl``, shoulder width ``sw``, hip width ``hw``); dt = 1/120 s in the published
protocol, whatever the data's rate.
Degenerate geometry (a zero-length normal) gives NaN, and NaN compares False, as in the reference.
"""
from __future__ import annotations

import numpy as np

from ..errors import check_positive
from ..skeleton import HIP_WIDTH, HUMERUS_LENGTH, SHOULDER_WIDTH
from .protocols import as_joints, get_protocol, zero_start

#: Joint names of the geometric features, in SMPL order (Bailando's spelling).
JOINT_NAMES = ("root", "lhip", "rhip", "belly", "lknee", "rknee", "spine", "lankle", "rankle",
               "chest", "ltoes", "rtoes", "neck", "linshoulder", "rinshoulder", "head",
               "lshoulder", "rshoulder", "lelbow", "relbow", "lwrist", "rwrist", "lhand", "rhand")
#: Body constants of the thresholds (metres), from the SMPL template, not the subject.
LENGTHS = {"hl": HUMERUS_LENGTH, "sw": SHOULDER_WIDTH, "hw": HIP_WIDTH}

#: The 32 tests in output order: (wrapper, four joint names or one, threshold or (lo, hi)).
#: Thresholds are (multiple, body constant) pairs; angle ranges are degrees.
FEATURES = (
    ("nmove", ("neck", "rhip", "lhip", "rwrist"), (1.8, "hl")),          # 1
    ("nmove", ("neck", "lhip", "rhip", "lwrist"), (1.8, "hl")),          # 2
    ("nplane", ("chest", "neck", "neck", "rwrist"), (0.2, "hl")),        # 3
    ("nplane", ("chest", "neck", "neck", "lwrist"), (0.2, "hl")),        # 4
    ("move", ("belly", "chest", "chest", "rwrist"), (1.8, "hl")),        # 5 (= 6: j4 ignored)
    ("move", ("belly", "chest", "chest", "lwrist"), (1.8, "hl")),        # 6
    ("angle", ("relbow", "rshoulder", "relbow", "rwrist"), (0, 110)),    # 7
    ("angle", ("lelbow", "lshoulder", "lelbow", "lwrist"), (0, 110)),    # 8
    ("nplane", ("lshoulder", "rshoulder", "lwrist", "rwrist"), (2.5, "sw")),  # 9
    ("move", ("lwrist", "rwrist", "rwrist", "lwrist"), (1.4, "hl")),     # 10
    ("move", ("rwrist", "root", "lwrist", "root"), (1.4, "hl")),         # 11
    ("move", ("lwrist", "root", "rwrist", "root"), (1.4, "hl")),         # 12
    ("fast", ("rwrist",), (2.5, "hl")),                                  # 13
    ("fast", ("lwrist",), (2.5, "hl")),                                  # 14
    ("plane", ("root", "lhip", "ltoes", "rankle"), (0.38, "hl")),        # 15
    ("plane", ("root", "rhip", "rtoes", "lankle"), (0.38, "hl")),        # 16
    ("nplane", ("zero", "y_unit", "y_min", "rankle"), (1.2, "hl")),      # 17
    ("nplane", ("zero", "y_unit", "y_min", "lankle"), (1.2, "hl")),      # 18
    ("nplane", ("lhip", "rhip", "lankle", "rankle"), (2.1, "hw")),       # 19
    ("angle", ("rknee", "rhip", "rknee", "rankle"), (0, 110)),           # 20
    ("angle", ("lknee", "lhip", "lknee", "lankle"), (0, 110)),           # 21
    ("fast", ("rankle",), (2.5, "hl")),                                  # 22
    ("fast", ("lankle",), (2.5, "hl")),                                  # 23
    ("angle", ("neck", "root", "rshoulder", "relbow"), (25, 180)),       # 24
    ("angle", ("neck", "root", "lshoulder", "lelbow"), (25, 180)),       # 25
    ("angle", ("neck", "root", "rhip", "rknee"), (50, 180)),             # 26
    ("angle", ("neck", "root", "lhip", "lknee"), (50, 180)),             # 27
    ("plane", ("rankle", "neck", "lankle", "root"), (0.5, "hl")),        # 28
    ("angle", ("neck", "root", "zero", "y_unit"), (70, 110)),            # 29
    ("nplane", ("zero", "minus_y_unit", "y_min", "rwrist"), (-1.2, "hl")),  # 30
    ("nplane", ("zero", "minus_y_unit", "y_min", "lwrist"), (-1.2, "hl")),  # 31
    ("fast", ("root",), (2.3, "hl")),                                    # 32
)
N_GEOMETRIC = len(FEATURES)
_VIRTUAL = {"zero": (0.0, 0.0, 0.0), "y_unit": (0.0, 1.0, 0.0), "minus_y_unit": (0.0, -1.0, 0.0)}


# Points are component-first arrays (3, ...) so each predicate runs on whole (frames x tests)
# blocks: x[0], x[1], x[2] are the x, y, z coordinates.
def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _cross(a, b):
    return np.stack([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]])


def _norm(a):
    return np.sqrt(_dot(a, a))


def plane(a, b, c, p, th):
    n = _cross(c - a, b - a)
    return _dot(n, p - a) / _norm(n) > th


def nplane(n1, n2, a, p, th):
    n = n2 - n1
    return _dot(n, p - a) / _norm(n) > th


def angle(j1, j2, k1, k2, lo_hi):
    j, k = j2 - j1, k2 - k1
    a = np.degrees(np.arccos(_dot(j, k) / (_norm(j) * _norm(k))))
    return (a > lo_hi[0]) & (a < lo_hi[1])


def move(j1, j1p, j2, p, pp, th, dt):
    v = p - j1 - (pp - j1p)
    d = j2 - j1
    return (_dot(v, d) / _norm(d)) / dt > th


def nmove(j1, j1p, j2, j3, p, pp, th, dt):
    v = p - j1 - (pp - j1p)
    d = _cross(j3 - j1, j2 - j1)
    return (_dot(v, d) / _norm(d)) / dt > th


def fast(p, pp, th, dt):
    return _norm(p - pp) / dt > th


_VIRTUAL_NAMES = ("zero", "y_unit", "minus_y_unit", "y_min")


def _with_virtual_points(P: np.ndarray) -> np.ndarray:
    """(T, J, 3) -> (3, T, J + 4), component first: the joints, then the virtual points zero,
    y_unit, minus_y_unit and y_min = (0, lowest joint height of that frame, 0)."""
    T, J, _ = P.shape
    out = np.zeros((3, T, J + 4))
    out[:, :, :J] = P.transpose(2, 0, 1)
    for n, name in enumerate(_VIRTUAL_NAMES[:3]):
        out[:, :, J + n] = np.asarray(_VIRTUAL[name])[:, None]
    out[1, :, J + 3] = P[..., 1].min(axis=1)
    return out


def _columns(names, n_joints: int) -> list[int]:
    return [n_joints + _VIRTUAL_NAMES.index(j) if j in _VIRTUAL_NAMES else JOINT_NAMES.index(j)
            for j in names]


def _threshold(spec) -> float:
    multiple, length = spec
    return multiple * LENGTHS[length]


#: The tests grouped by kind, so each kind is evaluated once for all its tests and frames:
#: kind -> (output positions, the joints each predicate reads, thresholds or angle ranges).
#: The four-joint wrappers' argument mapping (quirk included) is applied here:
#: f_plane / f_nplane / f_angle pass j1..j4 through; f_move(j1..j4) = move(j1, j2, p=j3);
#: f_nmove(j1..j4) = nmove(j1, j2, j3, p=j4); f_fast(j) = fast(j).
_ARGS = {"plane": (0, 1, 2, 3), "nplane": (0, 1, 2, 3), "angle": (0, 1, 2, 3),
         "move": (0, 1, 2), "nmove": (0, 1, 2, 3), "fast": (0,)}


def _group_by_kind(features) -> dict:
    groups = {}
    for pos, (kind, names, spec) in enumerate(features):
        positions, joints, specs = groups.setdefault(kind, ([], [], []))
        positions.append(pos)
        joints.append(tuple(names[a] for a in _ARGS[kind]))
        specs.append(spec if kind == "angle" else _threshold(spec))
    return groups


_GROUPS = _group_by_kind(FEATURES)


def geometric_tests(joints, fps: float = 60, protocol: str = "bailando") -> np.ndarray:
    """The 32 tests at every frame 1 .. T-1: (T, J, 3) joints -> (T-1, 32) bool (zero start inside).

    Vectorised over frames and over the tests of one kind: each predicate sees (3, T-1, n) arrays.
    T >= 2 (each test compares a frame with the one before); fps a positive finite number.
    """
    check_positive("geometric_features fps", fps, "a positive, finite frame rate")
    proto = get_protocol(protocol)
    P = zero_start(as_joints(joints, "joints", min_frames=2), proto)
    dt = proto.geometric_step(fps)
    X = _with_virtual_points(P)
    cur, prev = X[:, 1:], X[:, :-1]                                # frame t and t-1
    out = np.empty((len(P) - 1, N_GEOMETRIC), dtype=bool)
    with np.errstate(divide="ignore", invalid="ignore"):           # NaN compares False (reference)
        for kind, (positions, names, specs) in _GROUPS.items():
            cols = np.array([_columns(n, P.shape[1]) for n in names])   # (n, arity)
            x = [cur[:, :, cols[:, a]] for a in range(cols.shape[1])]   # each (3, T-1, n)
            if kind == "angle":
                lo_hi = np.array(specs, dtype=np.float64).T             # (2, n)
                out[:, positions] = angle(*x, lo_hi)
                continue
            th = np.array(specs)
            if kind == "plane":
                out[:, positions] = plane(*x, th)
            elif kind == "nplane":
                out[:, positions] = nplane(*x, th)
            elif kind == "move":
                j1p, pp = prev[:, :, cols[:, 0]], prev[:, :, cols[:, 2]]
                out[:, positions] = move(x[0], j1p, x[1], x[2], pp, th, dt)
            elif kind == "nmove":
                j1p, pp = prev[:, :, cols[:, 0]], prev[:, :, cols[:, 3]]
                out[:, positions] = nmove(x[0], j1p, x[1], x[2], x[3], pp, th, dt)
            else:  # fast
                out[:, positions] = fast(x[0], prev[:, :, cols[:, 0]], th, dt)
    return out


def geometric_features(joints, fps: float = 60, protocol: str = "bailando") -> np.ndarray:
    """Geometric feature vector of one sequence: the fraction of frames 1 .. T-1 on which each of
    the 32 tests fires.

    joints: (T, J, 3) metres, y-up, J = 24 or 22, T >= 2 (1 frame has no motion to test).
    fps: used only by ``protocol="corrected"`` (published: dt = 1/120 s fixed); must be > 0.
    Returns (32,) float64 in [0, 1].
    """
    return geometric_tests(joints, fps, protocol).mean(axis=0, dtype=np.float64)
