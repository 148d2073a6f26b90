"""The held-out evaluation of the whole system on the course's synthetic world, in the paper's
table format: Ground Truth, a random graph walk, stage 1, stage 2 (and the diffusion-only baseline
when a model for it is given).

Sets (the evaluation protocol scaled to the synthetic world, see docs/EVALUATION.md): the
ground-truth pool is every dance of the world (train, val and test); the evaluation set is the
test songs; each method dances every test song once. BAS uses librosa beats of each song
(Bailando's direction).
"""
from __future__ import annotations

from dataclasses import dataclass

from ..motion import MODEL_FPS


@dataclass
class HeldOutRun:
    """The evaluation table and the dances behind it (``rows``: name -> list of Motion)."""

    table: object
    rows: dict
    songs: list


def evaluate_pipeline(pipeline, world, *, seed: int = 0, max_songs: int | None = None,
                      diffusion_only=None, progress: bool | None = None) -> HeldOutRun:
    """Score ``pipeline`` (a MotionRAGDiff) on ``world.split("test")`` against all of ``world``."""
    from ..metrics import evaluate
    from ..metrics.beats import music_beats
    songs = list(world.split("test"))[:max_songs]
    rows = {"Ground Truth": [], "Random walk": [], "Stage 1": [], "Stage 2": []}
    if diffusion_only is not None:
        rows["Diffusion only"] = []
    beats = []
    for i, song in enumerate(songs):
        gen = pipeline.generate(song.audio, song.sr, stage=2, seed=seed + i, progress=progress)
        n = len(gen.motion)
        rows["Ground Truth"].append(song.motion.crop(0, min(n, len(song.motion))))
        rows["Random walk"].append(pipeline.random_walk(n, seed=seed + i))
        rows["Stage 1"].append(gen.motion_mg)
        rows["Stage 2"].append(gen.motion)
        if diffusion_only is not None:
            from ..diffusion.refine import refine
            rows["Diffusion only"].append(refine(None, gen.music_features, None, diffusion_only,
                                                 seed=seed + i, use_retrieval=False,
                                                 progress=progress))
        beats.append(music_beats(song.audio, song.sr))
    pool = [it.motion.joints() for it in world]
    joints = {k: [m.joints() for m in v] for k, v in rows.items()}
    table = evaluate(joints, pool, music_beats=beats, fps=MODEL_FPS,
                     caption=f"held-out synthetic songs ({len(songs)} test songs, "
                             f"pool of {len(pool)} dances; Bailando protocol)")
    return HeldOutRun(table, rows, songs)


