"""The checkers of the course notebooks' exercises (application wiring for the course).

Every checker takes the student's function, draws fresh inputs from a fixed list of seeds (several
cases, edge cases among them, so no hard-coded constant passes), compares the answer with a
reference computed here or by the library, and raises ``AssertionError`` with a sentence that says
what was expected and what was found on which input. When every case passes it prints one
deterministic success line. ``attempt(checker, fn)`` is how a notebook runs one: a wrong answer
prints the sentence instead of a traceback.

Heavy libraries (torch, scipy) are imported inside the checkers that need them.
"""
from __future__ import annotations

import math

import numpy as np

#: The seeds every checker draws its random cases from.
SEEDS = (0, 1, 2, 7)


def attempt(check, *args) -> None:
    """Run ``check(*args)``; on a wrong answer print the checker's sentence (no traceback)."""
    try:
        check(*args)
    except AssertionError as err:
        print(err)


def _not_attempted(got, what: str) -> None:
    if got is None:
        raise AssertionError(f"not attempted yet: your function returned None; {what}")


def _array(got, what: str, case: str, shape) -> np.ndarray:
    _not_attempted(got, f"return {what}")
    try:
        arr = np.asarray(got, dtype=float)
    except (TypeError, ValueError):
        raise AssertionError(f"not yet: on {case} expected {what}, found {type(got).__name__}")
    if arr.shape != tuple(shape):
        raise AssertionError(f"not yet: on {case} expected an array of shape {tuple(shape)}, "
                             f"found shape {arr.shape}")
    return arr


def _close(got: np.ndarray, want: np.ndarray, case: str, hint: str, atol=1e-6, rtol=1e-6):
    if not np.allclose(got, want, atol=atol, rtol=rtol):
        k = np.unravel_index(int(np.argmax(np.abs(got - want))), want.shape) if want.ndim else ()
        where = f" at index {tuple(int(i) for i in k)}" if want.ndim else ""
        raise AssertionError(f"not yet: on {case} expected {float(want[k]):.6g}{where}, "
                             f"found {float(got[k]):.6g} ({hint})")


# ---- 00: forward kinematics ---------------------------------------------------------------------

def check_forward_kinematics(fn) -> None:
    """Notebook 00: ``fn(L, r, parents, offsets)`` -> (24, 3) joints, against
    ``mrdlib.skeleton.forward_kinematics`` on the rest pose and random poses."""
    from mrdlib import rotations
    from mrdlib.skeleton import SMPL24, forward_kinematics

    cases = [("the rest pose at the origin", np.zeros((24, 3)), np.zeros(3))]
    for seed in SEEDS:
        rng = np.random.default_rng(seed)
        cases.append((f"a random pose (seed {seed})", rng.normal(scale=0.6, size=(24, 3)),
                      rng.normal(size=3)))
    for case, aa, root in cases:
        L = rotations.axis_angle_to_matrix(aa)
        want = forward_kinematics(aa[None], root[None])[0]
        got = _array(fn(L, root.copy(), SMPL24.parents, SMPL24.offsets), "a (24, 3) array",
                     case, (24, 3))
        _close(got, want, case, "joint i = parent's position + parent's global rotation @ "
               "offset i; the pelvis is the root", atol=1e-6)
    print("correct: your FK matches mrdlib.skeleton.forward_kinematics")


# ---- 01: bar speed ------------------------------------------------------------------------------

def bar_speed_reference(song):
    """(speeds, keep): mean joint speed (m/s) of every bar of ``song`` that starts at t >= 0 and
    ends inside, and the mask of those bars."""
    fps = song.motion.fps
    j = song.motion.joints()
    v = np.linalg.norm(np.diff(j, axis=0), axis=-1).mean(1) * fps
    starts = song.latents["bar_start"]
    bar = 4 * song.latents["beat_period"]
    keep = (starts >= 0) & (starts + bar <= len(v) / fps)
    return np.array([v[int(round(b * fps)): int(round((b + bar) * fps))].mean()
                     for b in starts[keep]]), keep


#: (style, seconds, seed, dancer) of the songs check_bar_speed draws; the first is the one whose
#: correlation it reports (the notebook's song).
BAR_SPEED_SONGS = (("BR", 20.0, 8, 4), ("JS", 12.0, 1, 0), ("HO", 9.0, 2, 3))


def check_bar_speed(fn) -> None:
    """Notebook 01: ``fn(song)`` -> mean joint speed of each whole bar, on three synthetic songs
    (styles, tempi and lengths differ; some bars start before 0 or end after the song)."""
    from mrdlib.data import synth

    first = None
    for style, secs, seed, dancer in BAR_SPEED_SONGS:
        s = synth.make_song(style, secs, seed=seed, dancer=dancer)
        want, keep = bar_speed_reference(s)
        case = f"the {style} song of {secs:g} s (seed {seed})"
        got = fn(s)
        _not_attempted(got, "return one mean speed per bar")
        got = np.asarray(got, dtype=float).ravel()
        if got.shape != want.shape:
            raise AssertionError(f"not yet: on {case} expected {want.size} bar speeds (bars that "
                                 f"start at t >= 0 and end inside the song), found {got.size}")
        _close(got, want, case, "frames of bar k: round(start * fps) up to round(end * fps), "
               "speed in m/s", atol=1e-6, rtol=1e-6)
        if first is None:
            first = np.corrcoef(want, s.latents["bar_energy"][keep])[0, 1]
    print(f"correct: correlation of bar speed with bar energy = {first:.2f}")


# ---- 02: InfoNCE --------------------------------------------------------------------------------

def check_info_nce(fn) -> None:
    """Notebook 02: ``fn(m, d, logit_scale)`` -> symmetric InfoNCE, against
    ``mrdlib.contrastive.info_nce`` on random unit embeddings at several temperatures."""
    import torch

    from mrdlib.contrastive import info_nce

    g = torch.Generator().manual_seed(7)
    cases = [(2, 0.0, False), (4, 0.0, False), (16, math.log(1 / 0.07), False),
             (32, math.log(100), False), (8, math.log(1 / 0.07), True)]
    for n, scale, skew in cases:
        a = torch.nn.functional.normalize(torch.randn(n, 8, generator=g), dim=-1)
        b = torch.nn.functional.normalize(torch.randn(n, 8, generator=g), dim=-1)
        if skew:           # one direction easier than the other: both terms must be there
            b = torch.nn.functional.normalize(a + 0.3 * b + torch.randn(1, 8, generator=g),
                                              dim=-1)
        want = float(info_nce(a, b, torch.tensor(scale)))
        got = fn(a, b, torch.tensor(scale))
        _not_attempted(got, "return a scalar tensor")
        got = float(got)
        if not math.isclose(got, want, rel_tol=1e-4, abs_tol=1e-5):
            raise AssertionError(f"not yet: N={n}, logit_scale={scale:.2f}: expected {want:.4f}, "
                                 f"found {got:.4f}")
    print("correct: your InfoNCE matches mrdlib.contrastive.info_nce")


# ---- 03: diagonal score -------------------------------------------------------------------------

def check_diagonal_score(fn, learnt=None) -> None:
    """Notebook 03: ``fn(S)`` -> (mean diagonal - mean off-diagonal) / std off-diagonal, against
    ``mrdlib.contrastive.diagonal_score`` on random, diagonal-heavy and (optionally) learnt
    matrices."""
    from mrdlib.contrastive import diagonal_score

    cases = [] if learnt is None else [("learnt", np.asarray(learnt, dtype=float))]
    for seed, n in zip(SEEDS, (12, 2, 5, 30)):
        rng = np.random.default_rng(seed + 3)
        S = rng.normal(size=(n, n))
        cases.append((f"random {n}x{n} (seed {seed})", S))
        cases.append((f"diagonal-heavy {n}x{n} (seed {seed})",
                      S + 3 * np.eye(n) + rng.normal(size=(n, 1))))
    for name, S in cases:
        want = diagonal_score(S)
        got = fn(S.copy())
        _not_attempted(got, "return a float")
        got = float(got)
        if not np.isclose(got, want, rtol=1e-6, atol=1e-9):
            raise AssertionError(f"not yet: on the {name} matrix expected {want:.4f}, "
                                 f"found {got:.4f}")
    print("correct: your diagonal score matches mrdlib.contrastive.diagonal_score")


# ---- 04: velocity threshold ---------------------------------------------------------------------

def check_velocity_threshold(fn) -> None:
    """Notebook 04: ``fn(tail_vel, n_mean, floor, cap)`` -> (24,) T_v, against
    ``mrdlib.graph.edges.thresholds`` on random tails, N in {1, 3, 8}, with values at both clips."""
    from types import SimpleNamespace

    from mrdlib.graph.edges import thresholds

    for seed in SEEDS:
        rng = np.random.default_rng(seed)
        tail = rng.normal(scale=0.5, size=(8, 24, 3)).astype(np.float32)
        for n_mean in (1, 3, 8):
            floor, cap = 0.05, 1.0
            bank = SimpleNamespace(tail_pos=np.zeros((1, 8, 24, 3)), tail_vel=tail[None])
            config = SimpleNamespace(n_mean=n_mean, pos_floor=0.0, pos_cap=1.0,
                                     vel_floor=floor, vel_cap=cap)
            want = thresholds(bank, config)[1][0]
            case = f"a random tail (seed {seed}) with N = {n_mean}"
            got = _array(fn(tail.copy(), n_mean, floor, cap), "a (24,) array", case, (24,))
            _close(got, want, case, "||v_last - mean of the last N velocities|| per joint, "
                   "clipped to [floor, cap]", atol=1e-5)
    print("correct: T_v matches the library")


# ---- 05: dead ends ------------------------------------------------------------------------------

def _random_src(seed: int):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(5, 40))
    src = np.sort(rng.choice(n, size=int(rng.integers(1, 3 * n)), replace=True))
    return src, n


def check_dead_ends(fn, src=None, n_nodes=None) -> None:
    """Notebook 05: ``fn(src, n_nodes)`` -> number of nodes without an outgoing edge, on random
    graphs, one without edges, one whose last nodes are dead ends, and (optionally) the
    notebook's graph, whose count the success line reports."""
    cases = [] if src is None else [("the unpruned graph", np.asarray(src), int(n_nodes))]
    cases += [("a graph without edges (6 nodes)", np.zeros(0, dtype=np.int64), 6),
              ("a graph whose last 3 of 10 nodes are dead ends",
               np.array([0, 0, 1, 2, 3, 3, 4, 5, 6]), 10),
              ("a graph whose node 0 is a dead end", np.array([1, 2, 2, 3]), 4)]
    cases += [(f"a random graph (seed {s})", *_random_src(s)) for s in SEEDS]
    first = None
    for case, s, n in cases:
        want = int(n - len(np.unique(s)))
        got = fn(s.copy(), n)
        _not_attempted(got, "return an int")
        if int(got) != want:
            raise AssertionError(f"not yet: on {case} expected {want} dead ends, found {got} "
                                 "(hint: np.bincount(src, minlength=n_nodes))")
        first = want if first is None else first
    print("correct:", first, "dead ends")


# ---- 06: emission matrix ------------------------------------------------------------------------

def check_emission(fn) -> None:
    """Notebook 06: ``fn(music, clips)`` -> (W, n) matrix of 1 - cos, against
    ``mrdlib.graph.emission_matrix`` on unnormalised embeddings of several shapes and scales."""
    from mrdlib.graph.search import emission_matrix

    shapes = ((5, 7, 8), (1, 3, 4), (6, 1, 2), (9, 9, 16))
    for seed, (w, n, e) in zip(SEEDS, shapes):
        rng = np.random.default_rng(seed)
        m = rng.normal(size=(w, e)) * rng.uniform(0.2, 5, size=(w, 1))
        c = rng.normal(size=(n, e)) * rng.uniform(0.2, 5, size=(n, 1))
        want = emission_matrix(m, c)
        case = f"music ({w}, {e}) and clips ({n}, {e}) (seed {seed})"
        got = _array(fn(m.copy(), c.copy()), "a (W, n) array", case, (w, n))
        _close(got, want, case, "normalise both sides to unit length first")
    print("correct: your emission matrix matches")


# ---- 07: forward process ------------------------------------------------------------------------

def check_q_sample(fn, schedule) -> None:
    """Notebook 07: ``fn(x0, t, noise)`` -> sqrt(abar_t) x0 + sqrt(1 - abar_t) eps, against
    ``schedule.q_sample`` at t = 0, 1, small, middle and T - 1, with one t per batch item."""
    import torch

    T = schedule.n_steps
    g = torch.Generator().manual_seed(1)
    x, e = torch.randn(3, 8, 151, generator=g), torch.randn(3, 8, 151, generator=g)
    for ts in ((0, 0, 0), (1, 1, 1), (8, 8, 8), (T // 2,) * 3, (T - 1,) * 3, (0, T // 3, T - 1)):
        tt = torch.tensor(ts)
        want = schedule.q_sample(x, tt, e)
        got = fn(x.clone(), tt, e.clone())
        _not_attempted(got, "return a tensor like x0")
        got = torch.as_tensor(got).float()
        if got.shape != want.shape or not torch.allclose(got, want.float(), atol=1e-5):
            where = f"t = {ts[0]}" if len(set(ts)) == 1 else f"t = {list(ts)} (one per item)"
            raise AssertionError(f"not yet: differs from the library at {where}")
    print("correct: your forward process matches q_sample")


# ---- 08: beat align score -----------------------------------------------------------------------

def check_bas(fn) -> None:
    """Notebook 08: ``fn(motion_beats_s, music_beats_s)`` -> Bailando's BAS, against
    ``mrdlib.metrics.beats.alignment`` (music beats look for motion beats, sigma 0.05 s)."""
    from mrdlib.metrics.beats import alignment

    cases = [("one beat each, 30 ms apart", np.array([1.03]), np.array([1.0]))]
    for seed in SEEDS:
        rng = np.random.default_rng(seed)
        music = np.sort(rng.uniform(0, 10, size=int(rng.integers(8, 20))))
        motion = np.sort(rng.uniform(0, 10, size=int(rng.integers(3, 30))))
        cases.append((f"random beats (seed {seed}: {len(motion)} motion, {len(music)} music)",
                      motion, music))
    for case, motion, music in cases:
        want = alignment(music, motion, 0.05)
        got = fn(motion.copy(), music.copy())
        _not_attempted(got, "return a float")
        if abs(float(got) - want) > 1e-9:
            raise AssertionError(f"Exercise: not yet: on {case} expected BAS {want:.4f}, found "
                                 f"{float(got):.4f}; see the equation in section 5")
    print("Exercise: correct, your BAS equals the library's.")


# ---- 09: tempo change ---------------------------------------------------------------------------

def tempo_change_reference(beat_times) -> float:
    """The beat b_{i+1} between the two intervals whose median-filtered tempi differ most."""
    from scipy.ndimage import median_filter

    b = np.asarray(beat_times, dtype=float)
    tempo = median_filter(60 / np.diff(b), 5, mode="nearest")
    return float(b[np.argmax(np.abs(np.diff(tempo))) + 1])


def _tempo_grid(seed: int, bpm_a: float, bpm_b: float, change_s: float, end_s: float,
                missing: int | None):
    rng = np.random.default_rng(seed)
    b = np.concatenate([np.arange(0, change_s, 60 / bpm_a),
                        change_s + np.arange(0, end_s - change_s, 60 / bpm_b)])
    b = b + rng.uniform(-0.004, 0.004, size=b.shape)
    return b if missing is None else np.delete(b, missing)


#: (seed, BPM before, BPM after, change (s), end (s), index of a missed beat or None)
TEMPO_GRIDS = ((0, 100, 140, 30, 50, 10), (1, 140, 100, 12, 40, 40), (2, 90, 120, 5, 25, None),
               (7, 128, 96, 40, 45, 3))


def check_tempo_change(fn, song_beats=None) -> None:
    """Notebook 09: ``fn(beat_times)`` -> time of the beat where the median-filtered tempo jumps,
    on jittered grids (speeding up and slowing down, a missed beat, a change near either end)
    and (optionally) a song's beats, whose change time the success line reports."""
    cases = [(f"a {a} -> {b} BPM grid changing at {c} s" +
              ("" if miss is None else f" with beat {miss} missing"),
              _tempo_grid(seed, a, b, c, end, miss)) for seed, a, b, c, end, miss in TEMPO_GRIDS]
    if song_beats is not None:
        cases.append(("the song's beats", np.asarray(song_beats, dtype=float)))
    for case, beats in cases:
        want = tempo_change_reference(beats)
        got = fn(beats.copy())
        _not_attempted(got, "return a time in seconds")
        if abs(float(got) - want) > 1e-6:
            raise AssertionError(f"not yet: on {case} expected the beat at {want:.3f} s, found "
                                 f"{float(got):.3f} s; median-filter the tempo, take the largest "
                                 "jump, and return the beat between the two intervals")
    if song_beats is not None:
        print("correct: the tempo changes at", round(want), "s of the song")
    else:
        print("correct: you found the tempo change on every grid")


# ---- 10: beats from a tempo map -----------------------------------------------------------------

def tempo_map_cases():
    """(name, tempo map, duration (s), true beats) of check_tempo_map_beats: a hand-made map,
    the tempo-change song and the ramp of ``gm_music`` (its MIDI truth), a single tempo."""
    from mrdlib.data import gm_music

    cases = [("a hand-made map 120 -> 60 BPM at 4 s", [(0.0, 120.0), (4.0, 60.0)], 8.0,
              np.r_[np.arange(8) * 0.5, 4.0, 5.0, 6.0, 7.0]),
             ("one tempo, 96 BPM over 5 s", [(0.0, 96.0)], 5.0, np.arange(8) * 0.625)]
    for name in ("tempo_change_96_132", "tempo_ramp_80_140"):
        spec = gm_music.song_spec(name)
        truth = gm_music.ground_truth(spec)
        cases.append((f"the tempo map of {name}", [tuple(x) for x in truth.tempo_map],
                      spec.duration_s - gm_music.LAST_ONSET_S, np.asarray(truth.beats_s)))
    return cases


def check_tempo_map_beats(fn) -> None:
    """Notebook 10: ``fn(tempo_map, duration_s)`` -> beat times, against the truth ``gm_music``
    writes its MIDI from (and hand-made maps)."""
    for case, tm, dur, want in tempo_map_cases():
        got = fn(list(tm), dur)
        _not_attempted(got, "return an array of beat times in seconds")
        got = np.asarray(got, dtype=float).ravel()
        if got.shape != want.shape:
            raise AssertionError(f"not yet: on {case} over {dur:g} s expected {want.size} beats "
                                 f"(the first at 0, the last strictly before duration_s), "
                                 f"found {got.size}")
        if not np.allclose(got, want, atol=1e-6):
            k = int(np.argmax(np.abs(got - want) > 1e-6))
            raise AssertionError(f"not yet: on {case}, beat {k} at {got[k]:.4f} s, expected "
                                 f"{want[k]:.4f} s (is the tempo of each beat the one in force "
                                 "at its start?)")
    print("correct: your beats equal the MIDI truth on all the tempo maps")
