"""The course's exercise checkers accept the reference solution and reject typical wrong answers:
a hard-coded constant (the value of one case), an off-by-one, and a conceptual slip."""
import math

import numpy as np
import pytest
import torch
from scipy.ndimage import median_filter

from mrdlib.course import exercises as ex
from mrdlib.data import gm_music, synth
from mrdlib.diffusion.schedule import Schedule
from mrdlib.skeleton import SMPL24


def rejects(check, fn, *args):
    with pytest.raises(AssertionError, match="not yet|not attempted"):
        check(fn, *args)


# ---- 00 ---------------------------------------------------------------------------------------

def fk(L, r, parents, offsets, chain=True, root=True):
    G, p = np.zeros((24, 3, 3)), np.zeros((24, 3))
    for i, k in enumerate(parents):
        if k < 0:
            G[i], p[i] = L[i], (r if root else 0)
        else:
            G[i] = (G[k] if chain else np.eye(3)) @ L[i]
            p[i] = p[k] + (G[k] if chain else L[k]) @ offsets[i]
    return p


def test_forward_kinematics(capsys):
    ex.check_forward_kinematics(fk)
    out = capsys.readouterr().out
    assert out == "correct: your FK matches mrdlib.skeleton.forward_kinematics\n"
    rest = fk(np.tile(np.eye(3), (24, 1, 1)), np.zeros(3), SMPL24.parents, SMPL24.offsets)
    rejects(ex.check_forward_kinematics, lambda *a: rest)                          # constant
    rejects(ex.check_forward_kinematics, lambda *a: np.roll(fk(*a), 1, axis=0))     # shifted joint
    rejects(ex.check_forward_kinematics, lambda *a: fk(*a, chain=False))  # local, not global R
    rejects(ex.check_forward_kinematics, lambda *a: fk(*a, root=False))   # root translation lost
    rejects(ex.check_forward_kinematics, lambda *a: None)


# ---- 01 ---------------------------------------------------------------------------------------

def bar_speed(song, shift=0, per_frame=False, partial=False):
    j = song.motion.joints()
    fps = song.motion.fps
    v = np.linalg.norm(np.diff(j, axis=0), axis=-1).mean(1) * (1 if per_frame else fps)
    starts, bar = song.latents["bar_start"], 4 * song.latents["beat_period"]
    keep = (starts >= 0) & ((starts + bar <= len(v) / fps) | partial)
    return np.array([v[int(round(b * fps)) + shift: int(round((b + bar) * fps)) + shift].mean()
                     for b in starts[keep]])


@pytest.mark.filterwarnings("ignore::RuntimeWarning")   # a partial bar past the end is empty
def test_bar_speed(capsys):
    ex.check_bar_speed(bar_speed)
    assert capsys.readouterr().out.startswith("correct: correlation of bar speed with bar energy")
    first = bar_speed(synth.make_song(*ex.BAR_SPEED_SONGS[0][:2], seed=8, dancer=4))
    rejects(ex.check_bar_speed, lambda s: first)                                 # constant
    rejects(ex.check_bar_speed, lambda s: bar_speed(s, shift=3))                 # frames + 3
    rejects(ex.check_bar_speed, lambda s: bar_speed(s, shift=1))                 # frames + 1
    rejects(ex.check_bar_speed, lambda s: bar_speed(s, per_frame=True))          # m/frame
    rejects(ex.check_bar_speed, lambda s: bar_speed(s, partial=True))            # partial bars
    rejects(ex.check_bar_speed, lambda s: np.zeros(0))                           # the stub


# ---- 02 ---------------------------------------------------------------------------------------

def info_nce(m, d, logit_scale, shift=0, both=True, exp=True):
    logits = (logit_scale.exp() if exp else logit_scale) * m @ d.T
    labels = (torch.arange(len(m)) + shift) % len(m)
    ce = torch.nn.functional.cross_entropy
    return (ce(logits, labels) + ce(logits.T, labels)) / 2 if both else ce(logits, labels)


def test_info_nce(capsys):
    ex.check_info_nce(info_nce)
    assert capsys.readouterr().out == "correct: your InfoNCE matches mrdlib.contrastive.info_nce\n"
    rejects(ex.check_info_nce, lambda m, d, s: torch.tensor(math.log(2)))   # the N = 2 value-ish
    rejects(ex.check_info_nce, lambda *a: info_nce(*a, shift=1))            # labels off by one
    rejects(ex.check_info_nce, lambda *a: info_nce(*a, both=False))         # one direction only
    rejects(ex.check_info_nce, lambda *a: info_nce(*a, exp=False))          # scale not exp'd
    rejects(ex.check_info_nce, lambda *a: torch.tensor(0.0))                # the stub


# ---- 03 ---------------------------------------------------------------------------------------

def diagonal_score(S, k=0, whole=False):
    S = np.asarray(S, dtype=float)
    diag = np.diagonal(S, k)
    off = S[~np.eye(len(S), dtype=bool)]
    if whole:
        return (diag.mean() - S.mean()) / S.std()
    return (diag.mean() - off.mean()) / off.std()


def test_diagonal_score(capsys):
    ex.check_diagonal_score(diagonal_score)
    out = capsys.readouterr().out
    assert out == "correct: your diagonal score matches mrdlib.contrastive.diagonal_score\n"
    S = np.random.default_rng(3).normal(size=(12, 12))
    ex.check_diagonal_score(diagonal_score, S)
    value = diagonal_score(np.random.default_rng(3).normal(size=(12, 12)))
    rejects(ex.check_diagonal_score, lambda S: value)                            # constant
    rejects(ex.check_diagonal_score, lambda S: diagonal_score(S, k=1))           # next diagonal
    rejects(ex.check_diagonal_score, lambda S: diagonal_score(S, whole=True))    # diagonal kept
    rejects(ex.check_diagonal_score, lambda S: 0.0)                              # the stub


# ---- 04 ---------------------------------------------------------------------------------------

def t_v(tail_vel, n_mean, floor, cap, extra=0, clip=True, axis=-1):
    tail = np.asarray(tail_vel, dtype=np.float64)
    d = np.linalg.norm(tail[-1] - tail[-(n_mean + extra):].mean(axis=0), axis=axis)
    return np.clip(d, floor, cap) if clip else d


def test_velocity_threshold(capsys):
    ex.check_velocity_threshold(t_v)
    assert capsys.readouterr().out == "correct: T_v matches the library\n"
    tail = np.random.default_rng(0).normal(scale=0.5, size=(8, 24, 3)).astype(np.float32)
    value = t_v(tail, 1, 0.05, 1.0)
    rejects(ex.check_velocity_threshold, lambda *a: value)                       # constant
    rejects(ex.check_velocity_threshold, lambda *a: t_v(*a, extra=1))            # N + 1 frames
    rejects(ex.check_velocity_threshold, lambda *a: t_v(*a, clip=False))         # no clipping
    rejects(ex.check_velocity_threshold,
            lambda tv, n, f, c: t_v(tv, 8, f, c))                                # all 8 frames
    rejects(ex.check_velocity_threshold, lambda *a: None)                        # the stub


# ---- 05 ---------------------------------------------------------------------------------------

def dead_ends(src, n_nodes):
    return int((np.bincount(src, minlength=n_nodes) == 0).sum())


def test_dead_ends(capsys):
    ex.check_dead_ends(dead_ends)
    assert capsys.readouterr().out == "correct: 6 dead ends\n"
    src = np.array([0, 0, 2, 2, 3])
    ex.check_dead_ends(dead_ends, src, 6)
    assert capsys.readouterr().out == "correct: 3 dead ends\n"
    rejects(ex.check_dead_ends, lambda s, n: 2)                                  # `return 2`
    rejects(ex.check_dead_ends, lambda s, n: n - len(np.unique(s)) - 1)          # off by one
    rejects(ex.check_dead_ends,
            lambda s, n: int((np.bincount(s) == 0).sum()))                       # no minlength
    rejects(ex.check_dead_ends,
            lambda s, n: int(np.sum(np.diff(s) > 1)))                            # gaps, not nodes
    rejects(ex.check_dead_ends, lambda s, n: None)                               # the stub


# ---- 06 ---------------------------------------------------------------------------------------

def unit(x):
    return x / np.linalg.norm(x, axis=1, keepdims=True)


def emission(music, clips):
    return 1 - unit(music) @ unit(clips).T


def test_emission(capsys):
    ex.check_emission(emission)
    assert capsys.readouterr().out == "correct: your emission matrix matches\n"
    rng = np.random.default_rng(0)
    value = emission(rng.normal(size=(5, 8)), rng.normal(size=(7, 8)))
    rejects(ex.check_emission, lambda m, c: value)                               # constant
    rejects(ex.check_emission, lambda m, c: np.roll(emission(m, c), 1, axis=1))  # shifted clip
    rejects(ex.check_emission, lambda m, c: 1 - m @ c.T)                         # not normalised
    rejects(ex.check_emission, lambda m, c: 1 - unit(m) @ c.T)                   # one side only
    rejects(ex.check_emission, lambda m, c: unit(m) @ unit(c).T)                 # cos, not 1-cos
    rejects(ex.check_emission, lambda m, c: emission(c, m))                      # transposed


# ---- 07 ---------------------------------------------------------------------------------------

SCHEDULE = Schedule.cosine(100)


def q_sample(x0, t, noise, ac=None, shift=0, sqrt=True):
    ac = SCHEDULE.alphas_cumprod if ac is None else ac
    a = ac[(t - shift).clamp(min=0)].float().view(-1, *([1] * (x0.dim() - 1)))
    return (a.sqrt() * x0 + (1 - a).sqrt() * noise) if sqrt else a * x0 + (1 - a) * noise


def test_q_sample(capsys):
    ex.check_q_sample(q_sample, SCHEDULE)
    assert capsys.readouterr().out == "correct: your forward process matches q_sample\n"
    g = torch.Generator().manual_seed(1)
    x, e = torch.randn(3, 8, 151, generator=g), torch.randn(3, 8, 151, generator=g)
    fixed = q_sample(x, torch.tensor([0, 0, 0]), e)
    rejects(ex.check_q_sample, lambda x0, t, n: fixed, SCHEDULE)                 # constant
    rejects(ex.check_q_sample, lambda *a: q_sample(*a, shift=1), SCHEDULE)       # abar_{t-1}
    rejects(ex.check_q_sample, lambda *a: q_sample(*a, ac=1 - SCHEDULE.betas),
            SCHEDULE)                                                            # alpha, not abar
    rejects(ex.check_q_sample, lambda *a: q_sample(*a, sqrt=False), SCHEDULE)    # no square roots
    rejects(ex.check_q_sample, lambda x0, t, n: x0, SCHEDULE)                    # the stub


# ---- 08 ---------------------------------------------------------------------------------------

def bas(motion_beats_s, music_beats_s, sigma_s=0.05, swap=False, two=2):
    a, b = np.asarray(motion_beats_s), np.asarray(music_beats_s)
    if swap:
        a, b = b, a
    d = a[None, :] - b[:, None]
    return float(np.exp(-(d ** 2).min(axis=1) / (two * sigma_s ** 2)).mean())


def test_bas(capsys):
    ex.check_bas(bas)
    assert capsys.readouterr().out == "Exercise: correct, your BAS equals the library's.\n"
    value = bas([1.03], [1.0])
    rejects(ex.check_bas, lambda mo, mu: value)                                  # constant
    rejects(ex.check_bas, lambda mo, mu: bas(mo + 1 / 60, mu))                   # a frame late
    rejects(ex.check_bas, lambda mo, mu: bas(mo, mu, swap=True))                 # FACT's direction
    rejects(ex.check_bas, lambda mo, mu: bas(mo, mu, two=1))                     # no factor 2
    rejects(ex.check_bas, lambda mo, mu: 0.0)                                    # the stub


# ---- 09 ---------------------------------------------------------------------------------------

def tempo_change(beat_times, step=1, filtered=True):
    b = np.asarray(beat_times)
    tempo = 60 / np.diff(b)
    if filtered:
        tempo = median_filter(tempo, 5, mode="nearest")
    return float(b[np.argmax(np.abs(np.diff(tempo))) + step])


def test_tempo_change(capsys):
    ex.check_tempo_change(tempo_change)
    assert capsys.readouterr().out == "correct: you found the tempo change on every grid\n"
    song = np.concatenate([np.arange(0, 20, 0.5), 20 + np.arange(0, 10, 0.4)])
    ex.check_tempo_change(tempo_change, song)
    assert capsys.readouterr().out == "correct: the tempo changes at 20 s of the song\n"
    rejects(ex.check_tempo_change, lambda b: 30.0)                               # constant
    rejects(ex.check_tempo_change, lambda b: tempo_change(b, step=0))            # the beat before
    rejects(ex.check_tempo_change, lambda b: tempo_change(b, step=2))            # the beat after
    rejects(ex.check_tempo_change, lambda b: tempo_change(b, filtered=False))    # no median
    rejects(ex.check_tempo_change, lambda b: None)                               # the stub


# ---- 10 ---------------------------------------------------------------------------------------

def beats_from_tempo_map(tempo_map, duration_s):
    times = np.array([t for t, _ in tempo_map])
    bpms = [b for _, b in tempo_map]
    out, t = [], 0.0
    while t < duration_s:
        out.append(t)
        k = int(np.searchsorted(times, t + 1e-9, side="right")) - 1   # the tempo in force
        t += 60.0 / bpms[k]
    return np.array(out)


def test_tempo_map_beats(capsys):
    ex.check_tempo_map_beats(beats_from_tempo_map)
    out = capsys.readouterr().out
    assert out == "correct: your beats equal the MIDI truth on all the tempo maps\n"
    truth = {tuple(tm): want for _, tm, _, want in ex.tempo_map_cases()}
    tc = gm_music.ground_truth(gm_music.song_spec("tempo_change_96_132")).beats_s
    rejects(ex.check_tempo_map_beats, lambda tm, d: tc)                          # constant
    rejects(ex.check_tempo_map_beats, lambda tm, d: truth[tuple(tm)][1:])        # no beat at 0
    rejects(ex.check_tempo_map_beats, lambda tm, d: np.append(
        truth[tuple(tm)], truth[tuple(tm)][-1] + 60 / tm[-1][1]))                # one too many
    rejects(ex.check_tempo_map_beats,
            lambda tm, d: np.arange(0, d, 60.0 / tm[0][1]))                      # one tempo
    rejects(ex.check_tempo_map_beats, lambda tm, d: None)                        # the stub


def test_attempt_prints_instead_of_raising(capsys):
    ex.attempt(ex.check_dead_ends, lambda s, n: None)
    assert capsys.readouterr().out.startswith("not attempted yet")
