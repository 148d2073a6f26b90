"""The main job, as a function: ``demo(out)`` trains or loads the course models, dances to a
held-out song (or the user's music), writes the dance's files and scores the held-out songs.

``mrd demo`` is a thin parser around it; a notebook or a script can call it the same way and read
the ``DemoResult`` it returns. ``write_dance`` writes one generation's files (MP4 with the music,
BVH, AIST++ pickles, a contact sheet) and is shared with ``mrd generate``.
"""
from __future__ import annotations

import os
import time
from dataclasses import dataclass, field

#: What a dance's output folder holds (``write_dance``), by key.
DANCE_FILES = {"bvh": "dance.bvh", "aistpp_pickle": "dance_aistpp.pkl",
               "stage1_pickle": "dance_stage1_aistpp.pkl", "contact_sheet": "contact_sheet.png",
               "video": "dance.mp4"}


@dataclass
class DemoResult:
    """``generation`` (the dance: ``mrdlib.course.pipeline.Generation``), ``pipeline`` (the
    ``MotionRAGDiff`` used), ``table`` (the held-out metrics table), ``bas`` (this song's BAS by
    stage), ``label`` (what was danced to), ``files`` (name -> path written), ``seconds`` taken."""

    generation: object
    pipeline: object
    table: object
    bas: dict
    label: str
    files: dict = field(default_factory=dict)
    seconds: float = 0.0


def write_dance(folder: str, gen, *, video: bool = True, log=print) -> dict:
    """Write a generation's files into ``folder``: MP4 with the music (stage 1 | stage 2 side by
    side), BVH, AIST++ pickles of both stages, a contact sheet. The soundtrack is the decoded
    ``gen.music`` (never decoded again). Returns name -> path."""
    from .. import export, render
    out = {}
    path = {k: os.path.join(folder, v) for k, v in DANCE_FILES.items()}
    out["bvh"] = export.write_bvh(path["bvh"], gen.motion)
    out["aistpp_pickle"] = export.write_aistpp_pickle(path["aistpp_pickle"], gen.motion)
    if gen.stage == 2:
        out["stage1_pickle"] = export.write_aistpp_pickle(path["stage1_pickle"], gen.motion_mg)
    render.contact_sheet(gen.motion, n=8, path=path["contact_sheet"])
    out["contact_sheet"] = path["contact_sheet"]
    if video:
        log(f"rendering {len(gen.motion)} frames ({render.backend()}) and encoding the video")
        if gen.stage == 2:
            frames = render.render_panels([gen.motion_mg, gen.motion],
                                          titles=["stage 1", "stage 2"])
        else:
            frames = render.render_frames(gen.motion)
        music = gen.music
        has_audio = music is not None and music.has_audio
        out["video"] = render.write_video(frames, path["video"], 30,
                                          audio=music.audio if has_audio else None,
                                          sr=music.sr if has_audio else None)
    return out


def demo(out: str, *, music=None, profile=None, seed: int = 0, eval_songs: int | None = None,
         video: bool = True, log=print) -> DemoResult:
    """Run the whole system into the folder ``out``: the course models (cached after the first
    run), a dance for ``music`` (a path, a ``Music``, or None: a held-out song of the synthetic
    world, also written as ``music.wav``), its files, and the metrics table of the held-out
    songs (Ground Truth, random walk, stage 1, stage 2) as ``metrics.md`` and ``metrics.json``.
    Bad music fails before any training."""
    from ..data.synth import write_wav
    from ..io_utils import atomic_write_text
    from ..metrics.beats import beat_align_score, music_beats
    from ..music import Music
    from .evaluation import evaluate_pipeline
    from .pipeline import MotionRAGDiff, course_world

    t_start = time.perf_counter()
    song = Music.load(music) if music is not None else None   # bad music fails before training
    log("mrd demo: MotionRAG-Diff on the embedded synthetic world "
        "(stage 1: contrastive retrieval on a pruned motion graph; stage 2: diffusion refinement)")
    log("preparing the course models (cached after the first run; the first takes minutes)")
    pipe = MotionRAGDiff.fit(profile=profile)
    log(f"models ready ({time.perf_counter() - t_start:.0f} s): graph of {len(pipe.graph)} clips, "
        f"profile {pipe.profile.name}")
    files = {"model": pipe.save(os.path.join(out, "model"))}
    world = course_world(pipe.profile)
    if song is not None:
        label = os.path.basename(song.source)
    else:
        held_out = world.split("test").items[0]
        music_path = os.path.join(out, "music.wav")
        write_wav(music_path, held_out.audio, held_out.sr)
        files["music"] = music_path
        label = f"held-out song {held_out.name} ({held_out.style})"
        song = Music.load(music_path)
    log(f"dancing to {label}")
    gen = pipe.generate(song, stage=2, seed=seed)
    files.update(write_dance(out, gen, video=video, log=log))
    beats = music_beats(song.audio, song.sr)
    bas = {s: beat_align_score(m.joints(), beats, 30) for s, m in
           (("stage 1", gen.motion_mg), ("stage 2", gen.motion))}
    log(f"this song: {gen.duration:.1f} s, BAS stage 1 {bas['stage 1']:.4f}, "
        f"stage 2 {bas['stage 2']:.4f}")
    log("scoring the held-out songs (Ground Truth, random walk, stage 1, stage 2)")
    run = evaluate_pipeline(pipe, world, seed=seed, max_songs=eval_songs)
    md = run.table.to_markdown()
    files["metrics_table"] = os.path.join(out, "metrics.md")
    files["metrics_json"] = os.path.join(out, "metrics.json")
    atomic_write_text(files["metrics_table"], md + "\n")
    atomic_write_text(files["metrics_json"], run.table.to_json() + "\n")
    return DemoResult(gen, pipe, run.table, bas, label, files, time.perf_counter() - t_start)
