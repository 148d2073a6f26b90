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
import time
import zipfile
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
    """``$MRD_CACHE`` or ``~/.cache/mrdlib`` (created on first use); ``ModelError`` naming the
    variable when it is a file or cannot be made."""
    named = os.environ.get("MRD_CACHE")
    root = Path(named or Path.home() / ".cache" / "mrdlib")
    what = f"MRD_CACHE={named}" if named else str(root)
    if root.exists() and not root.is_dir():
        raise ModelError(f"{what}: expected a folder for mrdlib's cache of models and data, "
                         f"found a file")
    try:
        root.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise ModelError(f"{what}: expected a folder for mrdlib's cache of models and data, "
                         f"could not make it ({e.strerror})") from None
    return root


def source_fingerprint(*relative_paths: str) -> str:
    """sha256 of mrdlib source files or folders (paths relative to the package, e.g.
    ``"contrastive"``, ``"audio.py"``): any edit to the code that makes a model changes its key
    (the per-file hashes of ``source_hashes``, hashed together)."""
    blob = json.dumps(source_hashes(*relative_paths), sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()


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


def cached_model(kind: str, profile: str, key, train: Callable[[], tuple], load: Callable,
                 progress: bool | None = None, *, recipe: dict | None = None,
                 shipped_name: str | None = None):
    """The model ``kind`` of ``profile``: the shipped copy when one has ``recipe``'s key (checked
    against its manifest), else ``models/<kind>-<profile>-<key>`` of the cache loaded with
    ``load(folder)``, or ``train()`` -> ``(model, meta)`` saved there (``model.save(folder,
    meta=meta)``) and loaded back. ``key`` may be a callable (computed only when the cache is
    used). A corrupt cache entry (ModelError on load) is trained again. Training is announced on
    stderr first (the ``progress`` switch of ``mrdlib.progress``).

    ``shipped_name``: the request is the shipped course model of that name (a named profile with
    its own settings). When the shipped copy was made by other code or settings, ``ModelError``
    says what changed and how to remake it; nothing is trained. ``MRD_COURSE_MODELS=train``
    ignores the shipped models."""
    rkey = recipe_key(recipe) if recipe is not None else None
    if rkey is not None and _use_shipped():
        models = shipped_manifest().get("models", {})
        for name, entry in sorted(models.items()):
            if entry.get("key") == rkey:
                model = load(verify_shipped(name))
                _remember(model, name, SHIPPED_DIR / name, recipe, rkey, trained=False)
                return model
        if shipped_name is not None and shipped_name in models:
            reason = _stale_reason(models[shipped_name], recipe)
            raise ModelError(
                f"{SHIPPED_DIR / shipped_name}: the shipped course model was made by other code "
                f"or settings than this mrdlib's (changed: {reason}); remake the course models "
                f"with `{REMAKE_COMMAND}`, or set {COURSE_MODELS_ENV}=train to train this one "
                f"into the cache")
    key = key() if callable(key) else key
    final = cache_dir() / "models" / f"{kind}-{profile}-{key}"
    if final.exists():
        try:
            model = load(final)
            _remember(model, shipped_name, final, recipe, rkey, trained=False)
            return model
        except ModelError:
            shutil.rmtree(final, ignore_errors=True)
    announce(f"first run: training the {kind} model of the {profile} profile; it is cached in "
             f"{final.parent} for later runs", progress)
    t0 = time.perf_counter()
    model, meta = train()
    seconds = time.perf_counter() - t0
    final.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".tmp-{kind}-", dir=final.parent))
    model.save(tmp, meta=meta)
    _publish(tmp, final)
    model = load(final)
    _remember(model, shipped_name, final, recipe, rkey, trained=True, seconds=seconds)
    return model


def _remember(model, name, folder, recipe, rkey, *, trained: bool, seconds: float = 0.0):
    """Note where ``model`` came from (``OBTAINED``) and give it its recipe key
    (``model.meta["recipe_key"]``), which the recipes of the models built on it read."""
    if rkey is None:
        return
    meta = getattr(model, "meta", None)
    if isinstance(meta, dict):
        model.meta = {**meta, "recipe_key": rkey}
    OBTAINED.append({"name": name, "folder": Path(folder), "recipe": recipe, "key": rkey,
                     "trained": trained, "seconds": seconds})


# ------------------------------------------------------------------------------------------------
# Shipped course models: in the repository, loaded by default, never trained
# ------------------------------------------------------------------------------------------------

#: The course models that ship with mrdlib (``make course-models`` remakes them): one folder per
#: model, as ``cached_model`` saves it, and ``manifest.json`` with, for each, the SHA-256 of its
#: files, its recipe (the settings it was made with and the SHA-256 of every source file that
#: decides its weights) and the recipe's key. Training amplifies the floating-point differences
#: between CPUs' BLAS and oneDNN kernels, so a model trained on another machine differs; these
#: files are what every machine loads, and the stored notebook outputs are made with them.
SHIPPED_DIR = Path(__file__).resolve().parent / "models"
SHIPPED_MANIFEST = "manifest.json"
#: ``MRD_COURSE_MODELS``: ``shipped`` (default) loads the shipped models and refuses to train a
#: course model whose shipped copy the code no longer makes; ``train`` ignores them and trains
#: into the cache (what ``make course-models`` does, in an empty cache).
COURSE_MODELS_ENV = "MRD_COURSE_MODELS"
REMAKE_COMMAND = "make course-models"


def source_hashes(*relative_paths: str) -> dict:
    """{path relative to mrdlib: SHA-256} of the source files named by ``relative_paths`` (a
    folder: its ``.py`` files; a glob; a file; missing ones are skipped). Line endings are
    normalised, so a Windows checkout gives the same hashes."""
    pkg = Path(__file__).resolve().parent.parent
    found = {}
    for rel in relative_paths:
        p = pkg / rel
        files = sorted(p.rglob("*.py")) if p.is_dir() else sorted(pkg.glob(rel))
        for f in files:
            text = f.read_bytes().replace(b"\r\n", b"\n")
            found[f.relative_to(pkg).as_posix()] = hashlib.sha256(text).hexdigest()
    return dict(sorted(found.items()))


def recipe_key(recipe: dict) -> str:
    """The key of a recipe: SHA-256 (first 16 hex digits) of its canonical JSON."""
    blob = json.dumps(recipe, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def _settings(value) -> dict:
    """A config (dataclass or ``to_dict``-able) as plain JSON values."""
    d = value.to_dict() if hasattr(value, "to_dict") else dataclasses.asdict(value)
    return json.loads(json.dumps(d, default=str))


def _is_named_profile(prof) -> bool:
    """``prof`` is one of the named trees unchanged (``Profile.tiny()``, not a variant of it)."""
    try:
        return prof.to_dict() == profiles.resolve(prof.name).to_dict()
    except Exception:
        return False


def shipped_manifest(folder: Path | None = None) -> dict:
    """The shipped models' manifest ({} when there is none); ``ModelError`` when unreadable."""
    path = Path(folder or SHIPPED_DIR) / SHIPPED_MANIFEST
    if not path.is_file():
        return {}
    try:
        manifest = json.loads(path.read_text(encoding="utf-8"))
        if not isinstance(manifest, dict) or not isinstance(manifest.get("models"), dict):
            raise ValueError("no 'models' object")
        return manifest
    except (OSError, ValueError) as e:
        raise ModelError(f"{path}: expected the shipped course models' manifest (JSON with a "
                         f"'models' object), found an unreadable file ({e})") from None


def _stale_reason(entry: dict, recipe: dict) -> str:
    """What differs between a shipped entry's recipe and ``recipe`` (settings, sources)."""
    made = entry.get("recipe", {})
    changed = [k for k in sorted(set(made.get("settings", {})) | set(recipe["settings"]))
               if made.get("settings", {}).get(k) != recipe["settings"].get(k)]
    old, new = made.get("sources", {}), recipe["sources"]
    edited = sorted(f for f in set(old) | set(new) if old.get(f) != new.get(f))
    upstream = [k for k in sorted(set(made.get("upstream", {})) | set(recipe["upstream"]))
                if made.get("upstream", {}).get(k) != recipe["upstream"].get(k)]
    parts = ([f"settings {', '.join(changed)}"] if changed else []) + \
        ([f"source {', '.join(edited[:4])}" + (f" and {len(edited) - 4} more" if
                                                len(edited) > 4 else "")] if edited else []) + \
        ([f"the {', '.join(upstream)} model it is built on"] if upstream else [])
    return "; ".join(parts) or "its recipe"


def verify_shipped(name: str, folder: Path | None = None) -> Path:
    """The folder of the shipped model ``name`` after checking every file against the manifest
    (``ModelError`` naming the file when one is missing, changed, or not listed)."""
    from .manifest import folder_files, sha256_file
    root = Path(folder or SHIPPED_DIR)
    entry = shipped_manifest(root).get("models", {}).get(name)
    if entry is None:
        raise ModelError(f"{root / SHIPPED_MANIFEST}: expected an entry for the course model "
                         f"{name!r}, found none (remake them with `{REMAKE_COMMAND}`)")
    where = root / name
    files = entry.get("files", {})
    present = set(folder_files(where)) if where.is_dir() else set()
    for rel, digest in sorted(files.items()):
        if rel not in present:
            raise ModelError(f"{where / rel}: listed in the shipped manifest but missing "
                             f"(remake the course models with `{REMAKE_COMMAND}`)")
        if sha256_file(where / rel) != digest:
            raise ModelError(f"{where / rel}: its SHA-256 differs from the shipped manifest (the "
                             f"file was changed or corrupted; `{REMAKE_COMMAND}` remakes it)")
    extra = sorted(present - set(files))
    if extra:
        raise ModelError(f"{where / extra[0]}: found in a shipped model folder but not listed in "
                         f"its manifest")
    return where


#: {"name", "folder", "recipe", "key", "trained", "seconds"} of every course model this
#: process got through ``cached_model`` with a recipe, in order (``make course-models`` reads it).
OBTAINED: list = []


def _use_shipped() -> bool:
    mode = os.environ.get(COURSE_MODELS_ENV, "shipped").strip().lower() or "shipped"
    if mode not in ("shipped", "train"):
        raise ModelError(f"{COURSE_MODELS_ENV}={mode!r}: expected 'shipped' (load the models in "
                         f"the repository) or 'train' (train course models into the cache)")
    return mode == "shipped"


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
DATA_SOURCES = ("data/synth*.py", "data/windows.py", "windows.py", "audio.py", "beats.py",
                "motion.py", "skeleton.py", "rotations.py")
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


def contrastive_recipe(prof, config=None) -> dict:
    """What decides the course contrastive model's weights, machine-independently: the world
    and the contrastive settings, and the source of ``contrastive/`` and of the data."""
    config = config or prof.contrastive
    return {"settings": {"world": _settings(prof.world), "contrastive": _settings(config)},
            "sources": source_hashes("contrastive", *DATA_SOURCES), "upstream": {}}


def contrastive(profile: str | None = None, *, config=None, progress: bool | None = None):
    """The course's ContrastiveModel for ``profile`` (eval mode): the shipped one
    (``SHIPPED_DIR``) when its recipe matches, else from the cache, or trained deterministically
    on ``contrastive_data(profile)`` (tiny: well under a minute on 2 cores). ``model.meta`` holds
    the training ``history``, the data fingerprint, the profile and the ``recipe_key``."""
    from ..contrastive import ContrastiveModel, train_contrastive

    prof = profiles.resolve(profile)
    name = prof.name
    default = config is None and _is_named_profile(prof)
    config = config or prof.contrastive

    def key():
        summary = contrastive_data_summary(prof, config, progress=progress)
        data_fp = summary.fingerprints["train"] + summary.fingerprints["val"]
        return cache_key(config=config.to_dict(), data=data_fp,
                         src=source_fingerprint("contrastive"))

    def train():
        data = contrastive_data(prof, config, progress=progress)
        data_fp = data.train.fingerprint() + data.val.fingerprint()
        result = train_contrastive(config, data.train, val_windows=data.val, progress=progress)
        return result.model, {"history": result.history, "data_fingerprint": data_fp,
                              "profile": name, "mrdlib": __version__}

    return cached_model("contrastive", name, key, train, ContrastiveModel.load, progress,
                        recipe=contrastive_recipe(prof, config),
                        shipped_name=f"contrastive-{name}" if default else None)


# ------------------------------------------------------------------------------------------------
# Diffusion model (paper Sec. 3.3)
# ------------------------------------------------------------------------------------------------


def diffusion_recipe(prof, config=None, train_config=None, retrieval: bool = True,
                     contrastive_recipe_key: str = "") -> dict:
    """What decides a course diffusion model's weights, machine-independently: the world, the
    diffusion and training settings, whether candidates are retrieved, the contrastive model's
    recipe key and the source of ``DIFFUSION_TRAINING_SOURCES`` and of the data."""
    return {"settings": {"world": _settings(prof.world),
                         "diffusion": _settings(config or prof.diffusion),
                         "train": _settings(train_config or prof.diffusion_train),
                         "retrieval": bool(retrieval)},
            "sources": source_hashes(*DIFFUSION_TRAINING_SOURCES, *DATA_SOURCES),
            "upstream": {"contrastive": contrastive_recipe_key}}


def diffusion(profile=None, *, retrieval: bool = True, steps: int | None = None, config=None,
              progress: bool | None = None, contrastive_model=None, seed: int | None = None):
    """The course's stage-2 DiffusionModel for ``profile`` (EMA weights, eval mode, contrastive
    encoders attached): the shipped one when its recipe matches, else cached or trained
    deterministically on the contrastive model's training windows (``contrastive_data``), with
    candidates retrieved by the course contrastive model from other songs. ``retrieval=False``:
    the diffusion-only baseline, same model and training budget with the candidates always
    dropped. ``steps`` / ``seed`` override the profile's training steps / seed (the benchmarks'
    other seeds train into the cache). ``model.meta`` holds the training
    history and timing. The cache key covers the configs, the data, the contrastive model and
    ``DIFFUSION_TRAINING_SOURCES``."""
    from ..contrastive.train import fixed_threads
    from ..diffusion.data import contrastive_music_embedder, training_data
    from ..diffusion.model import seeded_model
    from ..diffusion.train import load_model, train

    prof = profiles.resolve(profile)
    name = prof.name
    cm = contrastive_model if contrastive_model is not None else contrastive(prof)
    tcfg = prof.diffusion_train
    if steps is not None:
        tcfg = dataclasses.replace(tcfg, steps=steps)
    if seed is not None:
        tcfg = dataclasses.replace(tcfg, seed=int(seed))
    cm_recipe = (getattr(cm, "meta", None) or {}).get("recipe_key")
    recipe = diffusion_recipe(prof, config, tcfg, retrieval, cm_recipe) if cm_recipe else None
    default = config is None and steps is None and seed is None and _is_named_profile(prof)
    kind = "diffusion" if retrieval else "diffusion-only"
    embedder = contrastive_music_embedder(cm)

    def fitted_config():
        summary = contrastive_data_summary(prof, progress=progress)
        return summary, diffusion_config(prof, cm, summary.window, config=config,
                                         retrieval=retrieval)

    def key():
        summary, cfg = fitted_config()
        return cache_key(config=cfg.to_dict(), train=dataclasses.asdict(tcfg),
                         data=summary.fingerprints["train"], contrastive=contrastive_key(cm),
                         src=source_fingerprint(*DIFFUSION_TRAINING_SOURCES))

    def fit():
        t0 = time.perf_counter()
        _, cfg = fitted_config()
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

    return cached_model(kind, name, key, fit, load, progress, recipe=recipe,
                        shipped_name=f"{kind}-{name}" if default else None)


def concat_fusion_config(profile=None):
    """The profile's DiffusionConfig with a plain-concatenation fusion (``FusionConfig.layers =
    0``: the condition tokens are concatenated, no pairwise attention); the ablation of
    ``benchmarks/diffusion.py``, shipped as ``diffusion-concat-<profile>``."""
    base = profiles.resolve(profile).diffusion
    return dataclasses.replace(base, fusion=dataclasses.replace(base.fusion, layers=0))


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
        except (OSError, ValueError, KeyError, TypeError, EOFError,
                zipfile.BadZipFile) as e:                  # DataError is a ValueError
            raise ModelError(f"{folder}: unreadable cached motion graph ({e})") from None


def graph_recipe(prof, config=None, contrastive_recipe_key: str = "") -> dict:
    """What decides the course motion graph, machine-independently: the world, the graph
    settings, the contrastive model's recipe key and the source of ``GRAPH_BUILD_SOURCES`` and of
    the data."""
    return {"settings": {"world": _settings(prof.world), "graph": _settings(config or prof.graph)},
            "sources": source_hashes(*GRAPH_BUILD_SOURCES, *DATA_SOURCES),
            "upstream": {"contrastive": contrastive_recipe_key}}


def course_graph(profile=None, *, contrastive_model=None, config=None,
                 progress: bool | None = None):
    """(graph, database fingerprint): the pruned motion graph of the course world's training
    split (``pipeline.course_world``), clips embedded by the course contrastive model: the
    shipped one when its recipe matches, else built once and cached (building it needs the whole
    synthetic world: seconds on every run otherwise). The cache key covers the world, the graph
    config, the contrastive model and the source of ``graph/`` and of the data."""
    from ..graph.stage1 import Embedder, build_graph

    prof = profiles.resolve(profile)
    cm = contrastive_model if contrastive_model is not None else contrastive(prof)
    default = config is None and _is_named_profile(prof)
    config = config or prof.graph
    cm_recipe = (getattr(cm, "meta", None) or {}).get("recipe_key")
    recipe = graph_recipe(prof, config, cm_recipe) if cm_recipe else None

    def key():
        return cache_key(world=dataclasses.asdict(prof.world), graph=dataclasses.asdict(config),
                         contrastive=contrastive_key(cm),
                         src=source_fingerprint(*GRAPH_BUILD_SOURCES, *DATA_SOURCES))

    def build():
        motions = graph_database(course_world(prof).split("train"))
        graph = build_graph(motions, Embedder.from_contrastive(cm), config=config)
        return _CachedGraph(graph, database_fingerprint(motions)), {"profile": prof.name}

    entry = cached_model("graph", prof.name, key, build, _CachedGraph.load, progress,
                         recipe=recipe, shipped_name=f"graph-{prof.name}" if default else None)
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


# ------------------------------------------------------------------------------------------------
# The shipped set: what `make course-models` makes and the staleness check reads
# ------------------------------------------------------------------------------------------------


def course_models(profile="tiny") -> dict:
    """name -> a call that gets that course model (the models the notebooks, ``mrd demo`` and
    the benchmarks load); ``make course-models`` calls each in an empty cache and ships what it
    trained."""
    prof = profiles.resolve(profile)
    n = prof.name
    return {f"contrastive-{n}": lambda: contrastive(prof),
            f"graph-{n}": lambda: course_graph(prof),
            f"diffusion-{n}": lambda: diffusion(prof),
            f"diffusion-only-{n}": lambda: diffusion(prof, retrieval=False),
            f"diffusion-concat-{n}": lambda: diffusion(prof, config=concat_fusion_config(prof))}


def course_model_recipes(profile="tiny") -> dict:
    """name -> the recipe this code would make each of ``course_models(profile)`` with (no
    model is loaded or trained: the recipes chain through recipe keys, not weights)."""
    prof = profiles.resolve(profile)
    n = prof.name
    cm_key = recipe_key(contrastive_recipe(prof))
    return {f"contrastive-{n}": contrastive_recipe(prof),
            f"graph-{n}": graph_recipe(prof, None, cm_key),
            f"diffusion-{n}": diffusion_recipe(prof, None, None, True, cm_key),
            f"diffusion-only-{n}": diffusion_recipe(prof, None, None, False, cm_key),
            f"diffusion-concat-{n}": diffusion_recipe(prof, concat_fusion_config(prof), None,
                                                      True, cm_key)}


def shipped_problems(profile="tiny", folder: Path | None = None) -> list:
    """One line per problem of the shipped models of ``profile``: a model missing, stale (its
    recipe is not what this code and these settings make, and what changed), or a file that
    does not match the manifest; [] when every shipped model is current and whole."""
    root = Path(folder or SHIPPED_DIR)
    try:
        models = shipped_manifest(root).get("models", {})
    except ModelError as e:
        return [str(e)]
    problems = []
    for name, recipe in course_model_recipes(profile).items():
        entry = models.get(name)
        if entry is None:
            problems.append(f"{name}: not shipped (run `{REMAKE_COMMAND}`)")
            continue
        if entry.get("key") != recipe_key(recipe):
            problems.append(f"{name}: stale, made by other code or settings (changed: "
                            f"{_stale_reason(entry, recipe)}); run `{REMAKE_COMMAND}`")
        try:
            verify_shipped(name, root)
        except ModelError as e:
            problems.append(f"{name}: {e}")
    return problems
