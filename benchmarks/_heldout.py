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


def held_out(profile, contrastive_model) -> HeldOut:
    from mrdlib import audio
    from mrdlib.data import synth
    from mrdlib.graph.stage1 import Embedder, build_graph, stage1
    ds = synth.make_dataset(profile.n_synth_songs, profile.synth_seconds, profile.seed)
    emb = Embedder.from_contrastive(contrastive_model)
    graph = build_graph(list(ds.split("train")), emb)
    extra = synth.make_dataset(EXTRA_SONGS, EXTRA_SECONDS, EXTRA_SEED, dancers_per_song=1)
    songs = []
    for it in list(ds.split("test")) + list(extra):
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


def refine_all(model, held: HeldOut, options: dict, *, retrieval: bool = True) -> list:
    """Stage 2 of every held-out song with ``refine`` keywords ``options`` -> list of joints."""
    from mrdlib.diffusion import refine
    out = []
    for i, s in enumerate(held.songs):
        mo = refine(s.stage1.motion_mg if retrieval else None, s.features,
                    s.candidates if retrieval else None, model, seed=i, progress=False,
                    use_retrieval=retrieval, **options)
        out.append(mo.joints())
    return out


def mean_distance(a: list, b: list) -> float:
    """Mean joint distance (metres) between two lists of (T, J, 3) dances."""
    return float(np.mean([np.linalg.norm(x - y, axis=-1).mean() for x, y in zip(a, b)]))
