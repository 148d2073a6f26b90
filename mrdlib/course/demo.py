"""The main job, as a function: ``demo(out)`` trains or loads the course models, dances to a
held-out song (or the user's music), writes the dance's files and scores the held-out songs.

``mrd demo`` is a thin parser around it; a notebook or a script can call it the same way and read
the ``DemoResult`` it returns. ``write_dance`` writes one generation's files (MP4 with the music,
BVH, AIST++ pickles, a contact sheet) and is shared with ``mrd generate``.

Output sets are written as a unit (``output_set``): into a temporary sibling ``.NAME.tmp-*`` of
the output folder, which then replaces the folder whole (one atomic swap on Linux). An interrupted,
killed or failed run leaves the previous output, all of it, and no new folder. Only a missing or
empty folder, or one holding just the previous output of the same command (every file listed in
its ``.mrd-output.json``), is replaced; anything else is refused with ``MrdError``.
"""
from __future__ import annotations

import contextlib
import json
import os
import time
from dataclasses import dataclass, field

from ..errors import MrdError

#: What a dance's output folder holds (``write_dance``), by key.
DANCE_FILES = {"bvh": "dance.bvh", "aistpp_pickle": "dance_aistpp.pkl",
               "stage1_pickle": "dance_stage1_aistpp.pkl", "contact_sheet": "contact_sheet.png",
               "video": "dance.mp4"}
#: The file in an output set that lists the set (what a later run may replace).
OUTPUT_MARKER = ".mrd-output.json"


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
        # streamed: frames go to the encoder as they are drawn (memory does not grow with the
        # song), both panels of a frame in one pass
        if gen.stage == 2:
            frames = render.iter_panels([gen.motion_mg, gen.motion],
                                        titles=["stage 1", "stage 2"])
        else:
            frames = render.iter_frames(gen.motion)
        music = gen.music
        has_audio = music is not None and music.has_audio
        out["video"] = render.write_video(frames, path["video"], 30,
                                          audio=music.pcm if has_audio else None,
                                          sr=music.sr if has_audio else None)
    return out


def check_output_folder(folder, command: str) -> None:
    """Refuse (``MrdError`` naming the folder and what was found) to replace ``folder`` unless it
    is missing, empty, or holds only the previous output of ``mrd COMMAND`` (listed in its
    ``.mrd-output.json``; a ``model`` folder in it must be a model folder, see
    ``mrdlib.course.manifest.check_replaceable``)."""
    from .manifest import check_replaceable, folder_files
    folder = os.fspath(folder)
    if not os.path.lexists(folder):
        return
    if not os.path.isdir(folder):
        raise MrdError(f"{folder}: expected an output folder, found a file")
    entries = os.listdir(folder)
    if not entries:
        return
    if command == "demo" and os.path.isdir(os.path.join(folder, "model")):
        check_replaceable(os.path.join(folder, "model"))
    if OUTPUT_MARKER not in entries:
        shown = ", ".join(sorted(entries)[:3]) + (", ..." if len(entries) > 3 else "")
        raise MrdError(f"{folder}: expected a new or empty output folder or a previous output of "
                       f"`mrd {command}`, found other files ({shown}); refusing to replace them")
    marker = os.path.join(folder, OUTPUT_MARKER)
    try:
        with open(marker, "rb") as f:
            listed = json.loads(f.read().decode("utf-8"))
        wrote, files = listed["command"], set(listed["files"])
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise MrdError(f"{marker}: expected the list of a previous output, found a corrupted "
                       f"file ({type(e).__name__}); refusing to replace {folder}") from None
    if wrote != command:
        raise MrdError(f"{folder}: holds the output of `mrd {wrote}`, which `mrd {command}` "
                       f"does not replace; choose another output folder")
    other = [f for f in folder_files(folder) if f != OUTPUT_MARKER and f not in files]
    if other:
        raise MrdError(f"{folder}: holds {other[0]}, which `mrd {command}` did not write; "
                       f"refusing to replace the folder (move the file or choose another one)")
    made = {os.path.dirname(f) for f in files}         # the folders of the listed files
    made |= {p for f in made for p in _parents(f)}
    for sub in _subfolders(folder):
        if sub not in made:
            raise MrdError(f"{folder}: holds the folder {sub}/, which `mrd {command}` did not "
                           f"write; refusing to replace the folder (move it or choose another "
                           f"one)")


def _parents(rel: str) -> list:
    """The folders above the relative path ``rel`` ('a/b/c' -> ['a/b', 'a'])."""
    out = []
    while rel:
        rel = os.path.dirname(rel)
        if rel:
            out.append(rel)
    return out


def _subfolders(folder: str) -> list:
    """Every folder under ``folder`` (not followed through links) as a relative path with ``/``,
    sorted."""
    found = []
    for root, dirs, _ in os.walk(folder):
        dirs[:] = sorted(d for d in dirs if not os.path.islink(os.path.join(root, d)))
        found += [os.path.relpath(os.path.join(root, d), folder).replace(os.sep, "/")
                  for d in dirs]
    return sorted(found)


def _inside(path: str, folder: str) -> bool:
    """Whether ``path`` is ``folder`` or under it (both as real paths)."""
    path, folder = os.path.realpath(path), os.path.realpath(folder)
    return path == folder or path.startswith(folder.rstrip(os.sep) + os.sep)


def check_inputs_outside(out, inputs: dict, folders: dict | None = None) -> None:
    """Refuse (``MrdError`` naming both) an input file or folder inside the output folder
    ``out``, which a run replaces whole (``inputs``: label -> path, None skipped: the music the
    user asked to dance to would be deleted), and an ``out`` inside one of the input
    ``folders`` (label -> path: a model folder would hold files its manifest does not list).
    Creates nothing."""
    out = os.fspath(out)
    for label, path in inputs.items():
        if path is not None and not isinstance(path, (str, os.PathLike)):
            continue                                   # a Music or an array: not a file
        if path is not None and _inside(os.fspath(path), out):
            raise MrdError(f"{label} {os.fspath(path)}: expected an input outside the output "
                           f"folder {out}, which the run replaces whole, found it inside; copy "
                           f"it elsewhere or choose another --out")
    for label, path in (folders or {}).items():
        if path is not None and _inside(out, os.fspath(path)):
            raise MrdError(f"--out {out}: expected an output folder outside {label} "
                           f"{os.fspath(path)}, found it inside (it would change the input "
                           f"folder); choose another --out")


@contextlib.contextmanager
def output_set(out, command: str):
    """Yield a temporary folder to write the output set of ``mrd COMMAND`` into; at the end it
    gets the ``.mrd-output.json`` list and replaces ``out`` whole (see the module docstring).
    An ``OSError`` (full disk, read-only folder) becomes an ``MrdError`` naming the path as it
    would have been published; messages never name the temporary folder."""
    from .. import __version__
    from ..io_utils import atomic_write_text, staged_folder
    from .manifest import folder_files
    out = os.path.abspath(os.fspath(out))
    tmp = None
    try:
        with staged_folder(out, check=lambda f: check_output_folder(f, command)) as tmp:
            yield tmp
            listed = {"command": command, "mrdlib": __version__,
                      "files": sorted(folder_files(tmp) + [OUTPUT_MARKER])}
            atomic_write_text(os.path.join(tmp, OUTPUT_MARKER), json.dumps(listed, indent=1))
    except OSError as e:
        path = public_path(e.filename, tmp, out) if isinstance(e.filename, str) else out
        raise MrdError(f"{path}: cannot write the output ({e.strerror or e}); {out} was left "
                       f"as it was") from None
    except MrdError as e:
        if tmp is not None and tmp in str(e):
            raise type(e)(str(e).replace(tmp, out)) from None
        raise


def public_path(path: str, tmp: str | None, out: str) -> str:
    """``path`` under the temporary folder ``tmp`` as it is (or would be) published under
    ``out``; a temporary sibling of ``out`` not yet made is named by its folder."""
    if tmp is not None and (path == tmp or path.startswith(tmp + os.sep)):
        rel = os.path.relpath(path, tmp)
        return out if rel == "." else os.path.join(out, rel)
    if os.path.basename(path).startswith(f".{os.path.basename(out)}.tmp-"):
        return os.path.dirname(path)
    return path


def demo(out: str, *, music=None, profile=None, seed: int = 0, eval_songs: int | None = None,
         video: bool = True, log=print) -> DemoResult:
    """Run the whole system into the folder ``out``: the course models (cached after the first
    run), a dance for ``music`` (a path, a ``Music``, or None: a held-out song of the synthetic
    world, also written as ``music.wav``), its files, and the metrics table of the held-out
    songs (Ground Truth, random walk, stage 1, stage 2) as ``metrics.md`` and ``metrics.json``.
    Bad music and an ``out`` that may not be replaced fail before any training; everything is
    written as one set (``output_set``: a failure or interrupt leaves ``out`` as it was)."""
    from ..data.synth import write_wav
    from ..io_utils import atomic_write_text
    from ..metrics.beats import beat_align_score, music_beats
    from ..music import Music
    from .evaluation import evaluate_pipeline
    from .pipeline import MotionRAGDiff, course_world

    t_start = time.perf_counter()
    if eval_songs is not None and not (isinstance(eval_songs, int) and eval_songs >= 2):
        raise MrdError(f"demo: eval_songs expected an integer >= 2 (FID needs two dances), "
                       f"found {eval_songs!r}")
    out = os.path.abspath(os.fspath(out))
    check_inputs_outside(out, {"music": music})               # a run must not delete its input
    song = Music.load(music) if music is not None else None   # bad music fails before training
    check_output_folder(out, "demo")                          # and so does a folder of others'
    log("mrd demo: MotionRAG-Diff on the embedded synthetic world "
        "(stage 1: contrastive retrieval on a pruned motion graph; stage 2: diffusion refinement)")
    log("loading the course models (the tiny ones ship with mrdlib; another profile trains "
        "into the cache on its first run, minutes)")
    pipe = MotionRAGDiff.fit(profile=profile)
    log(f"models ready ({time.perf_counter() - t_start:.0f} s): graph of {len(pipe.graph)} clips, "
        f"profile {pipe.profile.name}")
    world = course_world(pipe.profile)
    with output_set(out, "demo") as tmp:
        files = {"model": pipe.save(os.path.join(tmp, "model"))}
        if song is not None:
            label = os.path.basename(song.source)
        else:
            held_out = world.split("test").items[0]
            music_path = os.path.join(tmp, "music.wav")
            write_wav(music_path, held_out.audio, held_out.sr)
            files["music"] = music_path
            label = f"held-out song {held_out.name} ({held_out.style})"
            song = Music.load(music_path)
        log(f"dancing to {label}")
        gen = pipe.generate(song, stage=2, seed=seed)
        files.update(write_dance(tmp, gen, video=video, log=log))
        beats = music_beats(song.audio, song.sr)
        bas = {s: beat_align_score(m.joints(), beats, 30) for s, m in
               (("stage 1", gen.motion_mg), ("stage 2", gen.motion))}
        log(f"this song: {gen.duration:.1f} s, BAS stage 1 {bas['stage 1']:.4f}, "
            f"stage 2 {bas['stage 2']:.4f}")
        log("scoring the held-out songs (Ground Truth, random walk, stage 1, stage 2)")
        run = evaluate_pipeline(pipe, world, seed=seed, max_songs=eval_songs)
        files["metrics_table"] = os.path.join(tmp, "metrics.md")
        files["metrics_json"] = os.path.join(tmp, "metrics.json")
        atomic_write_text(files["metrics_table"], run.table.to_markdown() + "\n")
        atomic_write_text(files["metrics_json"], run.table.to_json() + "\n")
    files = {k: public_path(v, tmp, out) for k, v in files.items()}
    return DemoResult(gen, pipe, run.table, bas, label, files, time.perf_counter() - t_start)
