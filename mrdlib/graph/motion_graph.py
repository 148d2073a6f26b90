"""``MotionGraph``: a clip bank, Algorithm 1's edges, pruning, and saving (npz + json, no pickle).

Nodes of the graph are a subset ``nodes`` of the bank's clips (all of them after ``build``, the
largest strongly connected component after ``prune``); ``edges`` are numbered in node space
(``edges.src[e]`` is a position in ``nodes``). The bank keeps its source takes so a loaded graph
can still stitch motion.

``compare_readings`` builds and prunes one graph per reading of Algorithm 1 (``GraphConfig``'s
``count_rule``, ``threshold_reading`` and ``bounds``) and tabulates what each keeps.
"""
from __future__ import annotations

import itertools
import json
import math
import os
from dataclasses import asdict, dataclass, fields, replace
from typing import Mapping, Sequence

import numpy as np

from ..errors import DataError, MrdError
from ..io_utils import atomic_path, atomic_write_text
from ..motion import Motion
from .bank import ClipBank
from .edges import (
    COUNT_RULES,
    THRESHOLD_READINGS,
    Edges,
    GraphConfig,
    build_edges,
    raw_thresholds,
    thresholds,
)
from .prune import GraphStats, induced_edges, largest_scc

FORMAT = "mrdlib.motion_graph/1"


@dataclass
class MotionGraph:
    """A motion graph over ``bank`` (see module doc). ``parent`` is the graph it was pruned from."""

    bank: ClipBank
    nodes: np.ndarray
    edges: Edges
    config: GraphConfig
    parent: "MotionGraph | None" = None
    stats_before: GraphStats | None = None

    @classmethod
    def build(cls, bank: ClipBank, config: GraphConfig | None = None) -> "MotionGraph":
        """All clips as nodes, edges by Algorithm 1 (``edges.build_edges``)."""
        config = config or GraphConfig()
        return cls(bank, np.arange(len(bank)), build_edges(bank, config), config)

    def prune(self) -> "MotionGraph":
        """The subgraph on the largest strongly connected component (``parent`` = self).
        Raises MrdError when no component holds a cycle (loosen the thresholds)."""
        keep = largest_scc(len(self.nodes), self.edges)
        if not keep.any():
            raise MrdError(f"MotionGraph.prune: no strongly connected component with a cycle among "
                           f"{len(self.nodes)} clips and {len(self.edges)} edges; expected at "
                           "least one; loosen GraphConfig (min_joints lower, floors higher) or add "
                           "takes")
        edges, old = induced_edges(self.edges, keep)
        return MotionGraph(self.bank, self.nodes[old], edges, self.config, parent=self,
                           stats_before=self.stats())

    # ---- views --------------------------------------------------------------------------------
    def __len__(self) -> int:
        return len(self.nodes)

    @property
    def emb(self) -> np.ndarray:
        """(n, E) embeddings of the nodes."""
        if self.bank.emb is None:
            raise MrdError("MotionGraph.emb: the clip bank has no embeddings; build it from "
                           "ClipBank.embed(motion_fn) or with_embeddings(emb)")
        return self.bank.emb[self.nodes]

    def stats(self) -> GraphStats:
        return GraphStats.of(len(self.nodes), self.edges)

    @property
    def kept_fraction(self) -> float:
        """Nodes kept by pruning / nodes before (1.0 for an unpruned graph)."""
        before = self.stats_before.n_nodes if self.stats_before is not None else len(self.nodes)
        return len(self.nodes) / max(before, 1)

    def natural_next(self) -> np.ndarray:
        """(n,) node reached by the natural edge out of each node, or -1."""
        out = np.full(len(self.nodes), -1, np.int64)
        out[self.edges.src[self.edges.natural]] = self.edges.dst[self.edges.natural]
        return out

    def with_embeddings(self, emb) -> "MotionGraph":
        """The same graph with bank embeddings replaced (``emb`` for all bank clips)."""
        return MotionGraph(self.bank.with_embeddings(emb), self.nodes, self.edges, self.config,
                           self.parent, self.stats_before)

    # ---- saving -------------------------------------------------------------------------------
    def save(self, path) -> str:
        """Write ``path`` (.npz arrays) and ``path`` with .json (config, names, stats).
        Returns the npz path. No pickle: arrays only, loaded with ``allow_pickle=False``."""
        path = os.fspath(path)
        base = path[:-4] if path.endswith(".npz") else path
        b = self.bank
        lengths = np.array([len(t) for t in b.takes], np.int64)
        arrays = {
            "take_rotations": np.concatenate([t.rotations for t in b.takes]),
            "take_root": np.concatenate([t.root for t in b.takes]),
            "take_lengths": lengths, "take": b.take, "start": b.start, "stop": b.stop,
            "head_pos": b.head_pos, "head_vel": b.head_vel, "tail_pos": b.tail_pos,
            "tail_vel": b.tail_vel, "nodes": self.nodes, "src": self.edges.src,
            "dst": self.edges.dst, "cost": self.edges.cost, "natural": self.edges.natural,
        }
        if b.emb is not None:
            arrays["emb"] = b.emb
        with atomic_path(base + ".npz") as tmp:
            with open(tmp, "wb") as f:
                np.savez_compressed(f, **arrays)
        meta = {"format": FORMAT, "config": asdict(self.config), "names": list(b.names),
                "fps": float(b.takes[0].fps), "segmentation": b.segmentation,
                "clip_len": b.clip_len, "stats": self.stats().as_dict(),
                "stats_before": None if self.stats_before is None else self.stats_before.as_dict()}
        atomic_write_text(base + ".json", json.dumps(meta, indent=1))
        return base + ".npz"

    @classmethod
    def load(cls, path) -> "MotionGraph":
        """Inverse of ``save`` (``parent`` is not stored; ``stats_before`` is).

        Every file is checked before it is used, so that an edited, truncated or forged pair
        gives one ``DataError`` line naming the file, what was expected and what was found: the
        JSON's fields and types; the npz's zip directory (at most ``MAX_NPZ_MEMBERS`` entries,
        stored or deflated, exactly the arrays ``save`` writes) and every member's declared size
        and ``.npy`` header against a budget (``npz_budget``) *before* any array is read, so a
        small file that would unpack to gigabytes is refused without allocating; then the arrays'
        dtypes, shapes, lengths, index ranges, order and finiteness. Valid files load exactly as
        before (the arrays as numpy reads them)."""
        path = os.fspath(path)
        base = path[:-4] if path.endswith(".npz") else path
        for p in (base + ".npz", base + ".json"):
            if not os.path.exists(p):
                raise DataError(f"{p}: motion graph file not found (expected {base}.npz and .json "
                                "written by MotionGraph.save)")
        meta = _read_meta(base + ".json")
        a = _read_arrays(base + ".npz")
        n_takes = _check_arrays(base + ".npz", a)
        _check_meta(base + ".json", meta, n_takes)
        bounds = np.r_[0, np.cumsum(a["take_lengths"])]
        takes = []
        for i, (s, e, n) in enumerate(zip(bounds[:-1], bounds[1:], meta["names"])):
            try:
                takes.append(Motion(a["take_rotations"][s:e], a["take_root"][s:e], meta["fps"],
                                    {"name": n}))
            except MrdError as err:
                raise DataError(f"{base}.npz: take {i} ({n!r}, frames {s}..{e}): {err}") from None
        bank = ClipBank(takes=takes, take=a["take"], start=a["start"], stop=a["stop"],
                        head_pos=a["head_pos"], head_vel=a["head_vel"], tail_pos=a["tail_pos"],
                        tail_vel=a["tail_vel"], emb=a.get("emb"), segmentation=meta["segmentation"],
                        clip_len=int(meta["clip_len"]), names=tuple(meta["names"]))
        sb = meta.get("stats_before")
        try:
            config = _saved_config(meta["config"])
        except MrdError as err:
            raise DataError(f"{base}.json: config: {err}") from None
        return cls(bank, a["nodes"], Edges(a["src"], a["dst"], a["cost"], a["natural"]),
                   config, None,
                   None if sb is None
                   else GraphStats(**{**sb, "degree_hist": tuple(sb["degree_hist"])}))


# ---- checking saved files ---------------------------------------------------------------------

#: The arrays ``MotionGraph.save`` writes (``emb`` only when the bank has embeddings).
NPZ_ARRAYS = ("take_rotations", "take_root", "take_lengths", "take", "start", "stop", "head_pos",
              "head_vel", "tail_pos", "tail_vel", "nodes", "src", "dst", "cost", "natural")
OPTIONAL_ARRAYS = ("emb",)
#: The most zip entries a graph npz may list (it holds 16): the zip directory is read whole.
MAX_NPZ_MEMBERS = 64
#: The largest zip directory read (bytes): the 16 entries take about 1.5 KiB.
MAX_NPZ_DIRECTORY = 64 << 10
#: The largest graph .json read (bytes): the names of 100 000 takes take about 3 MB.
MAX_JSON_BYTES = 64 << 20
#: Budget of unpacked array bytes: ``NPZ_BUDGET_FLOOR + NPZ_BUDGET_RATIO * file size``. The course
#: graph's arrays unpack to 2.5 times its npz (motion compresses little); a deflate bomb unpacks
#: up to about 1000 times.
NPZ_BUDGET_FLOOR = 64 << 20
NPZ_BUDGET_RATIO = 32
_SEGMENTATIONS = ("fixed", "beats")
_STATS_INTS = ("n_nodes", "n_edges", "n_natural", "n_synthetic", "n_dead_ends")


def npz_budget(file_size: int) -> int:
    """The most bytes the arrays of a graph npz of ``file_size`` bytes may unpack to."""
    return NPZ_BUDGET_FLOOR + NPZ_BUDGET_RATIO * int(file_size)


def _read_meta(path: str) -> dict:
    """The graph .json as a dict with the right format (DataError naming ``path``)."""
    try:
        size = os.path.getsize(path)
        if size <= MAX_JSON_BYTES:
            with open(path, "rb") as f:
                text = f.read()
    except OSError as e:
        raise DataError(f"{path}: could not read the motion graph .json ({e.strerror})") from None
    if size > MAX_JSON_BYTES:
        raise DataError(f"{path}: expected a motion graph .json of at most {MAX_JSON_BYTES} "
                        f"bytes, found {size} bytes")
    try:
        meta = json.loads(text.decode("utf-8"))
    except (ValueError, RecursionError) as e:     # bad UTF-8 or JSON, an int of 5000 digits
        raise DataError(f"{path}: expected the JSON written by MotionGraph.save, found a "
                        f"corrupted file ({_one_line(e)})") from None
    if not isinstance(meta, dict):
        raise DataError(f"{path}: expected a JSON object written by MotionGraph.save, found "
                        f"{_short(meta)}")
    if meta.get("format") != FORMAT:
        raise DataError(f"{path}: expected format {FORMAT!r}, found {_short(meta.get('format'))}")
    return meta


def _one_line(e: BaseException) -> str:
    """``Type: message`` of an exception on one line of at most 200 characters."""
    kind = "zlib.error" if type(e).__name__ == "error" else type(e).__name__
    text = kind + ": " + " ".join(str(e).split())
    return text if len(text) <= 200 else text[:197] + "..."


def _short(value) -> str:
    text = repr(value)
    return (text if len(text) <= 60 else text[:57] + "...") + f" ({type(value).__name__})"


def _is_int(x) -> bool:
    return isinstance(x, int) and not isinstance(x, bool)


def _is_real(x) -> bool:
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        return False
    try:
        return math.isfinite(x)
    except OverflowError:                          # an int beyond float range
        return False


def _check_meta(path: str, meta: dict, n_takes: int) -> None:
    """Fields and types of the graph .json (its takes: ``n_takes`` in the npz)."""
    def bad(key, expected, value):
        return DataError(f"{path}: {key}: expected {expected}, found {_short(value)}")

    names = meta.get("names")
    if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
        raise bad("names", "a list of take names (strings)", names)
    if len(names) != n_takes:
        raise DataError(f"{path}: names: expected one name per take of the npz ({n_takes}), "
                        f"found {len(names)}")
    fps = meta.get("fps")
    if not _is_real(fps) or fps <= 0:
        raise bad("fps", "a positive, finite frame rate", fps)
    if meta.get("segmentation") not in _SEGMENTATIONS:
        raise bad("segmentation", f"one of {_SEGMENTATIONS}", meta.get("segmentation"))
    if not _is_int(meta.get("clip_len")) or meta["clip_len"] < 0:
        raise bad("clip_len", "an integer >= 0 (frames)", meta.get("clip_len"))
    config = meta.get("config")
    if not isinstance(config, dict):
        raise bad("config", "an object of GraphConfig fields", config)
    defaults = {f.name: f.default for f in fields(GraphConfig)}
    for key, value in config.items():
        if key not in defaults:
            raise DataError(f"{path}: config.{key}: expected a field of GraphConfig "
                            f"({', '.join(defaults)}), found an unknown key")
        d = defaults[key]
        ok = (value is None or _is_int(value) if key == "max_successors"
              else isinstance(value, bool) if isinstance(d, bool)
              else isinstance(value, str) if isinstance(d, str)
              else _is_int(value) if isinstance(d, int)
              else _is_real(value))
        if not ok:
            kind = ("None or an integer" if key == "max_successors" else "true or false"
                    if isinstance(d, bool) else "a string" if isinstance(d, str)
                    else "an integer" if isinstance(d, int) else "a finite number")
            raise bad(f"config.{key}", kind, value)
    sb = meta.get("stats_before")
    if sb is not None:
        want = {f.name for f in fields(GraphStats)}
        if not isinstance(sb, dict) or set(sb) != want:
            raise bad("stats_before", f"null or an object of the fields {sorted(want)}", sb)
        for key in _STATS_INTS:
            if not _is_int(sb[key]) or sb[key] < 0:
                raise bad(f"stats_before.{key}", "an integer >= 0", sb[key])
        hist = sb["degree_hist"]
        if not isinstance(hist, list) or not all(_is_int(h) and h >= 0 for h in hist):
            raise bad("stats_before.degree_hist", "a list of integers >= 0", hist)
        if not _is_real(sb["mean_out_degree"]) or sb["mean_out_degree"] < 0:
            raise bad("stats_before.mean_out_degree", "a finite number >= 0",
                      sb["mean_out_degree"])


def _read_arrays(path: str) -> dict:
    """The arrays of a graph npz, each member's zip entry and .npy header checked against the
    budget before it is read (DataError naming ``path``)."""
    import zipfile
    import zlib

    fmt = np.lib.format
    try:
        size = os.path.getsize(path)
        budget, declared = npz_budget(size), 0
        with open(path, "rb") as f:
            end = zipfile._EndRecData(f)             # the end record: how big the directory is
            if end is None:
                raise zipfile.BadZipFile("no end of central directory record")
            if (end[zipfile._ECD_ENTRIES_TOTAL] > MAX_NPZ_MEMBERS
                    or end[zipfile._ECD_SIZE] > MAX_NPZ_DIRECTORY):
                raise DataError(f"{path}: expected a zip of at most {MAX_NPZ_MEMBERS} arrays, "
                                f"found a directory of {end[zipfile._ECD_ENTRIES_TOTAL]} entries "
                                f"({end[zipfile._ECD_SIZE]} bytes)")
        out = {}
        with zipfile.ZipFile(path) as z:
            infos = z.infolist()
            names = [i.filename for i in infos]
            allowed = {k + ".npy" for k in NPZ_ARRAYS + OPTIONAL_ARRAYS}
            for name in names:
                if name not in allowed or names.count(name) > 1:
                    raise DataError(f"{path}: expected only the arrays MotionGraph.save writes "
                                    f"({', '.join(NPZ_ARRAYS)}, emb), found "
                                    f"{'a second' if name in allowed else 'an entry'} {name!r}")
            missing = [k for k in NPZ_ARRAYS if k + ".npy" not in names]
            if missing:
                raise DataError(f"{path}: expected the arrays {', '.join(NPZ_ARRAYS)}, found "
                                f"{', '.join(missing)} missing")
            for info in infos:
                if info.compress_type not in (zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED):
                    raise DataError(f"{path}: {info.filename}: expected a stored or deflated "
                                    f"entry (as numpy writes), found compression method "
                                    f"{info.compress_type}")
                declared += info.file_size
            if declared > budget:
                raise DataError(f"{path}: expected arrays of at most {budget} bytes unpacked "
                                f"({NPZ_BUDGET_FLOOR >> 20} MiB + {NPZ_BUDGET_RATIO} x the "
                                f"file's {size} bytes), found entries declaring {declared} bytes")
            for info in infos:
                key = info.filename[:-4]
                with z.open(info) as f:
                    version = fmt.read_magic(f)
                    if version not in ((1, 0), (2, 0)):
                        raise DataError(f"{path}: {info.filename}: expected .npy version 1.0 or "
                                        f"2.0, found {version}")
                    read_header = (fmt.read_array_header_1_0 if version == (1, 0)
                                   else fmt.read_array_header_2_0)
                    shape, fortran, dtype = read_header(f)
                    offset = f.tell()
                if dtype.hasobject or dtype.fields is not None or dtype.subdtype is not None:
                    raise DataError(f"{path}: {info.filename}: expected a plain numeric array, "
                                    f"found dtype {dtype}")
                nbytes = int(np.prod(shape, dtype=object)) * dtype.itemsize
                if offset + nbytes != info.file_size:
                    raise DataError(f"{path}: {info.filename}: expected its .npy header (shape "
                                    f"{shape}, {dtype}: {nbytes} bytes) to match the entry's "
                                    f"{info.file_size - offset} bytes of data, found a forged or "
                                    f"corrupted header")
                with z.open(info) as f:
                    out[key] = fmt.read_array(f, allow_pickle=False)
        return out
    except MrdError:
        raise
    except OSError as e:
        raise DataError(f"{path}: could not read the motion graph npz "
                        f"({e.strerror or e})") from None
    except (zipfile.BadZipFile, zlib.error, EOFError, ValueError, NotImplementedError,
            RuntimeError) as e:
        raise DataError(f"{path}: expected the npz (zip of .npy arrays) written by "
                        f"MotionGraph.save, found a corrupted file ({_one_line(e)})") from None


def _check_arrays(path: str, a: dict) -> int:
    """Dtypes, shapes, lengths, index ranges, edge order and finiteness of a graph's arrays
    (DataError naming ``path``); returns the number of takes."""
    def bad(key, expected, found):
        return DataError(f"{path}: {key}: expected {expected}, found {found}")

    def kind(key, kinds, what):
        x = a[key]
        if x.dtype.kind not in kinds:
            raise bad(key, what, f"dtype {x.dtype}")
        if x.dtype.kind == "f" and not np.isfinite(x).all():
            raise bad(key, "finite values", f"{int((~np.isfinite(x)).sum())} NaN/inf entries")
        return x

    def shape(key, want, what):
        x = a[key]
        if len(x.shape) != len(want) or any(w is not None and s != w
                                            for s, w in zip(x.shape, want)):
            shown = "(" + ", ".join("?" if w is None else str(w) for w in want) + (
                ",)" if len(want) == 1 else ")")
            raise bad(key, f"shape {shown} ({what})", f"shape {x.shape}")
        return x

    def in_range(key, lo, hi, what):
        x = a[key]
        if x.size and (x.min() < lo or x.max() >= hi):
            raise bad(key, f"{what} in [{lo}, {hi})", f"values from {x.min()} to {x.max()}")

    for key in ("take_rotations", "take_root", "head_pos", "head_vel", "tail_pos", "tail_vel",
                "cost") + (("emb",) if "emb" in a else ()):
        kind(key, "f", "a float array")
    for key in ("take_lengths", "take", "start", "stop", "nodes", "src", "dst"):
        kind(key, "iu", "an integer array")
    kind("natural", "b", "a bool array")
    frames = len(shape("take_rotations", (None, 24, 3), "frames x 24 joints x axis-angle"))
    shape("take_root", (frames, 3), "one root per frame of take_rotations")
    lengths = shape("take_lengths", (None,), "frames per take")
    n_takes = len(lengths)
    in_range("take_lengths", 0, frames + 1, "frame counts")
    if int(lengths.sum()) != frames:
        raise bad("take_lengths", f"frame counts summing to the {frames} frames of "
                  "take_rotations", f"a sum of {int(lengths.sum())}")
    n = len(shape("take", (None,), "the take of each clip"))
    for key in ("start", "stop"):
        shape(key, (n,), "one per clip")
    in_range("take", 0, n_takes, "take indices")
    if n:
        length = lengths[a["take"]]
        if not ((a["start"] >= 0) & (a["start"] < a["stop"]) & (a["stop"] <= length)).all():
            raise bad("start, stop", "0 <= start < stop <= the frames of the clip's take",
                      "a clip outside its take")
    shape("head_pos", (n, 24, 3), "clips x joints x 3")
    shape("head_vel", (n, 24, 3), "clips x joints x 3")
    k = a["tail_pos"].shape[1] if a["tail_pos"].ndim == 4 else None
    shape("tail_pos", (n, k, 24, 3), "clips x tail frames x joints x 3")
    shape("tail_vel", (n, k, 24, 3), "clips x tail frames x joints x 3")
    if "emb" in a:
        shape("emb", (n, None), "one embedding per clip")
    n_nodes = len(shape("nodes", (None,), "clip indices"))
    in_range("nodes", 0, n, "clip indices")
    n_edges = len(shape("src", (None,), "edge sources"))
    for key in ("dst", "cost", "natural"):
        shape(key, (n_edges,), "one per edge, as src")
    in_range("src", 0, n_nodes, "node positions")
    in_range("dst", 0, n_nodes, "node positions")
    src, dst = a["src"], a["dst"]
    if not ((src[1:] > src[:-1]) | ((src[1:] == src[:-1]) & (dst[1:] >= dst[:-1]))).all():
        raise bad("src, dst", "edges sorted by (src, dst)", "them out of order")
    return n_takes


#: What a graph saved before ``GraphConfig`` had its reading options was built with.
_BEFORE_READINGS = {"count_rule": "joint", "threshold_reading": "last_frame", "bounds": True}


def _saved_config(d: dict) -> GraphConfig:
    """The GraphConfig of a saved graph; a file without the reading options was built with one
    joint count, the last-frame reading and the bounds on, and says so after loading."""
    return GraphConfig(**{**_BEFORE_READINGS, **d})


# ---- comparing the readings of Algorithm 1 ---------------------------------------------------

def reading_name(config: GraphConfig) -> str:
    """Short label of a config's reading, e.g. ``"separate/last_frame/no bounds"``."""
    return (f"{config.count_rule}/{config.threshold_reading}/"
            f"{'bounds' if config.bounds else 'no bounds'}")


def reading_configs(base: GraphConfig | None = None) -> dict:
    """The eight readings (count rule x threshold reading x bounds on/off) of ``base`` (default
    ``GraphConfig()``), every other field kept; keyed by ``reading_name``, printed one first."""
    base = base or GraphConfig()
    out = {}
    for bounds, reading, rule in itertools.product((False, True), THRESHOLD_READINGS,
                                                   COUNT_RULES):
        cfg = replace(base, count_rule=rule, threshold_reading=reading, bounds=bounds)
        out[reading_name(cfg)] = cfg
    return out


def _as_bank(bank_or_motions, clip_len: int) -> ClipBank:
    if isinstance(bank_or_motions, ClipBank):
        return bank_or_motions
    motions = list(bank_or_motions)
    if not motions or not all(isinstance(m, Motion) for m in motions):
        raise DataError("compare_readings: expected a ClipBank or a non-empty sequence of "
                        f"Motion, found {type(bank_or_motions).__name__}")
    return ClipBank.from_motions(motions, clip_len=clip_len)


def compare_readings(bank_or_motions, configs: Mapping | Sequence | None = None, *,
                     clip_len: int = 30) -> list:
    """One row per config: how much of the clip bank each reading of Algorithm 1 keeps.

    ``bank_or_motions``: a ClipBank, or Motions (cut into ``clip_len``-frame clips).
    ``configs``: a mapping name -> GraphConfig, a sequence of GraphConfig (named by
    ``reading_name``), or None for ``reading_configs()`` (all eight readings of the default).

    Each row is a dict: ``name``, ``count_rule``, ``threshold_reading``, ``bounds``,
    ``min_joints``, ``n_clips``, ``n_edges`` (natural + synthetic, before pruning),
    ``n_synthetic``, ``n_kept`` and ``kept_fraction`` (clips in the largest strongly connected
    component; 0 when no component holds a cycle), ``floored`` / ``capped`` (fraction of the
    2 x clips x 24 thresholds T_p, T_v that a floor / cap replaced; 0 without bounds) and
    ``below_floor`` (the fraction a floor would replace: computed value below it, whether or
    not the config applies the bounds)."""
    bank = _as_bank(bank_or_motions, clip_len)
    if configs is None:
        configs = reading_configs()
    items = (list(configs.items()) if isinstance(configs, Mapping)
             else [(reading_name(c), c) for c in configs])
    rows = []
    for name, cfg in items:
        if not isinstance(cfg, GraphConfig):
            raise DataError(f"compare_readings: config {name!r}: expected a GraphConfig, found "
                            f"{type(cfg).__name__}")
        edges = build_edges(bank, cfg)
        keep = largest_scc(len(bank), edges)
        raw_p, raw_v = raw_thresholds(bank, cfg)
        t_p, t_v = thresholds(bank, cfg)
        below = np.r_[(raw_p < cfg.pos_floor).ravel(), (raw_v < cfg.vel_floor).ravel()]
        above = np.r_[(raw_p > cfg.pos_cap).ravel(), (raw_v > cfg.vel_cap).ravel()]
        changed = np.r_[(t_p != raw_p).ravel(), (t_v != raw_v).ravel()]
        rows.append({"name": name, "count_rule": cfg.count_rule,
                     "threshold_reading": cfg.threshold_reading, "bounds": bool(cfg.bounds),
                     "min_joints": cfg.min_joints, "n_clips": len(bank), "n_edges": len(edges),
                     "n_synthetic": int((~edges.natural).sum()), "n_kept": int(keep.sum()),
                     "kept_fraction": float(keep.mean()),
                     "floored": float(np.mean(changed & below)),
                     "capped": float(np.mean(changed & above)),
                     "below_floor": float(below.mean())})
    return rows


def format_readings(rows: Sequence[Mapping]) -> str:
    """``compare_readings``' rows as a fixed-width text table (rounded, for notebooks/docs)."""
    head = f"{'reading':<36} {'T':>3} {'edges':>8} {'synthetic':>9} {'kept':>6} " \
           f"{'floored':>7} {'capped':>6}"
    lines = [head]
    for r in rows:
        lines.append(f"{r['name']:<36} {r['min_joints']:>3} {r['n_edges']:>8} "
                     f"{r['n_synthetic']:>9} {r['kept_fraction']:>6.3f} {r['floored']:>7.3f} "
                     f"{r['capped']:>6.3f}")
    return "\n".join(lines)
