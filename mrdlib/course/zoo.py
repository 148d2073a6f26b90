"""The course models: trained once, deterministically, cached, and loaded in seconds afterwards, so
every notebook (02, 03 and the later ones) gets the same model whichever runs first.

Cache layout (``cache_dir()`` = ``$MRD_CACHE`` or ``~/.cache/mrdlib``)::

    <cache>/data/<name>-<profile>-<key>/{train,val,test}.npz      windowed data sets
                                       /summary.json              their fingerprints (keys)
    <cache>/models/<name>-<profile>-<key>/model.safetensors        weights
                                         /config.json             config + metadata (history, ...)
    <cache>/models/graph-<profile>-<key>/graph.{npz,json}          the course motion graph
                                        /database.json            its database fingerprint

The key is a hash of everything the result depends on: the model config, the data (the windows'
own fingerprint, itself keyed by the data settings and the source code that makes the data), the
source code of the model's package and mrdlib's version. Change any of them and a new entry is
trained; nothing stale is ever loaded. Entries are written to a temporary folder and renamed, so an
interrupted run leaves no half model behind, and two processes racing to train the same entry
both end with a complete one.

Both recipes are here: ``contrastive(profile)`` (Sec. 3.1) and ``diffusion(profile)`` (Sec. 3.3),
each reading its settings from the ``Profile`` tree (``mrdlib.profiles``). To add a model, write
``<name>(profile)`` that builds a key with ``cache_key`` and calls ``cached_model`` with a
``train`` function (returning a model with ``save(folder, meta=...)``) and a ``load`` function.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from .. import __version__, profiles
from ..errors import ModelError
from ..progress import announce

# ------------------------------------------------------------------------------------------------
# Shared machinery
# ------------------------------------------------------------------------------------------------


def cache_dir() -> Path:
    """``$MRD_CACHE`` or ``~/.cache/mrdlib`` (created on first use)."""
    root = Path(os.environ.get("MRD_CACHE") or Path.home() / ".cache" / "mrdlib")
    root.mkdir(parents=True, exist_ok=True)
    return root


def source_fingerprint(*relative_paths: str) -> str:
    """sha256 of mrdlib source files or folders (paths relative to the package, e.g.
    ``"contrastive"``, ``"audio.py"``): any edit to the code that makes a model changes its key."""
    pkg = Path(__file__).resolve().parent.parent          # the mrdlib package
    h = hashlib.sha256()
    for rel in relative_paths:
        p = pkg / rel
        if p.is_dir():
            files = sorted(p.rglob("*.py"))
        else:
            files = sorted(pkg.glob(rel)) if "*" in rel else [p]
        for f in files:
            if f.exists():
                h.update(str(f.relative_to(pkg)).encode() + b"\0" + f.read_bytes())
    return h.hexdigest()


def cache_key(**parts) -> str:
    """A short stable hash of JSON-serialisable ``parts`` (config dicts, fingerprints, version)."""
    blob = json.dumps({"mrdlib": __version__, **parts}, sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def _publish(tmp: Path, final: Path) -> None:
    """Rename a finished temporary folder onto ``final`` (if another process won the race, keep
    theirs and drop ours)."""
    try:
        os.replace(tmp, final)
    except OSError:
        shutil.rmtree(tmp, ignore_errors=True)


def cached_model(kind: str, profile: str, key: str, train: Callable[[], tuple], load: Callable,
                 progress: bool | None = None):
    """Load ``models/<kind>-<profile>-<key>`` with ``load(folder)``, or call ``train()`` ->
    ``(model, meta)``, save it there (``model.save(folder, meta=meta)``) and return it. A corrupt
    entry (ModelError on load) is trained again. Training is announced on stderr first (the
    ``progress`` switch of ``mrdlib.progress``)."""
    final = cache_dir() / "models" / f"{kind}-{profile}-{key}"
    if final.exists():
        try:
            return load(final)
        except ModelError:
            shutil.rmtree(final, ignore_errors=True)
    announce(f"first run: training the {kind} model of the {profile} profile; it is cached in "
             f"{final.parent} for later runs", progress)
    model, meta = train()
    final.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".tmp-{kind}-", dir=final.parent))
    model.save(tmp, meta=meta)
    _publish(tmp, final)
    return load(final)


def contrastive_key(cm) -> str:
    """The key part that stands for a contrastive model in the keys of what is built from it (the
    diffusion model, the graph): its config and a hash of its weights, so any change that alters
    the weights -- code, data or settings -- rebuilds what depends on them."""
    from ..io_utils import fingerprint_arrays
    weights = [t.detach().cpu().numpy() for _, t in sorted(cm.state_dict().items())]
    return cache_key(config=cm.config.to_dict(), weights=fingerprint_arrays(*weights))


# ------------------------------------------------------------------------------------------------
# Contrastive model (paper Sec. 3.1) -- owner: contrastive issue
# ------------------------------------------------------------------------------------------------

#: Source files whose code decides the synthetic data and its windows.
DATA_SOURCES = ("data/synth*.py", "data/windows.py", "audio.py", "beats.py", "motion.py",
                "skeleton.py", "rotations.py")
#: Source files whose code decides the diffusion model's trained weights (the inference-only
#: modules -- refine, contact clean-up, long-form stitching -- are left out, so changing how
#: stage 2 runs does not retrain it).
DIFFUSION_TRAINING_SOURCES = ("diffusion/train.py", "diffusion/data.py", "diffusion/model.py",
                              "diffusion/losses.py", "diffusion/denoiser.py",
                              "diffusion/fusion.py", "diffusion/layers.py", "diffusion/optim.py",
                              "diffusion/schedule.py", "diffusion/sample.py", "motion.py",
                              "skeleton.py")
#: Source files whose code builds the motion graph (search, smoothing and retiming run on it
#: at inference and are left out).
GRAPH_BUILD_SOURCES = ("graph/bank.py", "graph/edges.py", "graph/prune.py",
                       "graph/motion_graph.py")


@dataclass(frozen=True)
class ContrastiveData:
    """Windows of the profile's synthetic world, by song split: ``train`` with the training stride
    (overlapping windows), ``val`` and ``test`` with stride = window (non-overlapping) and one
    window per distinct music, so every query has exactly one right answer."""

    train: object
    val: object
    test: object


def _data_entry(prof, config) -> Path:
    """The cache folder of the contrastive windows of ``prof`` with ``config``."""
    with_audio = config.music.kind == "spectrogram"
    spec = {"n_songs": prof.world.n_songs, "seconds": prof.world.seconds, "seed": prof.world.seed,
            "window_s": config.window_s, "stride_s": config.stride_s, "audio": with_audio}
    key = cache_key(spec=spec, src=source_fingerprint(*DATA_SOURCES))
    return cache_dir() / "data" / f"contrastive-{prof.name}-{key}"


def contrastive_data(profile: str | None = None, config=None,
                     progress: bool | None = None) -> ContrastiveData:
    """The windows the course's contrastive model is trained and evaluated on (cached .npz); the
    first run announces and shows the synthesis of the world and its windows (``progress``)."""
    prof = profiles.resolve(profile)
    name = prof.name
    config = config or prof.contrastive
    n_songs, seconds, seed = prof.world.n_songs, prof.world.seconds, prof.world.seed
    with_audio = config.music.kind == "spectrogram"
    folder = _data_entry(prof, config)
    splits = DATA_SPLITS
    if all((folder / f"{s}.npz").exists() for s in splits):
        from ..data.windows import WindowSet
        try:
            return ContrastiveData(*(WindowSet.load(folder / f"{s}.npz") for s in splits))
        except Exception:  # unreadable cache entry: rebuild it below
            shutil.rmtree(folder, ignore_errors=True)
    from ..data.synth import make_dataset
    from ..data.windows import paired_windows
    announce(f"first run: making the {name} profile's synthetic world ({n_songs} songs x "
             f"{seconds:g} s) and its training windows; cached in {folder.parent}", progress)
    dataset = make_dataset(n_songs, seconds, seed, progress=progress)
    sets = {}
    for s in splits:
        if s == "train":
            sets[s] = paired_windows(dataset.split(s), config.window_s, config.stride_s,
                                     with_audio=with_audio, progress=progress)
        else:
            sets[s] = paired_windows(dataset.split(s), config.window_s, config.window_s,
                                     with_audio=with_audio, progress=progress).one_per_music()
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=".tmp-data-", dir=folder.parent))
    for s in splits:
        sets[s].save(tmp / f"{s}.npz")
    _write_data_summary(tmp, sets)
    _publish(tmp, folder)
    return ContrastiveData(sets["train"], sets["val"], sets["test"])


DATA_SPLITS = ("train", "val", "test")
#: Beside a data entry's .npz files: what the keys built from the windows read of them (each
#: split's ``WindowSet.fingerprint()`` and the window length), so that loading a cached model
#: need not read tens of MB of windows. Each split is recorded with its file's size and
#: modification time; a summary whose files differ is not used (and is rewritten).
DATA_SUMMARY = "summary.json"


@dataclass(frozen=True)
class DataSummary:
    """What the model keys need of ``contrastive_data``: ``fingerprints`` (split ->
    ``WindowSet.fingerprint()``) and ``window`` (frames per window, ``WindowSet.window``)."""

    fingerprints: dict
    window: int


def _file_stamp(path: Path) -> list:
    st = path.stat()
    return [st.st_size, st.st_mtime_ns]


def _write_data_summary(folder: Path, sets: dict) -> DataSummary:
    """Write ``DATA_SUMMARY`` of the splits ``sets`` (saved in ``folder``); a cache that cannot be
    written is left without one (the summary is then computed each time)."""
    from ..io_utils import atomic_write_text
    summary = DataSummary({s: sets[s].fingerprint() for s in DATA_SPLITS},
                          int(sets["train"].window))
    try:
        record = {"window": summary.window,
                  "splits": {s: {"fingerprint": summary.fingerprints[s],
                                 "file": _file_stamp(folder / f"{s}.npz")} for s in DATA_SPLITS}}
        atomic_write_text(folder / DATA_SUMMARY, json.dumps(record, indent=1))
    except OSError:
        pass
    return summary


def _read_data_summary(folder: Path) -> DataSummary | None:
    """The summary of a data entry, or None when it is missing, unreadable or stale."""
    try:
        record = json.loads((folder / DATA_SUMMARY).read_text())
        splits = record["splits"]
        for s in DATA_SPLITS:
            if list(splits[s]["file"]) != _file_stamp(folder / f"{s}.npz"):
                return None
        fingerprints = {s: str(splits[s]["fingerprint"]) for s in DATA_SPLITS}
        return DataSummary(fingerprints, int(record["window"]))
    except (OSError, ValueError, KeyError, TypeError):
        return None


def contrastive_data_summary(profile=None, config=None,
                             progress: bool | None = None) -> DataSummary:
    """The fingerprints and window length of ``contrastive_data(profile, config)`` without
    loading its windows when the cache entry has a valid summary (else the windows are loaded,
    or made, as ``contrastive_data`` does, and the summary is written)."""
    prof = profiles.resolve(profile)
    config = config or prof.contrastive
    folder = _data_entry(prof, config)
    summary = _read_data_summary(folder)
    if summary is None:
        data = contrastive_data(prof, config, progress=progress)
        sets = {"train": data.train, "val": data.val, "test": data.test}
        summary = _write_data_summary(folder, sets) if folder.is_dir() else \
            DataSummary({s: sets[s].fingerprint() for s in DATA_SPLITS}, int(data.train.window))
    return summary


def contrastive(profile: str | None = None, *, config=None, progress: bool | None = None):
    """The course's ContrastiveModel for ``profile`` (eval mode): from the cache, or trained
    deterministically on ``contrastive_data(profile)`` (tiny: well under a minute on 2 cores).
    ``model.meta`` holds the training ``history``, the data fingerprint and the profile."""
    from ..contrastive import ContrastiveModel, train_contrastive

    prof = profiles.resolve(profile)
    name = prof.name
    config = config or prof.contrastive
    summary = contrastive_data_summary(prof, config, progress=progress)
    data_fp = summary.fingerprints["train"] + summary.fingerprints["val"]
    key = cache_key(config=config.to_dict(), data=data_fp, src=source_fingerprint("contrastive"))

    def train():
        data = contrastive_data(prof, config, progress=progress)
        result = train_contrastive(config, data.train, val_windows=data.val, progress=progress)
        return result.model, {"history": result.history, "data_fingerprint": data_fp,
                              "profile": name, "mrdlib": __version__}

    return cached_model("contrastive", name, key, train, ContrastiveModel.load, progress)


# ------------------------------------------------------------------------------------------------
# Diffusion model (paper Sec. 3.3)
# ------------------------------------------------------------------------------------------------


def diffusion(profile=None, *, retrieval: bool = True, steps: int | None = None, config=None,
              progress: bool | None = None, contrastive_model=None):
    """The course's stage-2 DiffusionModel for ``profile`` (EMA weights, eval mode, contrastive
    encoders attached), cached or trained deterministically on the contrastive model's training
    windows (``contrastive_data``), with candidates retrieved by the course contrastive model from
    other songs. ``retrieval=False``: the diffusion-only baseline, same model and training budget
    with the candidates always dropped. ``steps`` overrides the profile's training steps (the
    benchmark trains longer). ``model.meta`` holds the training history and timing. The key
    covers the configs, the data, the contrastive model and ``DIFFUSION_TRAINING_SOURCES``."""
    import time

    from ..contrastive.train import fixed_threads
    from ..diffusion.data import contrastive_music_embedder, training_data
    from ..diffusion.model import seeded_model
    from ..diffusion.train import load_model, train

    prof = profiles.resolve(profile)
    name = prof.name
    cm = contrastive_model if contrastive_model is not None else contrastive(prof)
    summary = contrastive_data_summary(prof, progress=progress)
    cfg = diffusion_config(prof, cm, summary.window, config=config, retrieval=retrieval)
    tcfg = prof.diffusion_train if steps is None else dataclasses.replace(prof.diffusion_train,
                                                                          steps=steps)
    cm_key = contrastive_key(cm)
    key = cache_key(config=cfg.to_dict(), train=dataclasses.asdict(tcfg),
                    data=summary.fingerprints["train"], contrastive=cm_key,
                    src=source_fingerprint(*DIFFUSION_TRAINING_SOURCES))
    embedder = contrastive_music_embedder(cm)

    def fit():
        t0 = time.perf_counter()
        cdata = contrastive_data(prof, progress=progress)
        # The training windows' embeddings and retrieval run at the training's own thread
        # count too, so the weights do not depend on the caller's (the key holds tcfg.threads).
        with fixed_threads(tcfg.threads):
            data, norm, mu, sd = training_data(cdata.train, cm, cfg.fusion.n_candidates,
                                               retrieval=retrieval)
        model = seeded_model(tcfg.seed, cfg, norm, music_mean=mu, music_std=sd)
        result = train(model, data, tcfg, progress=progress)
        meta = {"history": result.history, "train_seconds": time.perf_counter() - t0,
                "profile": name, "n_windows": len(data), "mrdlib": __version__}
        result.model.meta = meta
        return result.model, meta

    def load(folder):
        m = load_model(folder, candidate_encoder=cm.motion_encoder, music_embedder=embedder)
        m.meta = json.loads((folder / "config.json").read_text()).get("meta", {})
        return m

    return cached_model("diffusion" if retrieval else "diffusion-only", name, key, fit, load,
                        progress)


def course_world(profile=None):
    """The synthetic world the course models learn from (``profile.world``: the same songs and
    split as ``contrastive_data``): a ``SynthDataset``; its ``test`` songs are never seen in
    training."""
    from ..data.synth import make_dataset
    world = profiles.resolve(profile).world
    return make_dataset(world.n_songs, world.seconds, world.seed)


def graph_database(dataset) -> list:
    """The motions a graph is built from (a SynthDataset, a list of Motion or of items with
    ``.motion``), at 30 fps, each named after its take (no edges into overlapping windows of the
    same take); DataError when there are none."""
    from ..errors import DataError
    from ..graph.stage1 import _motions_of
    from ..motion import MODEL_FPS
    motions, names = _motions_of(dataset)
    if not motions:
        raise DataError("fit: expected a database with at least one motion, found none")
    return [(m if m.fps == MODEL_FPS else m.resample(MODEL_FPS)).copy(meta={**m.meta, "name": n})
            for m, n in zip(motions, names)]


def database_fingerprint(motions) -> str:
    """Fingerprint of a motion database (the rotations of every take, float32)."""
    import numpy as np

    from .manifest import fingerprint_arrays
    return fingerprint_arrays(*[np.asarray(m.rotations, np.float32) for m in motions])


class _CachedGraph:
    """A MotionGraph and its database fingerprint, in the shape ``cached_model`` stores."""

    def __init__(self, graph, fingerprint: str):
        self.graph, self.fingerprint = graph, fingerprint

    def save(self, folder, meta=None) -> None:
        from ..io_utils import atomic_write_text
        self.graph.save(Path(folder) / "graph")
        atomic_write_text(Path(folder) / "database.json",
                          json.dumps({"fingerprint": self.fingerprint, **(meta or {})}))

    @classmethod
    def load(cls, folder) -> "_CachedGraph":
        from ..graph import MotionGraph
        try:
            fingerprint = json.loads((Path(folder) / "database.json").read_text())["fingerprint"]
            return cls(MotionGraph.load(Path(folder) / "graph"), fingerprint)
        except (OSError, ValueError, KeyError, TypeError) as e:   # DataError is a ValueError
            raise ModelError(f"{folder}: unreadable cached motion graph ({e})") from None


def course_graph(profile=None, *, contrastive_model=None, config=None,
                 progress: bool | None = None):
    """(graph, database fingerprint): the pruned motion graph of the course world's training
    split (``pipeline.course_world``), clips embedded by the course contrastive model, built once
    and cached (building it needs the whole synthetic world: seconds on every run otherwise).
    The key covers the world, the graph config, the contrastive model and the source of
    ``graph/`` and of the data."""
    from ..graph.stage1 import Embedder, build_graph

    prof = profiles.resolve(profile)
    cm = contrastive_model if contrastive_model is not None else contrastive(prof)
    config = config or prof.graph
    cm_key = contrastive_key(cm)
    key = cache_key(world=dataclasses.asdict(prof.world), graph=dataclasses.asdict(config),
                    contrastive=cm_key, src=source_fingerprint(*GRAPH_BUILD_SOURCES, *DATA_SOURCES))

    def build():
        motions = graph_database(course_world(prof).split("train"))
        graph = build_graph(motions, Embedder.from_contrastive(cm), config=config)
        return _CachedGraph(graph, database_fingerprint(motions)), {"profile": prof.name}

    entry = cached_model("graph", prof.name, key, build, _CachedGraph.load, progress)
    return entry.graph, entry.fingerprint


def diffusion_config(profile, contrastive_model, window: int, *, config=None,
                     retrieval: bool = True):
    """The profile's DiffusionConfig fitted to a trained contrastive model: the fusion reads its
    motion tokens (``candidate_dim``, ``candidate_stride``) and music embedding (``emb_dim``);
    ``window`` frames per training window."""
    cm = contrastive_model
    base = config or profiles.resolve(profile).diffusion
    fusion = dataclasses.replace(base.fusion, candidate_dim=cm.config.motion.channels,
                                 emb_dim=cm.embed_dim,
                                 candidate_stride=cm.motion_encoder.downsample)
    return dataclasses.replace(base, window=window, fusion=fusion, retrieval=retrieval)
