"""Held-out synthetic songs for the stage-2 benchmarks (``diffusion.py``, ``stage2_training.py``).

The evaluation set: the course world's test split (16 dances of 8 songs) plus 16 songs made from
another seed (``EXTRA_SEED``, one dancer each) that no model trains on, 32 in all. Stage 1 (the
profile's ``stage1`` settings, beat retiming included) runs once
per song on the graph of the world's train split. The ground-truth pool for FID is every dance of
the course world. Metrics: the evaluation protocol of ``mrdlib.metrics`` (30 fps output upsampled
linearly to 60 fps for FID_k / FID_g / Div, BAS on each song's beat column, PFC at 30 fps).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

EXTRA_SONGS, EXTRA_SECONDS, EXTRA_SEED = 16, 10.0, 777


@dataclass
class HeldOutSong:
    item: object                # the synthetic song (audio, sr, ground-truth motion)
    features: np.ndarray        # (T, 35) music features at 30 fps
    stage1: object              # Stage1Result
    candidates: np.ndarray      # (T, K, 151) the top-k retrieved motion per frame


@dataclass
class HeldOut:
    songs: list
    pool: list                  # ground-truth joints at 60 fps
    graph: object
    embedder: object


def upsample(joints: np.ndarray) -> np.ndarray:
    """30 -> 60 fps by linear interpolation of joint positions (T, J, 3); the protocol does this
    before the FID features."""
    T = len(joints)
    t = np.arange(2 * T - 1) / 2
    i0 = np.floor(t).astype(int)
    i1 = np.minimum(i0 + 1, T - 1)
    w = (t - i0)[:, None, None]
    return joints[i0] * (1 - w) + joints[i1] * w


def held_out(profile, contrastive_model, split: str = "test") -> HeldOut:
    """The held-out songs of ``split``: "test" (the course world's test split and the
    ``EXTRA_SEED`` songs, 32 in all) or "val" (the course world's validation split only, 16
    dances: where the course setting is chosen)."""
    from mrdlib import audio
    from mrdlib.data import synth
    from mrdlib.graph.stage1 import Embedder, build_graph, stage1
    ds = synth.make_dataset(profile.n_synth_songs, profile.synth_seconds, profile.seed)
    emb = Embedder.from_contrastive(contrastive_model)
    graph = build_graph(list(ds.split("train")), emb)
    items = list(ds.split(split))
    if split == "test":
        items += list(synth.make_dataset(EXTRA_SONGS, EXTRA_SECONDS, EXTRA_SEED,
                                         dancers_per_song=1))
    songs = []
    for it in items:
        f = audio.music_features(it.audio, it.sr)
        r1 = stage1(f, graph, emb, config=profile.stage1)
        songs.append(HeldOutSong(it, f, r1, r1.candidate_motion(graph)))
    return HeldOut(songs, [upsample(it.motion.joints()) for it in ds], graph, emb)


def bas(joints: np.ndarray, features: np.ndarray) -> float:
    from mrdlib.audio import BEAT_COLUMN
    from mrdlib.metrics import beat_align_score
    beats = np.flatnonzero(features[:, BEAT_COLUMN] > 0.5) / 30.0
    return float(beat_align_score(joints, beats, 30))


def score(joint_seqs: list, held: HeldOut) -> dict:
    """FID_k, FID_g, Div_k, Div_g, BAS and PFC of one dance per held-out song."""
    from mrdlib.metrics import pfc, quality_metrics
    q = quality_metrics([upsample(j) for j in joint_seqs], held.pool, fps=60)
    return {"fid_k": q["FID_k"], "fid_g": q["FID_g"], "div_k": q["Div_k"], "div_g": q["Div_g"],
            "bas": float(np.mean([bas(j, s.features) for j, s in zip(joint_seqs, held.songs)])),
            "pfc": float(np.mean([pfc(j, fps=30) for j in joint_seqs]))}


def refine_all(model, held: HeldOut, options: dict, *, retrieval: bool = True,
               conditions_of=None) -> list:
    """Stage 2 of every held-out song with ``refine`` keywords ``options`` -> list of joints.
    ``conditions_of(i)``: the index of the song whose music, beats and candidates song i is
    refined with (default: its own; the mismatched row gives another song's)."""
    from mrdlib.diffusion import refine
    out = []
    for i, s in enumerate(held.songs):
        c = held.songs[i if conditions_of is None else conditions_of(i)]
        T = len(s.features)
        if len(c.features) < T:
            raise ValueError(f"song {c.item.name} is shorter than {s.item.name}")
        mo = refine(s.stage1.motion_mg if retrieval else None, c.features[:T],
                    c.candidates[:T] if retrieval else None, model, seed=i, progress=False,
                    use_retrieval=retrieval, **options)
        out.append(mo.joints())
    return out


def other_song(held: HeldOut):
    """i -> the index of a held-out song other than i's music (the next one of another music)."""
    music = [s.item.latents.get("music", s.item.name) + str(s.item.latents.get("seed"))
             for s in held.songs]
    n = len(music)

    def pick(i):
        for d in range(1, n):
            j = (i + d) % n
            if music[j] != music[i]:
                return j
        raise ValueError("every held-out song has the same music")
    return pick


def ik_only(held: HeldOut) -> list:
    """Stage 1 with the IK foot clean-up of stage 2 and no network (``plant_feet`` of motion_mg
    on itself) -> list of joints."""
    from mrdlib.diffusion.contact import plant_feet
    return [plant_feet(s.stage1.motion_mg, s.stage1.motion_mg).joints() for s in held.songs]


class NetworkSilenced:
    """``with NetworkSilenced(model):`` the denoiser's learnt residual is 0, so x0_hat is the
    preconditioner's linear (Wiener) denoiser alone: what stage 2 does without its network."""

    def __init__(self, model):
        self.model, self.saved = model, None

    def __enter__(self):
        import torch
        den = self.model.denoiser
        self.saved = den.forward
        den.forward = lambda x_t, t, memory, film: torch.zeros_like(x_t)
        return self.model

    def __exit__(self, *exc):
        self.model.denoiser.forward = self.saved
        return False


def kinetic_features(joint_seqs: list, upsampled: bool = False) -> np.ndarray:
    """(N, 72) kinetic features of 30 fps dances (``upsampled``: already at 60 fps), prepared
    exactly as ``score``'s ``quality_metrics`` prepares them."""
    from mrdlib.metrics.fid import feature_matrix, prepare_sequences
    seqs = joint_seqs if upsampled else [upsample(j) for j in joint_seqs]
    seqs, fps = prepare_sequences(seqs, "dances", 60)
    return feature_matrix(seqs, "kinetic", fps)


def fid_k_band(rows_a: list, rows_b: list, held: HeldOut, *, n: int = 400, seed: int = 0
               ) -> dict:
    """The noise band of a FID_k difference between two rows on these songs, by a per-song swap
    test: each song's two dances are swapped with probability 1/2 and FID_k(A') - FID_k(B') is
    recorded; under 'no difference' that is the spread of the difference. Returns
    {"difference": FID_k(A) - FID_k(B), "band": the 95% quantile of |difference| under swaps,
    "p": the fraction of swaps at least as large as the observed |difference|}."""
    from mrdlib.metrics.fid import fid, normalise
    pool = kinetic_features(held.pool, upsampled=True)
    fa, fb = normalise(kinetic_features(rows_a), pool), normalise(kinetic_features(rows_b), pool)
    pool = normalise(pool, pool)
    observed = fid(fa, pool) - fid(fb, pool)
    rng = np.random.default_rng(seed)
    null = []
    for _ in range(n):
        swap = rng.random(len(fa)) < 0.5
        a, b = np.where(swap[:, None], fb, fa), np.where(swap[:, None], fa, fb)
        null.append(fid(a, pool) - fid(b, pool))
    null = np.abs(np.asarray(null))
    return {"difference": float(observed), "band": float(np.quantile(null, 0.95)),
            "p": float(np.mean(null >= abs(observed)))}


def mean_distance(a: list, b: list) -> float:
    """Mean joint distance (metres) between two lists of (T, J, 3) dances."""
    return float(np.mean([np.linalg.norm(x - y, axis=-1).mean() for x, y in zip(a, b)]))
