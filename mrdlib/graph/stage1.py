"""Stage 1 of MotionRAG-Diff (Sec. 3.2): music of any length -> ``motion_mg``, by retrieval on the
motion graph and joint-angle smoothing.

    music (audio or 30 fps features, T frames)
      -> music windows (fixed ``window`` frames, or beat-aligned when the graph is)   (W windows)
      -> music embeddings (the contrastive music encoder, or any ``Embedder``)        (W, E)
      -> emission 1 - cos against every graph clip, search (Viterbi or beam)          path (W,)
      -> top-k candidates per window (for stage 2)                                    (W, K)
      -> clips cut/retimed to their windows, stitched and smoothed                    motion_mg
                                                                                      (T frames)

The output covers the music exactly: ``len(motion_mg) == T = floor(duration * 30)``. A music
shorter than one clip is one window (the clip is cut); the last window of a long song is cut
likewise; with beat-aligned graphs each window spans ``beats_per_clip`` of the music's own beats,
so a tempo change changes window lengths and the clips are retimed to fit.

Emissions come from any ``Embedder`` (a music function and a motion function into one space), so
the graph is independent of the model: ``Embedder.from_contrastive(model)`` for the paper's
model, ``beat_embedder`` as an untrained rhythm baseline, ``random_embedder`` for tests.
"""
from __future__ import annotations

import os
import warnings
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np
from scipy.ndimage import gaussian_filter1d

from ..audio import BEAT_COLUMN  # noqa: F401 (re-exported)
from ..audio import SPECTROGRAM_SR as AUDIO_SR_MODEL
from ..errors import DataError, MrdError
from ..motion import MODEL_FPS, MOTION_DIM, Motion, joints_from_vector
from ..windows import tiling_bounds
from .bank import ClipBank, l2_normalise, resample_frames
from .edges import GraphConfig
from .motion_graph import MotionGraph
from .retiming import RetimeConfig, Retiming, beat_retime, sample_motion
from .search import beam_search, emission_matrix, top_k_candidates, transition_costs, viterbi
from .smoothing import SmoothingConfig, StitchResult, stitch, stitch_stream  # noqa: F401

# ---- music windows ------------------------------------------------------------------------------

@dataclass(frozen=True)
class MusicWindows:
    """Music cut into W windows: ``bounds`` (W, 2) [start, stop) frames at 30 fps; ``features``
    (W, L, F) each window's features resampled/padded to L frames; ``audio`` (W, S) each window's
    audio at 16 kHz (or None when only features were given)."""

    bounds: np.ndarray
    features: np.ndarray
    audio: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.bounds)

    @property
    def lengths(self) -> np.ndarray:
        return self.bounds[:, 1] - self.bounds[:, 0]


def music_windows(features, window: int, *, embed_len: int | None = None,
                  beats_per_window: int | None = None, audio=None,
                  sr: int | None = None) -> MusicWindows:
    """Cut (T, F) 30 fps music features into windows of ``window`` frames
    (``mrdlib.windows.tiling_bounds``; beat-aligned when ``beats_per_window`` is given, from the
    features' beat column). Each
    window's features go to exactly ``embed_len`` frames (default ``window``), the length the
    embedder expects: a short last window is edge-padded to ``window`` first; other lengths are
    resampled linearly. ``audio`` at ``sr`` also gives 16 kHz audio windows of that length."""
    feats = np.asarray(features, np.float32)
    embed_len = int(embed_len or window)
    beat_frames = None
    if beats_per_window is not None:
        beat_frames = np.flatnonzero(feats[:, BEAT_COLUMN] > 0.5)
    bounds = tiling_bounds(len(feats), window, beat_frames, beats_per_window or 4)
    out = np.zeros((len(bounds), embed_len, feats.shape[1]), np.float32)
    for k, (s, e) in enumerate(bounds):
        seg = feats[s:e]
        if beat_frames is None and len(seg) < window:            # the cut last window
            seg = np.concatenate([seg, np.repeat(seg[-1:], window - len(seg), axis=0)])
        out[k] = seg if len(seg) == embed_len else resample_frames(seg, embed_len)
    aud = None
    if audio is not None:
        from .. import audio as mrd_audio
        y = mrd_audio.load_audio(audio, AUDIO_SR_MODEL, source_sr=sr)
        n = int(round(embed_len / MODEL_FPS * AUDIO_SR_MODEL))
        aud = np.zeros((len(bounds), n), np.float32)
        for k, (s, e) in enumerate(bounds):
            a0 = int(round(s / MODEL_FPS * AUDIO_SR_MODEL))
            seg = y[a0:a0 + int(round((e - s) / MODEL_FPS * AUDIO_SR_MODEL))]
            seg = seg if len(seg) <= n else resample_frames(seg, n)
            aud[k, :len(seg)] = seg
    return MusicWindows(bounds, out, aud)


# ---- embedders ----------------------------------------------------------------------------------

@dataclass(frozen=True)
class Embedder:
    """Two functions into one space: ``music(MusicWindows) -> (W, E)`` and
    ``motion((n, L, 151) motion vectors) -> (n, E)``; ``window`` = L frames; ``name``;
    ``needs_audio``: the music function reads the windows' 16 kHz audio, not their features."""

    music: Callable
    motion: Callable
    window: int
    name: str = "embedder"
    needs_audio: bool = False

    @classmethod
    def from_contrastive(cls, model) -> "Embedder":
        """The paper's contrastive model (``mrdlib.contrastive``): features or 16 kHz audio as
        the model's music encoder expects."""
        from .. import contrastive as C

        def music(w: MusicWindows):
            if model.music_input == "spectrogram":
                if w.audio is None:
                    raise MrdError("stage1: the contrastive model's music encoder needs audio; "
                                   "pass the audio and its sr, not features")
                return C.embed_music(model, w.audio)
            return C.embed_music(model, w.features)

        return cls(music, lambda v: C.embed_motion(model, v), model.config.window_frames(MODEL_FPS),
                   "contrastive", needs_audio=model.music_input == "spectrogram")


def _centred_unit(x: np.ndarray) -> np.ndarray:
    x = x - x.mean(axis=-1, keepdims=True)
    return l2_normalise(x)


def motion_speed(vectors: np.ndarray) -> np.ndarray:
    """(n, L, 151) motion vectors -> (n, L) mean joint speed (m/frame) by FK."""
    joints = joints_from_vector(np.asarray(vectors, np.float64))      # (n, L, J, 3)
    sp = np.linalg.norm(np.diff(joints, axis=1), axis=-1).mean(-1)     # (n, L-1)
    return np.concatenate([sp, sp[:, -1:]], axis=1)


#: Spread floors of the music energy's standardisation (Stage1Config.energy_weight): a song
#: steadier than this (loudness in dB, onset energy in log units) is not stretched to fit.
ENERGY_SPREAD_FLOOR = {"loudness": 3.0, "onset": 0.25}
#: |z| of a clip's energy among a window's candidates is capped here (one outlier clip cannot
#: take every loud window).
ENERGY_Z_CAP = 2.0


def _standardised(x: np.ndarray, floor: float = 0.0) -> np.ndarray:
    return (x - x.mean()) / max(float(x.std()), floor, 1e-8)


def clip_energy(graph: MotionGraph) -> np.ndarray:
    """(n,) log mean joint speed (m/s) of every graph clip; computed once per graph object."""
    cached = getattr(graph, "_clip_energy", None)
    if cached is None:
        v = graph.bank.clip_vectors(graph.nodes)                          # (n, L, 151)
        cached = np.log(motion_speed(v).mean(axis=1) * MODEL_FPS + 1e-3)
        object.__setattr__(graph, "_clip_energy", cached)
    return cached


def window_energy(music, bounds: np.ndarray, source: str = "loudness") -> tuple[np.ndarray, str]:
    """((W,) music energy of each window ``bounds`` (W, 2) [start, stop) frames, the source
    used): "loudness" the mean RMS level in dB (``mrdlib.loudness``), "onset" the log mean onset
    envelope (feature column 0). Music without audio has no loudness: "onset" is used instead,
    with a warning."""
    from ..loudness import music_loudness
    if source not in ENERGY_SPREAD_FLOOR:
        raise MrdError(f"stage1 energy source: expected one of {sorted(ENERGY_SPREAD_FLOOR)}, "
                       f"found {source!r}")
    if source == "loudness" and not music.has_audio:
        warnings.warn(f"{music.source}: no audio samples, so stage 1's energy term reads the onset "
                      f"envelope instead of the loudness", stacklevel=3)
        source = "onset"
    if source == "loudness":
        curve = music_loudness(music).astype(np.float64)
    else:
        curve = np.maximum(music.features[:, 0].astype(np.float64), 0.0)
    csum = np.concatenate([[0.0], np.cumsum(curve)])
    s, e = bounds[:, 0], np.minimum(bounds[:, 1], len(curve))
    means = (csum[e] - csum[s]) / np.maximum(e - s, 1)
    return (means if source == "loudness" else np.log(means + 1e-3)), source


def energy_cost(music_energy: np.ndarray, emission: np.ndarray, graph: MotionGraph, *,
                candidates: int = 32, floor: float = 0.0) -> np.ndarray:
    """(W, n) energy term of the emission (see Stage1Config): ``-z_w * z_wc``.

    z_w: window w's ``music_energy`` (W,) standardised over the song (spread at least
    ``floor``). z_wc: clip c's ``clip_energy`` standardised by the mean and std of the energies
    of window w's ``candidates`` clips of lowest ``emission`` (W, n), capped at +-ENERGY_Z_CAP.
    So among the clips that already fit the music, a loud window prefers the livelier ones and a
    quiet window the calmer ones, and a window of average energy is left as it was (its term is
    0): the term reorders the candidates and does not pull every window to the graph's average
    clip."""
    zm = _standardised(np.asarray(music_energy, np.float64), floor)          # (W,)
    ce = clip_energy(graph)
    m = int(min(max(candidates, 2), emission.shape[1]))
    top = np.argpartition(emission, m - 1, axis=1)[:, :m]                   # (W, m)
    mu, sd = ce[top].mean(axis=1), np.maximum(ce[top].std(axis=1), 1e-3)
    zc = np.clip((ce[None, :] - mu[:, None]) / sd[:, None], -ENERGY_Z_CAP, ENERGY_Z_CAP)
    return -zm[:, None] * zc


def beat_embedder(window: int, sigma_s: float = 1 / 12) -> Embedder:
    """An untrained rhythm baseline: music -> its beat train (one-hot beats, blurred by a Gaussian
    of ``sigma_s``), motion -> minus its smoothed joint speed (kinematic beats are speed minima);
    both centred and unit-norm over the window's L frames. Their cosine is high when the body
    slows down on the music's beats, which is what the beat-align score rewards."""
    sig = sigma_s * MODEL_FPS

    def music(w: MusicWindows):
        return _centred_unit(gaussian_filter1d(w.features[..., BEAT_COLUMN], sig, axis=-1))

    def motion(v):
        return _centred_unit(-gaussian_filter1d(motion_speed(v), sig, axis=-1))

    return Embedder(music, motion, int(window), "beats")


def random_embedder(window: int, dim: int = 16, seed: int = 0) -> Embedder:
    """Random linear maps of window-mean features (tests and speed measurements only)."""
    rng = np.random.default_rng(seed)
    pm, pd = rng.standard_normal((35, dim)), rng.standard_normal((151, dim))
    return Embedder(lambda w: l2_normalise(w.features.mean(1) @ pm),
                    lambda v: l2_normalise(np.asarray(v).mean(1) @ pd), int(window), "random")


def as_embedder(model_or_embedder) -> Embedder:
    if isinstance(model_or_embedder, Embedder):
        return model_or_embedder
    if hasattr(model_or_embedder, "motion_encoder") and hasattr(model_or_embedder, "music_encoder"):
        return Embedder.from_contrastive(model_or_embedder)
    raise MrdError(f"stage1: expected an Embedder or a ContrastiveModel, found "
                   f"{type(model_or_embedder).__name__}")


# ---- the graph ----------------------------------------------------------------------------------

def _motions_of(database) -> tuple[list, list | None]:
    """Motions (and names) from a list of Motion, a SynthDataset / list of songs (``.motion``)."""
    items = list(getattr(database, "items", database))
    motions, names = [], []
    for i, it in enumerate(items):
        m = it if isinstance(it, Motion) else getattr(it, "motion", None)
        if not isinstance(m, Motion):
            raise MrdError(f"database[{i}]: expected a Motion or an item with .motion, found "
                           f"{type(it).__name__}")
        motions.append(m)
        names.append(str(getattr(it, "name", m.meta.get("name", f"take{i:03d}"))))
    return motions, names


def build_graph(database, embedder, *, config: GraphConfig | None = None,
                clip_len: int | None = None, beats: Sequence | None = None,
                beats_per_clip: int = 4, prune: bool = True) -> MotionGraph:
    """Clip bank -> embeddings -> Algorithm 1 -> (pruned) graph. ``clip_len`` defaults to the
    embedder's window; ``beats`` (seconds per take) make beat-aligned clips."""
    emb = as_embedder(embedder)
    motions, names = _motions_of(database)
    bank = ClipBank.from_motions(motions, clip_len or emb.window, beats=beats,
                                 beats_per_clip=beats_per_clip, names=names)
    bank = bank.embed(emb.motion, length=emb.window)
    graph = MotionGraph.build(bank, config or GraphConfig())
    return graph.prune() if prune else graph


def load_or_build(path, database, embedder, **kwargs) -> MotionGraph:
    """Load the graph saved at ``path`` (.npz + .json) or build it and save it there."""
    base = os.fspath(path)
    base = base[:-4] if base.endswith(".npz") else base
    if os.path.exists(base + ".npz") and os.path.exists(base + ".json"):
        return MotionGraph.load(base)
    graph = build_graph(database, embedder, **kwargs)
    graph.save(base)
    return graph


# ---- stage 1 ------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Stage1Config:
    """Search and stitching settings.

    search: "viterbi" (exact) or "beam" (TANGO's repetition penalty). penalty: per synthetic edge
    (TANGO: 0.1); continuity_weight: times the edge's continuity cost; beam_width (TANGO ~16);
    repetition: the penalty's factor (0.1 exp(visits)); top_k: candidates per window for stage 2.
    energy_weight: adds ``energy_weight * energy_cost`` to every emission (ours; 0 = the paper's
    emission): ``-z_w z_wc``, the window's music energy (``energy_source``: "loudness", the mean
    RMS level in dB, or "onset", the log mean onset envelope; standardised over the song, spread
    floored at ``ENERGY_SPREAD_FLOOR``) times the clip's motion energy (log mean joint speed)
    standardised among the window's ``energy_candidates`` best-fitting clips, so loud passages
    pick the livelier of the clips that fit and quiet ones the calmer.
    retime: warp the stitched dance so its kinematic beats land on the music's beats
    (``retiming.RetimeConfig``; None = as retrieved, the paper's stage 1), on the beats of
    ``beat_tracker`` ("dynamic": a local tempo per frame, "fixed": the features' beat column).
    """

    search: str = "viterbi"
    penalty: float = 0.1
    continuity_weight: float = 0.1
    beam_width: int = 16
    repetition: float = 0.1
    top_k: int = 4
    smoothing: SmoothingConfig = field(default_factory=SmoothingConfig)
    energy_weight: float = 0.0
    energy_source: str = "loudness"
    energy_candidates: int = 32
    retime: RetimeConfig | None = None
    beat_tracker: str = "dynamic"

    def __post_init__(self):
        if self.search not in ("viterbi", "beam"):
            raise MrdError(f"Stage1Config.search: expected 'viterbi' or 'beam', "
                           f"found {self.search!r}")
        if self.energy_source not in ENERGY_SPREAD_FLOOR:
            raise MrdError(f"Stage1Config.energy_source: expected one of "
                           f"{sorted(ENERGY_SPREAD_FLOOR)}, found {self.energy_source!r}")
        if not (isinstance(self.energy_candidates, int) and self.energy_candidates >= 2):
            raise MrdError(f"Stage1Config.energy_candidates: expected an int >= 2, found "
                           f"{self.energy_candidates!r}")
        if self.beat_tracker not in ("fixed", "dynamic"):
            raise MrdError(f"Stage1Config.beat_tracker: expected 'fixed' or 'dynamic', "
                           f"found {self.beat_tracker!r}")

    @classmethod
    def tiny(cls) -> "Stage1Config":
        return cls(retime=RetimeConfig())

    @classmethod
    def paper(cls) -> "Stage1Config":
        return cls(search="beam", top_k=4)


@dataclass(frozen=True)
class Stage1Result:
    """``motion_mg`` (T frames at 30 fps); ``path`` (W,) graph nodes and ``clips`` (W,) bank clip
    indices; ``candidates`` (W, K) graph nodes (the path's node first) and ``candidate_clips``;
    ``windows`` (W, 2) frame bounds; ``emission`` (W, n); ``cost``; ``stitch`` (seams)."""

    motion_mg: Motion
    path: np.ndarray
    clips: np.ndarray
    candidates: np.ndarray
    candidate_clips: np.ndarray
    windows: np.ndarray
    emission: np.ndarray
    cost: float
    stitch: StitchResult
    method: str
    retiming: Retiming | None = None

    def candidate_motion(self, graph: MotionGraph, k: int | None = None) -> np.ndarray:
        """(T, K, 151) float32: for every music frame, the EDGE vectors of the first ``k``
        (default all) candidate clips of its window, each cut/retimed to the window like the
        path's clips (root as recorded in each clip's own take: not aligned; the motion encoder
        is translation-invariant). The one builder of stage 2's candidate input; see
        ``candidate_frames`` for the same built a range of frames at a time."""
        frames = self.candidate_frames(graph, k)
        return frames[0:len(frames)]

    def candidate_frames(self, graph: MotionGraph, k: int | None = None) -> "CandidateFrames":
        """``candidate_motion`` without building it: ``frames[a:b]`` builds frames [a, b) only
        (stage 2 reads one chunk of windows at a time, so memory does not grow with the song)."""
        clips = np.asarray(self.candidate_clips)
        k = clips.shape[1] if k is None else int(k)
        if k > clips.shape[1]:
            # A graph of fewer clips than the model's K (a toy database) repeats its ranking:
            # the condition keeps its shape, and the best clips appear more than once.
            warnings.warn(f"stage 1 found {clips.shape[1]} candidate clips per window, the model "
                          f"takes {k}: repeating the ranked candidates", stacklevel=2)
            clips = clips[:, np.arange(k) % clips.shape[1]]           # (W, k), cyclic
        return CandidateFrames(graph, self.windows, clips[:, :k], self.retiming)


class CandidateFrames:
    """Stage 1's top-k candidates per music frame, (T, K, 151) float32, built on demand:
    ``frames[a:b]`` (a slice with step 1) returns the (b - a, K, 151) array; ``shape``, ``ndim``
    and ``len`` as for the array. With retiming, frame f blends the unwarped frames around
    ``retiming.source_frames[f]`` (the candidates follow motion_mg's time warp)."""

    ndim = 3

    def __init__(self, graph: MotionGraph, windows: np.ndarray, clips: np.ndarray, retiming):
        self.graph, self.windows, self.clips, self.retiming = graph, windows, clips, retiming
        self.n_frames = int(windows[-1, 1])
        self.shape = (self.n_frames, clips.shape[1], MOTION_DIM)

    def __len__(self) -> int:
        return self.n_frames

    def _unwarped(self, lo: int, hi: int) -> np.ndarray:
        """(hi - lo, K, 151): the retrieved clips' vectors of frames [lo, hi), before retiming."""
        out = np.zeros((hi - lo, self.clips.shape[1], MOTION_DIM), np.float32)
        cut = self.graph.bank.segmentation == "fixed"
        for (s, e), row in zip(self.windows, self.clips):
            if e <= lo or s >= hi:
                continue
            a, b = max(s, lo), min(e, hi)
            for j, c in enumerate(row):
                r, root = retime(self.graph.bank.clip_motion(int(c)), int(e - s), cut)
                out[a - lo:b - lo, j] = Motion(r, root, MODEL_FPS).to_vector()[a - s:b - s]
        return out

    def __getitem__(self, key) -> np.ndarray:
        if not isinstance(key, slice) or key.step not in (None, 1):
            raise DataError(f"candidate frames: expected a slice a:b, found {key!r}")
        a, b, _ = key.indices(self.n_frames)
        b = max(a, b)
        if self.retiming is None:
            return self._unwarped(a, b)
        f = self.retiming.source_frames[a:b]
        i0 = np.floor(f).astype(np.int64)
        i1 = np.minimum(i0 + 1, self.n_frames - 1)
        if b == a:
            return self._unwarped(0, 0)
        lo, hi = int(i0.min()), int(i1.max()) + 1
        src = self._unwarped(lo, hi)
        w = (f - i0).astype(np.float32)[:, None, None]
        return src[i0 - lo] * (1 - w) + src[i1 - lo] * w


def retime(motion: Motion, n_frames: int, cut: bool) -> tuple[np.ndarray, np.ndarray]:
    """A clip fitted to a window of ``n_frames``: its first frames when ``cut`` and it is long
    enough, else slerp-resampled to exactly ``n_frames`` (a tempo change). -> (rotations, root)."""
    L = len(motion)
    if L == n_frames or (cut and n_frames < L):
        return motion.rotations[:n_frames], motion.root[:n_frames]
    t = np.linspace(0.0, L - 1, n_frames) if n_frames > 1 else np.zeros(1)
    resampled = sample_motion(motion, t)
    return resampled.rotations, resampled.root


def assemble(graph: MotionGraph, path, windows,
             config: SmoothingConfig | None = None) -> StitchResult:
    """Stitch the clips of ``path`` (graph nodes) into the windows' lengths."""
    path = np.asarray(path)
    clips = graph.nodes[path]
    nat_next = graph.natural_next()
    natural = np.r_[True, nat_next[path[:-1]] == path[1:]]
    cut = graph.bank.segmentation == "fixed"
    lengths = [int(e - s) for s, e in windows]
    # one clip at a time (a generator): memory holds the stitched dance and one clip
    segs = (retime(graph.bank.clip_motion(c), n, cut) for c, n in zip(clips, lengths))
    return stitch_stream(segs, lengths, natural, MODEL_FPS, config)


def stage1(music, graph, model_or_embedder, *, sr: int | None = None,
           config: Stage1Config | None = None) -> Stage1Result:
    """Retrieve and stitch a dance for ``music``.

    music: a ``mrdlib.music.Music`` (decoded once by the caller), a file path, (N,) audio at
           ``sr`` Hz, or (T, 35) music features at 30 fps when ``sr`` is None (features suffice
           unless the embedder reads audio: the paper's spectrogram music encoder).
    graph: a (pruned) ``MotionGraph`` with embeddings, or a database (list of Motion, a
           SynthDataset), from which a graph is built here (build once and pass it instead).
    model_or_embedder: a ContrastiveModel or an ``Embedder``.
    """
    from ..music import Music
    config = config or Stage1Config()
    emb = as_embedder(model_or_embedder)
    if not isinstance(graph, MotionGraph):
        graph = build_graph(graph, emb)
    if isinstance(music, (Music, str, os.PathLike)) or sr is not None:
        music = Music.load(music, sr)
    else:
        feats = np.asarray(music, np.float32)
        if feats.ndim != 2 or feats.shape[1] != 35:
            raise MrdError(f"stage1: expected (T, 35) music features at 30 fps (or audio with sr), "
                           f"found shape {feats.shape}")
        music = Music.from_features(feats)
    feats = music.features
    audio = None
    if emb.needs_audio:
        if not music.has_audio:
            raise MrdError("stage1: the contrastive model's music encoder needs audio; pass the "
                           "music file, a Music value or samples with their sr, not features")
        audio = music.audio_at(AUDIO_SR_MODEL)
    bpw = 4 if graph.bank.segmentation == "beats" else None
    windows = music_windows(feats, graph.bank.clip_len, embed_len=emb.window,
                            beats_per_window=bpw, audio=audio, sr=AUDIO_SR_MODEL)
    emission = emission_matrix(emb.music(windows), graph.emb)                  # (W, n)
    if config.energy_weight:
        energy, source = window_energy(music, windows.bounds, config.energy_source)
        emission = emission + config.energy_weight * energy_cost(
            energy, emission, graph, candidates=config.energy_candidates,
            floor=ENERGY_SPREAD_FLOOR[source])
    trans = transition_costs(graph.edges, config.penalty, config.continuity_weight)
    if config.search == "viterbi":
        res = viterbi(emission, graph.edges, trans)
    else:
        res = beam_search(emission, graph.edges, trans, config.beam_width, config.repetition)
    cand = top_k_candidates(emission, graph.edges, trans, config.top_k, path=res.path)
    st = assemble(graph, res.path, windows.bounds, config.smoothing)
    if len(st.motion) != len(feats):      # internal invariant: windows tile the music exactly
        raise AssertionError(f"stage1 produced {len(st.motion)} frames for {len(feats)}")
    motion_mg, retiming = st.motion, None
    if config.retime is not None:
        motion_mg, retiming = beat_retime(st.motion, music.dance_beats(config.beat_tracker),
                                          config.retime)
    return Stage1Result(motion_mg, res.path, graph.nodes[res.path], cand, graph.nodes[cand],
                        windows.bounds, emission, res.cost, st, res.method, retiming)


def candidate_motion(result: Stage1Result, graph: MotionGraph, k: int | None = None) -> np.ndarray:
    """``result.candidate_motion(graph, k)`` (the older function name)."""
    return result.candidate_motion(graph, k)


def random_walk_motion(graph: MotionGraph, n_frames: int, seed: int = 0,
                       config: SmoothingConfig | None = None) -> Motion:
    """The baseline: a uniform random walk on the graph, stitched the same way, ``n_frames``
    long."""
    from .search import random_walk
    windows = tiling_bounds(n_frames, graph.bank.clip_len)
    path = random_walk(graph.edges, len(graph), len(windows), seed)
    return assemble(graph, path, windows, config).motion
