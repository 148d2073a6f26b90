"""The whole system: ``MotionRAGDiff`` = stage 1 (contrastive retrieval on a pruned motion graph,
joint-angle smoothing) + stage 2 (diffusion refinement with multi-condition pairwise fusion).

    music (any length)
      -> 35-D features at 30 fps, beats                                  mrdlib.audio
      -> music windows -> contrastive embedding -> graph search            mrdlib.stage1
      -> motion_mg (stitched, smoothed), top-k candidates per window
      -> refine(motion_mg, music, candidates)                             mrdlib.diffusion
      -> motion_diff

``fit`` gathers the three artefacts (the course models come from ``mrdlib.course.zoo``: shipped
with mrdlib, or cached; the graph is built from the training split of the database), ``save``
writes them to one folder with a manifest (versions, profile, data fingerprint, checksums), ``load``
verifies the manifest before reading anything.
"""
from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from .. import profiles
from ..errors import DataError, ModelError
from ..motion import Motion
from .zoo import course_world, database_fingerprint  # noqa: F401  (public here too)

CONTRASTIVE_DIR = "contrastive"
DIFFUSION_DIR = "diffusion"
GRAPH_BASE = "graph"


@dataclass
class Generation:
    """What ``generate`` returns: ``motion`` (the requested stage), ``motion_mg`` (stage 1),
    ``stage1`` (path, candidates, windows, emission: ``mrdlib.stage1.Stage1Result``),
    ``music_features`` (T, 35) at 30 fps, ``duration`` seconds of music, the ``stage`` run and
    the ``music`` (``mrdlib.music.Music``, decoded once: pass it on to the video and metrics)."""

    motion: Motion
    motion_mg: Motion
    stage1: object
    music_features: np.ndarray
    duration: float
    stage: int
    music: object = None


class MotionRAGDiff:
    """Music-to-dance by retrieval-augmented diffusion (Huang et al. 2025).

    ``contrastive`` (ContrastiveModel), ``graph`` (pruned MotionGraph with clip embeddings),
    ``diffusion`` (DiffusionModel), ``profile`` (the ``Profile`` tree every setting comes from;
    a name is resolved), ``data_fingerprint`` of the graph database."""

    def __init__(self, contrastive, graph, diffusion, profile, data_fingerprint: str):
        self.contrastive = contrastive
        self.graph = graph
        self.diffusion = diffusion
        self.profile = profiles.resolve(profile)
        self.data_fingerprint = data_fingerprint

    @property
    def diffusion(self):
        """The stage-2 DiffusionModel; a pipeline made by ``fit(lazy_diffusion=True)`` loads (or
        trains) it here, on first use."""
        if self._load_diffusion is not None:
            load, self._load_diffusion = self._load_diffusion, None
            self._diffusion = load()
        return self._diffusion

    @diffusion.setter
    def diffusion(self, model) -> None:
        self._diffusion, self._load_diffusion = model, None

    @property
    def music_dim(self) -> int:
        """Width of the music features stage 2 reads (``diffusion.cfg.fusion.music_dim``: 35
        librosa features, plus any precomputed ones), known without loading a lazy diffusion
        model: the course model's is its profile's (``zoo.diffusion_config`` keeps it)."""
        if self._load_diffusion is not None:
            return self.profile.diffusion.fusion.music_dim
        return self.diffusion.cfg.fusion.music_dim

    # ---- building -----------------------------------------------------------------------------
    @classmethod
    def fit(cls, dataset=None, profile=None, *, progress: bool | None = None,
            graph_config=None, lazy_diffusion: bool = False) -> "MotionRAGDiff":
        """Train (or load from the zoo cache) the contrastive and diffusion models of ``profile``
        (a name or a ``Profile``, resolved here once) and build + prune the motion graph
        (``profile.graph``, or ``graph_config``) from ``dataset`` (a SynthDataset, a list of
        Motion or of items with ``.motion``; default: the training split of the course world).
        ``lazy_diffusion``: get the diffusion model only when it is first used (stage 1 never
        does)."""
        from ..graph.stage1 import Embedder, build_graph
        from . import zoo
        prof = profiles.resolve(profile)
        cm = zoo.contrastive(prof, progress=progress)
        if dataset is None:          # the course world's training split: graph cached by the zoo
            graph, fingerprint = zoo.course_graph(prof, contrastive_model=cm, config=graph_config,
                                                  progress=progress)
        else:
            motions = zoo.graph_database(dataset)
            graph = build_graph(motions, Embedder.from_contrastive(cm),
                                config=graph_config or prof.graph)
            fingerprint = database_fingerprint(motions)
        if not lazy_diffusion:
            return cls(cm, graph, zoo.diffusion(prof, progress=progress, contrastive_model=cm),
                       prof, fingerprint)
        pipe = cls(cm, graph, None, prof, fingerprint)
        pipe._load_diffusion = lambda: zoo.diffusion(prof, progress=progress, contrastive_model=cm)
        return pipe

    # ---- persistence --------------------------------------------------------------------------
    def save(self, folder) -> str:
        """Write every artefact under ``folder`` plus a ``manifest.json`` (checksums); returns the
        folder. Written into a temporary sibling ``.NAME.tmp-*`` and swapped in whole, so a
        failure or a kill leaves the previous folder as it was. Replaces only an empty folder or
        a model folder holding just what its manifest lists (else ``ModelError``)."""
        from ..contrastive import model as cmod
        from ..diffusion import model as dmod
        from ..diffusion.train import save_model
        from ..io_utils import staged_folder
        from .manifest import check_replaceable, folder_files, profile_settings, write_manifest
        folder = os.path.abspath(os.fspath(folder))
        known = [f"{CONTRASTIVE_DIR}/{cmod.CONFIG_FILE}", f"{CONTRASTIVE_DIR}/{cmod.WEIGHTS_FILE}",
                 f"{DIFFUSION_DIR}/{dmod.CONFIG_FILE}", f"{DIFFUSION_DIR}/{dmod.MODEL_FILE}",
                 GRAPH_BASE + ".json", GRAPH_BASE + ".npz"]
        try:
            with staged_folder(folder, check=lambda f: check_replaceable(f, known)) as tmp:
                self.contrastive.save(os.path.join(tmp, CONTRASTIVE_DIR),
                                      meta=getattr(self.contrastive, "meta", {}))
                save_model(os.path.join(tmp, DIFFUSION_DIR), self.diffusion)
                self.graph.save(os.path.join(tmp, GRAPH_BASE))
                write_manifest(tmp, folder_files(tmp), profile=self.profile.name,
                               data_fingerprint=self.data_fingerprint,
                               extra={"profile_settings": profile_settings(self.profile)})
        except OSError as e:
            raise ModelError(f"{folder}: cannot write the model folder ({e.strerror})") from None
        return folder

    @classmethod
    def load(cls, folder, *, profile=None) -> "MotionRAGDiff":
        """Inverse of ``save``; refuses (``ModelError``) a folder whose manifest, its checksum,
        checksums or file list do not match, and a ``profile`` (name or ``Profile``) other than
        the one it was saved with (its name and every setting)."""
        from ..contrastive import ContrastiveModel
        from ..contrastive import model as cmod
        from ..diffusion import model as dmod
        from ..diffusion.data import contrastive_music_embedder
        from ..diffusion.train import load_model
        from ..graph import MotionGraph
        from .manifest import profile_settings, verify_manifest
        folder = os.fspath(folder)
        required = [f"{CONTRASTIVE_DIR}/{cmod.CONFIG_FILE}",
                    f"{CONTRASTIVE_DIR}/{cmod.WEIGHTS_FILE}", f"{DIFFUSION_DIR}/{dmod.CONFIG_FILE}",
                    f"{DIFFUSION_DIR}/{dmod.MODEL_FILE}", GRAPH_BASE + ".json",
                    GRAPH_BASE + ".npz"]
        m = verify_manifest(folder, profile=None if profile is None else
                            profiles.current_name(profile), required=required)
        prof = profile if isinstance(profile, profiles.Profile) else profiles.resolve(m["profile"])
        saved = m.get("profile_settings")
        if not isinstance(saved, dict):
            raise ModelError(f"{folder}: expected the manifest to record 'profile_settings', "
                             f"found {type(saved).__name__} (save the model again)")
        now = profile_settings(prof)
        differ = sorted(k for k in set(saved) | set(now) if saved.get(k) != now.get(k))
        if differ:
            raise ModelError(f"{folder}: saved with other settings of profile {prof.name!r} "
                             f"(differing: {', '.join(differ)}); pass the Profile it was saved "
                             f"with as profile=")
        cm = ContrastiveModel.load(os.path.join(folder, CONTRASTIVE_DIR))
        dm = load_model(os.path.join(folder, DIFFUSION_DIR), candidate_encoder=cm.motion_encoder,
                        music_embedder=contrastive_music_embedder(cm))
        graph = MotionGraph.load(os.path.join(folder, GRAPH_BASE))
        return cls(cm, graph, dm, prof, m["data_fingerprint"])

    # ---- generating ---------------------------------------------------------------------------
    def music_features(self, music, sr: int | None = None) -> np.ndarray:
        """(T, 35) features at 30 fps of a path (wav/mp3/flac/ogg), an array at ``sr`` or a
        ``Music``."""
        from ..music import Music
        return Music.load(music, sr).features

    def generate(self, music, sr: int | None = None, *, stage: int = 2, seed: int = 0,
                 progress: bool | None = None, stage1_config=None, **refine_kwargs) -> Generation:
        """A dance for ``music`` (a ``Music``, a file path, or samples at ``sr``) of any length:
        exactly ``floor(duration * 30)`` frames at 30 fps. ``stage=1`` stops after retrieval
        (``motion_mg``); ``stage=2`` refines it with ``profile.refine`` (keyword arguments of
        ``mrdlib.diffusion.refine.refine`` override it)."""
        from ..audio import SPECTROGRAM_SR
        from ..graph.stage1 import stage1
        from ..music import Music
        if stage not in (1, 2):
            raise DataError(f"stage: expected 1 or 2, found {stage!r}")
        music = Music.load(music, sr)
        res = stage1(music, self.graph, self.contrastive,
                     config=stage1_config or self.profile.stage1)
        motion = res.motion_mg
        if stage == 2:
            from ..diffusion.refine import refine
            dm = self.diffusion
            # built a chunk of windows at a time inside refine (memory bounded by the chunk)
            cands = res.candidate_frames(self.graph, dm.cfg.fusion.n_candidates)
            reads_audio = getattr(dm.music_embedder, "reads_audio", False)
            audio16 = music.audio_at(SPECTROGRAM_SR) if reads_audio else None
            options = {**self.profile.refine.options(), **refine_kwargs}
            motion = refine(res.motion_mg, music.features, cands, dm, seed=seed,
                            progress=progress, audio=audio16, **options)
        return Generation(motion, res.motion_mg, res, music.features, music.duration, stage,
                          music)

    def random_walk(self, n_frames: int, seed: int = 0) -> Motion:
        """The baseline of the paper's tables: a random walk on the same graph, stitched alike."""
        from ..graph.stage1 import random_walk_motion
        return random_walk_motion(self.graph, n_frames, seed)
