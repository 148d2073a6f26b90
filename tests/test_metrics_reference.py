"""Parity of mrdlib.metrics with a straightforward per-frame reference, on real AIST++ motions.

The reference below is a literal, loop-by-loop transcription of the evaluation protocol (Bailando's;
one frame, one joint, one feature at a time, as the public implementations are written), kept
independent of the library: no code is shared with mrdlib.metrics. ``benchmarks/metrics.py`` also
times it.
"""
from __future__ import annotations

import numpy as np
import pytest
from scipy.ndimage import gaussian_filter1d
from scipy.signal import argrelextrema

from mrdlib import metrics
from mrdlib.data import aistpp

RTOL = 1e-6

# ---------------------------------------------------------------------------------------------
# The reference (the evaluation protocol, transcribed literally)
# ---------------------------------------------------------------------------------------------
NAMES = ["root", "lhip", "rhip", "belly", "lknee", "rknee", "spine", "lankle", "rankle", "chest",
         "ltoes", "rtoes", "neck", "linshoulder", "rinshoulder", "head", "lshoulder", "rshoulder",
         "lelbow", "relbow", "lwrist", "rwrist", "lhand", "rhand"]
HL, SW, HW = 0.256838, 0.390848, 0.119247


def ref_zero_start(P):
    P = np.array(P, dtype=np.float64)
    return P - P[0:1, 0:1, :]


def ref_kinetic(P, dt=1 / 60, bug=True):
    """72-D kinetic features, one joint and one frame at a time."""
    P = ref_zero_start(P)
    T, J, _ = P.shape
    out = []
    for j in range(J):
        ke_h = ke_v = ee = 0.0
        for i in range(1, T):
            v, n = np.zeros(3), 0
            for m in range(-2, 3):
                k = i + m
                if k - 1 < 0 or k > T - 1:
                    continue
                v += P[k, j] - P[k - 1, j]
                n += 1
            v = v / (n * dt)
            ke_h += np.linalg.norm([v[0], v[2]]) ** 2
            ke_v += abs(v[1]) ** 2
            acc, n2 = np.zeros(3), 0
            for m in range(-2, 3):
                k = i + m
                if k - 1 < 0 or k + 1 > T - 1:
                    continue
                v2 = (P[k + 1, j] - P[k, j]) / dt
                v1 = P[k, j] - P[k - 1, j] / dt if bug else (P[k, j] - P[k - 1, j]) / dt
                acc += (v2 - v1) / dt
                n2 += 1
            if n2:
                ee += np.linalg.norm(acc / n2)
        out += [ke_h / (T - 1), ke_v / (T - 1), ee / (T - 1)]
    return np.array(out)


class RefManual:
    """The 32 geometric tests, one frame at a time, through the four-joint wrappers."""

    def __init__(self, P, dt=1 / 120):
        self.P, self.t, self.dt = ref_zero_start(P), 1, dt

    def pos(self, name):
        if name == "zero":
            return np.array([0.0, 0.0, 0.0])
        if name == "y_unit":
            return np.array([0.0, 1.0, 0.0])
        if name == "minus_y_unit":
            return np.array([0.0, -1.0, 0.0])
        if name == "y_min":
            return np.array([0.0, min(p[1] for p in self.P[self.t]), 0.0])
        return self.P[self.t, NAMES.index(name)]

    def prev(self, name):
        return self.P[self.t - 1, NAMES.index(name)]

    @staticmethod
    def plane(a, b, c, p, th):
        n = np.cross(c - a, b - a)
        return np.dot(n, p - a) / np.linalg.norm(n) > th

    @staticmethod
    def nplane(n1, n2, a, p, th):
        n = n2 - n1
        return np.dot(n, p - a) / np.linalg.norm(n) > th

    @staticmethod
    def angle(j1, j2, k1, k2, rng):
        j, k = j2 - j1, k2 - k1
        a = np.degrees(np.arccos(np.dot(j, k) / (np.linalg.norm(j) * np.linalg.norm(k))))
        return rng[0] < a < rng[1]

    def move(self, j1, j2, p, th):
        vel = (self.pos(p) - self.pos(j1)) - (self.prev(p) - self.prev(j1))
        d = self.pos(j2) - self.pos(j1)
        return (np.dot(vel, d) / np.linalg.norm(d)) / self.dt > th

    def nmove(self, j1, j2, j3, p, th):
        vel = (self.pos(p) - self.pos(j1)) - (self.prev(p) - self.prev(j1))
        d = np.cross(self.pos(j3) - self.pos(j1), self.pos(j2) - self.pos(j1))
        return (np.dot(vel, d) / np.linalg.norm(d)) / self.dt > th

    def fast(self, p, th):
        return np.linalg.norm(self.pos(p) - self.prev(p)) / self.dt > th

    def f_move(self, j1, j2, j3, j4, th):
        return self.move(j1, j2, j3, th)                     # j4 ignored (quirk)

    def f_nmove(self, j1, j2, j3, j4, th):
        return self.nmove(j1, j2, j3, j4, th)

    def f_plane(self, j1, j2, j3, j4, th):
        return self.plane(*[self.pos(j) for j in (j1, j2, j3, j4)], th)

    def f_nplane(self, j1, j2, j3, j4, th):
        return self.nplane(*[self.pos(j) for j in (j1, j2, j3, j4)], th)

    def f_angle(self, j1, j2, j3, j4, rng):
        return self.angle(*[self.pos(j) for j in (j1, j2, j3, j4)], rng)

    def f_fast(self, j, th):
        return self.fast(j, th)

    def frame(self):
        f = self
        return [
            f.f_nmove("neck", "rhip", "lhip", "rwrist", 1.8 * HL),
            f.f_nmove("neck", "lhip", "rhip", "lwrist", 1.8 * HL),
            f.f_nplane("chest", "neck", "neck", "rwrist", 0.2 * HL),
            f.f_nplane("chest", "neck", "neck", "lwrist", 0.2 * HL),
            f.f_move("belly", "chest", "chest", "rwrist", 1.8 * HL),
            f.f_move("belly", "chest", "chest", "lwrist", 1.8 * HL),
            f.f_angle("relbow", "rshoulder", "relbow", "rwrist", [0, 110]),
            f.f_angle("lelbow", "lshoulder", "lelbow", "lwrist", [0, 110]),
            f.f_nplane("lshoulder", "rshoulder", "lwrist", "rwrist", 2.5 * SW),
            f.f_move("lwrist", "rwrist", "rwrist", "lwrist", 1.4 * HL),
            f.f_move("rwrist", "root", "lwrist", "root", 1.4 * HL),
            f.f_move("lwrist", "root", "rwrist", "root", 1.4 * HL),
            f.f_fast("rwrist", 2.5 * HL),
            f.f_fast("lwrist", 2.5 * HL),
            f.f_plane("root", "lhip", "ltoes", "rankle", 0.38 * HL),
            f.f_plane("root", "rhip", "rtoes", "lankle", 0.38 * HL),
            f.f_nplane("zero", "y_unit", "y_min", "rankle", 1.2 * HL),
            f.f_nplane("zero", "y_unit", "y_min", "lankle", 1.2 * HL),
            f.f_nplane("lhip", "rhip", "lankle", "rankle", 2.1 * HW),
            f.f_angle("rknee", "rhip", "rknee", "rankle", [0, 110]),
            f.f_angle("lknee", "lhip", "lknee", "lankle", [0, 110]),
            f.f_fast("rankle", 2.5 * HL),
            f.f_fast("lankle", 2.5 * HL),
            f.f_angle("neck", "root", "rshoulder", "relbow", [25, 180]),
            f.f_angle("neck", "root", "lshoulder", "lelbow", [25, 180]),
            f.f_angle("neck", "root", "rhip", "rknee", [50, 180]),
            f.f_angle("neck", "root", "lhip", "lknee", [50, 180]),
            f.f_plane("rankle", "neck", "lankle", "root", 0.5 * HL),
            f.f_angle("neck", "root", "zero", "y_unit", [70, 110]),
            f.f_nplane("zero", "minus_y_unit", "y_min", "rwrist", -1.2 * HL),
            f.f_nplane("zero", "minus_y_unit", "y_min", "lwrist", -1.2 * HL),
            f.f_fast("root", 2.3 * HL),
        ]


def ref_geometric(P, dt=1 / 120):
    f = RefManual(P, dt)
    rows = []
    with np.errstate(divide="ignore", invalid="ignore"):
        for t in range(1, len(f.P)):
            f.t = t
            rows.append(f.frame())
    return np.array(rows, dtype=np.float64).mean(axis=0)


def ref_normalise(F, G):
    """Normalise F by G's per-dimension mean and population std, with loops."""
    out = np.zeros_like(F)
    for d in range(F.shape[1]):
        mu = sum(G[:, d]) / len(G)
        sd = np.sqrt(sum((g - mu) ** 2 for g in G[:, d]) / len(G))
        out[:, d] = (F[:, d] - mu) / (sd + 1e-10)
    return out


def ref_fid(A, B):
    """Fréchet distance with covariances by explicit sums and tr sqrtm(S1 S2) from eigenvalues."""
    def mean_cov(X):
        mu = X.sum(0) / len(X)
        S = sum(np.outer(x - mu, x - mu) for x in X) / (len(X) - 1)
        return mu, S
    mu1, S1 = mean_cov(A)
    mu2, S2 = mean_cov(B)
    eig = np.linalg.eigvals(S1 @ S2)                       # real and >= 0 up to rounding
    tr_sqrt = np.sqrt(np.clip(eig.real, 0, None)).sum()
    return float(((mu1 - mu2) ** 2).sum() + np.trace(S1) + np.trace(S2) - 2 * tr_sqrt)


def ref_diversity(F):
    total, n = 0.0, len(F)
    for i in range(n):
        for j in range(i + 1, n):
            total += np.linalg.norm(F[i] - F[j])
    return total / ((n * n - n) / 2)


def ref_bas_frames(P, music_beat_frames, smooth=5, sigma=3):
    """Bailando's frame-based BAS: beats are frame indices at the motion's rate."""
    vel = np.mean(np.sqrt(np.sum((P[1:] - P[:-1]) ** 2, axis=2)), axis=1)
    vel = gaussian_filter1d(vel, smooth)
    motion = argrelextrema(vel, np.less)[0]
    music = [b for b in music_beat_frames if b < len(vel)]
    total = 0.0
    for b in music:
        total += np.exp(-np.min((motion - b) ** 2) / 2 / sigma ** 2)
    return total / len(music)


def ref_bas_fact(P, music_beat_frames, sigma=3):
    """FACT's BAS (AI Choreographer's calculate_beat_scores): unsmoothed envelope with a leading
    zero, minima over 10 frames each side, each motion beat to its nearest music beat."""
    velocity = np.zeros_like(P)
    velocity[1:] = P[1:] - P[:-1]
    envelope = np.sum(np.linalg.norm(velocity, axis=2), axis=1)
    motion = argrelextrema(envelope, np.less, axis=0, order=10)[0]
    music = np.array([b for b in music_beat_frames if b < len(P) - 1])
    scores = []
    for m in motion:
        dists = np.abs(music - m).astype(np.float64)
        scores.append(np.exp(-dists[np.argmin(dists)] ** 2 / 2 / sigma ** 2))
    return sum(scores) / len(scores)


def ref_pfc_zup(P30):
    """EDGE's PFC written for z-up joints at 30 fps (the caller converts y-up -> z-up)."""
    up, flat, DT = 2, [0, 1], 1 / 30
    root_v = (P30[1:, 0, :] - P30[:-1, 0, :]) / DT
    root_a = (root_v[1:] - root_v[:-1]) / DT
    root_a[:, up] = np.maximum(root_a[:, up], 0)
    root_a = np.linalg.norm(root_a, axis=-1)
    root_a = root_a / root_a.max()
    feet = P30[:, [7, 10, 8, 11]]
    total = 0.0
    for t in range(len(root_a)):
        v = [np.linalg.norm(feet[t + 2, f, flat] - feet[t + 1, f, flat]) for f in range(4)]
        total += min(v[0], v[1]) * min(v[2], v[3]) * root_a[t]
    return 10000 * total / len(root_a)


def y_up_to_z_up(P):
    return np.stack([P[..., 0], -P[..., 2], P[..., 1]], axis=-1)


# ---------------------------------------------------------------------------------------------
# Data: the four real AIST++ dances (60 fps), the long one cropped to keep the loops quick
# ---------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def real_joints(real_paths):
    return [aistpp.load_motion(p).joints()[:700] for p in real_paths]


@pytest.fixture(scope="module")
def reference_features(real_joints):
    return {"kinetic": [ref_kinetic(P) for P in real_joints],
            "geometric": [ref_geometric(P) for P in real_joints]}


def test_kinetic_features_match_reference_on_real_aistpp(real_joints, reference_features):
    for P, ref in zip(real_joints, reference_features["kinetic"]):
        got = metrics.kinetic_features(P)
        assert got.shape == (72,) and got.dtype == np.float64
        np.testing.assert_allclose(got, ref, rtol=RTOL, atol=0)


def test_kinetic_corrected_matches_reference(real_joints):
    P = real_joints[-1][:300]
    got = metrics.kinetic_features(P, fps=60, protocol="corrected")
    np.testing.assert_allclose(got, ref_kinetic(P, dt=1 / 60, bug=False), rtol=RTOL)
    got30 = metrics.kinetic_features(P[::2], fps=30, protocol="corrected")
    np.testing.assert_allclose(got30, ref_kinetic(P[::2], dt=1 / 30, bug=False), rtol=RTOL)


def test_geometric_features_match_reference_on_real_aistpp(real_joints, reference_features):
    for P, ref in zip(real_joints, reference_features["geometric"]):
        got = metrics.geometric_features(P)
        assert got.shape == (32,)
        np.testing.assert_allclose(got, ref, rtol=RTOL, atol=0)
        assert 0 < got.mean() < 1                          # the tests do fire on real dance


def test_geometric_tests_per_frame_match_reference(real_joints):
    P = real_joints[0][:120]
    f = RefManual(P)
    got = metrics.geometric_tests(P)
    for t in range(1, len(P)):
        f.t = t
        assert got[t - 1].tolist() == f.frame(), f"frame {t}"


def _windows(joints, length=200, stride=100):
    return [P[s:s + length] for P in joints for s in range(0, len(P) - length + 1, stride)]


def test_quality_metrics_match_reference(real_joints):
    pool = _windows(real_joints)                           # 20+ real windows, mixed dancers
    generated = pool[::3]
    got = metrics.quality_metrics(generated, pool, cache=None)
    for kind, tag, ref_feat in (("kinetic", "k", ref_kinetic), ("geometric", "g", ref_geometric)):
        F_gt = np.stack([ref_feat(P) for P in pool])
        F_gen = np.stack([ref_feat(P) for P in generated])
        gen_n, gt_n = ref_normalise(F_gen, F_gt), ref_normalise(F_gt, F_gt)
        assert got[f"FID_{tag}"] == pytest.approx(ref_fid(gen_n, gt_n), rel=RTOL)
        assert got[f"Div_{tag}"] == pytest.approx(ref_diversity(gen_n), rel=RTOL)


@pytest.mark.parametrize("offset", [0, 7, 19])
def test_bas_matches_bailando_frame_formula(real_joints, offset):
    for P in real_joints:
        frames = np.arange(offset, len(P), 36)             # a 100 bpm metronome at 60 fps
        got = metrics.beat_align_score(P, frames / 60.0, fps=60)
        assert got == pytest.approx(ref_bas_frames(P, frames), rel=RTOL)


def test_bas_fact_variant_matches_facts_formula(real_joints):
    for P in real_joints:
        frames = np.arange(11, len(P), 36)
        got = metrics.beat_align_score(P, frames / 60.0, fps=60, variant="fact")
        assert got == pytest.approx(ref_bas_fact(P, frames), rel=RTOL)


def test_bas_lodge_variant_matches_frame_formula_at_30fps(real_joints):
    P30 = real_joints[-1][::2]
    frames = np.arange(4, len(P30), 18)
    got = metrics.beat_align_score(P30, frames / 30.0, fps=30, variant="lodge")
    assert got == pytest.approx(ref_bas_frames(P30, frames), rel=RTOL)


def test_pfc_matches_edge_formula_in_z_up(real_joints):
    for P in real_joints:
        P30 = P[::2]
        assert metrics.pfc(P30, fps=30) == pytest.approx(ref_pfc_zup(y_up_to_z_up(P30)), rel=RTOL)
        # 60 fps input is resampled to 30 fps: exactly every other frame
        assert metrics.pfc(P, fps=60) == pytest.approx(metrics.pfc(P30, fps=30), rel=1e-12)


def test_vectorised_equals_reference_on_random_walks():
    rng = np.random.default_rng(3)
    for T in (2, 3, 4, 5, 9):                               # the window edge cases
        P = np.cumsum(rng.normal(0, 0.02, (T, 24, 3)), axis=0)
        np.testing.assert_allclose(metrics.kinetic_features(P), ref_kinetic(P), rtol=1e-9)
        np.testing.assert_allclose(metrics.geometric_features(P), ref_geometric(P), rtol=1e-9)
