"""Edited, truncated or forged motion graph files (``MotionGraph.load``): every case is one
DataError line naming the file, what was expected and what was found; never a KeyError, a
BadZipFile or an allocation of what a forged header declares. Valid files load as before."""
from __future__ import annotations

import json
import os
import tracemalloc
import zipfile

import numpy as np
import pytest

from mrdlib.errors import DataError, ModelError
from mrdlib.graph import ClipBank, GraphConfig, MotionGraph
from mrdlib.graph import motion_graph as mg
from mrdlib.motion import Motion

SHIPPED = os.path.join(os.path.dirname(mg.__file__), "..", "course", "models", "graph-tiny",
                       "graph")


def wobbly_take(n_frames, seed):
    rng = np.random.default_rng(seed)
    rotations = np.cumsum(rng.normal(scale=0.04, size=(n_frames, 24, 3)), axis=0)
    root = np.cumsum(rng.normal(scale=0.01, size=(n_frames, 3)), axis=0) + [0.0, 0.9, 0.0]
    return Motion(rotations, root, 30)


@pytest.fixture(scope="module")
def graph():
    bank = ClipBank.from_motions([wobbly_take(80, s) for s in range(3)], clip_len=10, stride=2)
    bank = bank.with_embeddings(np.random.default_rng(0).normal(size=(len(bank), 8)))
    return MotionGraph.build(bank, GraphConfig(min_joints=12, pos_floor=0.12,
                                               vel_floor=1.2)).prune()


@pytest.fixture(scope="module")
def saved_base(graph, tmp_path_factory):
    base = str(tmp_path_factory.mktemp("graph") / "g")
    graph.save(base)
    return base


@pytest.fixture
def base(saved_base, tmp_path):
    """A fresh copy of the saved graph (``base``.npz and .json) to edit."""
    out = str(tmp_path / "g")
    for ext in (".npz", ".json"):
        with open(saved_base + ext, "rb") as f, open(out + ext, "wb") as g:
            g.write(f.read())
    return out


def arrays(base):
    with np.load(base + ".npz", allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def edit_npz(base, **changes):
    """Rewrite ``base``.npz with arrays replaced (None removes one)."""
    a = arrays(base)
    for key, value in changes.items():
        if value is None:
            del a[key]
        else:
            a[key] = value
    np.savez_compressed(base + ".npz", **a)


def edit_json(base, edit):
    meta = json.loads(open(base + ".json").read())
    edit(meta)
    open(base + ".json", "w").write(json.dumps(meta))


def load_error(base) -> str:
    with pytest.raises(DataError) as e:
        MotionGraph.load(base)
    assert type(e.value) is DataError and "\n" not in str(e.value)
    return str(e.value)


# ---- valid files load exactly as before --------------------------------------------------------

@pytest.mark.parametrize("which", ["saved", "shipped"])
def test_valid_graphs_load_the_arrays_numpy_reads(saved_base, which):
    base = saved_base if which == "saved" else SHIPPED
    a = arrays(base)
    g = MotionGraph.load(base)
    b = g.bank
    loaded = {"take_rotations": np.concatenate([t.rotations for t in b.takes]),
              "take_root": np.concatenate([t.root for t in b.takes]),
              "take_lengths": np.array([len(t) for t in b.takes]), "take": b.take,
              "start": b.start, "stop": b.stop, "head_pos": b.head_pos, "head_vel": b.head_vel,
              "tail_pos": b.tail_pos, "tail_vel": b.tail_vel, "emb": b.emb, "nodes": g.nodes,
              "src": g.edges.src, "dst": g.edges.dst, "cost": g.edges.cost,
              "natural": g.edges.natural}
    assert set(loaded) == set(a)
    for key, value in loaded.items():
        assert value.dtype == a[key].dtype and value.tobytes() == a[key].tobytes(), key


# ---- the .json ---------------------------------------------------------------------------------

def _pop(key):
    return lambda m: m.pop(key)


def _put(key, value):
    def edit(m):
        d = m
        for k in key[:-1]:
            d = d[k]
        d[key[-1]] = value
    return edit


@pytest.mark.parametrize("edit, expected", [
    (_pop("names"), "names: expected a list of take names (strings), found None (NoneType)"),
    (_put(("names",), ["a"]), "names: expected one name per take of the npz (3), found 1"),
    (_put(("names",), [1, 2, 3]), "names: expected a list of take names (strings), found "
                                  "[1, 2, 3] (list)"),
    (_pop("fps"), "fps: expected a positive, finite frame rate, found None (NoneType)"),
    (_put(("fps",), float("nan")), "fps: expected a positive, finite frame rate, found nan "
                                   "(float)"),
    (_put(("fps",), 10**400), "fps: expected a positive, finite frame rate, found "
                              "1" + "0" * 56 + "... (int)"),
    (_pop("segmentation"), "segmentation: expected one of ('fixed', 'beats'), found None "
                           "(NoneType)"),
    (_put(("clip_len",), "10"), "clip_len: expected an integer >= 0 (frames), found '10' (str)"),
    (_pop("config"), "config: expected an object of GraphConfig fields, found None (NoneType)"),
    (_put(("config", "n_mean"), "4"), "config.n_mean: expected an integer, found '4' (str)"),
    (_put(("config", "pos_floor"), float("nan")), "config.pos_floor: expected a finite number, "
                                                  "found nan (float)"),
    (_put(("config", "bounds"), 1), "config.bounds: expected true or false, found 1 (int)"),
    (_put(("config", "max_successors"), 2.5), "config.max_successors: expected None or an "
                                              "integer, found 2.5 (float)"),
    (_put(("config", "chunkk"), 1), "config.chunkk: expected a field of GraphConfig (n_mean, "
                                    "min_joints, count_rule, threshold_reading, bounds, "
                                    "pos_floor, pos_cap, vel_floor, vel_cap, chunk, "
                                    "max_successors), found an unknown key"),
    (_put(("config", "n_mean"), 99), "config: GraphConfig.n_mean: expected 1..8 frames, found 99"),
    (_put(("stats_before",), {"n_nodes": 3}), "stats_before: expected null or an object of the "
                                              "fields ['degree_hist', 'mean_out_degree', "
                                              "'n_dead_ends', 'n_edges', 'n_natural', 'n_nodes', "
                                              "'n_synthetic'], found {'n_nodes': 3} (dict)"),
    (_put(("stats_before", "n_edges"), -1), "stats_before.n_edges: expected an integer >= 0, "
                                            "found -1 (int)"),
    (_put(("stats_before", "degree_hist"), [1, "2"]), "stats_before.degree_hist: expected a "
                                                      "list of integers >= 0, found [1, '2'] "
                                                      "(list)"),
    (_put(("stats_before", "mean_out_degree"), None), "stats_before.mean_out_degree: expected "
                                                      "a finite number >= 0, found None "
                                                      "(NoneType)"),
], ids=["no-names", "few-names", "int-names", "no-fps", "nan-fps", "huge-fps", "no-segmentation",
        "str-clip-len", "no-config", "str-n-mean", "nan-floor", "int-bounds", "float-cap",
        "unknown-key", "n-mean-range", "stats-keys", "stats-negative", "stats-hist",
        "stats-mean"])
def test_json_fields_are_checked(base, edit, expected):
    edit_json(base, edit)
    assert load_error(base) == f"{base}.json: {expected}"


@pytest.mark.parametrize("text, found", [
    ('{"format": ', "found a corrupted file (JSONDecodeError: Expecting value: line 1 column 12 "
                    "(char 11))"),
    ("[" * 100_000, "found a corrupted file (RecursionError: maximum recursion depth exceeded "
                    "while decoding a JSON array from a unicode string)"),
    ('{"x": ' + "9" * 5000 + "}", "found a corrupted file (ValueError: Exceeds the limit (4300 "
                                  "digits) for integer string conversion: value has 5000 digits; "
                                  "use sys.set_int_max_str_digits() to increase the limit)"),
    (b"\xc3(", "found a corrupted file (UnicodeDecodeError: 'utf-8' codec can't decode byte 0xc3 "
             "in position 0: invalid continuation byte)"),
], ids=["truncated", "deep", "long-int", "not-utf8"])
def test_a_corrupted_json_is_one_line(base, text, found):
    with open(base + ".json", "wb") as f:
        f.write(text if isinstance(text, bytes) else text.encode())
    expected = f"{base}.json: expected the JSON written by MotionGraph.save, {found}"
    assert load_error(base) == expected


def test_json_that_is_not_an_object_or_too_large(base, monkeypatch):
    open(base + ".json", "w").write("[1]")
    assert load_error(base) == (f"{base}.json: expected a JSON object written by "
                                f"MotionGraph.save, found [1] (list)")
    monkeypatch.setattr(mg, "MAX_JSON_BYTES", 2)
    assert load_error(base) == (f"{base}.json: expected a motion graph .json of at most 2 bytes, "
                                f"found 3 bytes")


# ---- the npz: its zip directory and .npy headers, before anything is read -----------------------

def test_a_truncated_npz_is_one_line(base):
    data = open(base + ".npz", "rb").read()
    open(base + ".npz", "wb").write(data[:len(data) // 2])
    assert load_error(base) == (f"{base}.npz: expected the npz (zip of .npy arrays) written by "
                                f"MotionGraph.save, found a corrupted file (BadZipFile: no end "
                                f"of central directory record)")


@pytest.mark.parametrize("where, found", [
    ("data", "zlib.error: Error -3 while decompressing data: invalid distance too far back"),
    ("crc", "BadZipFile: Bad CRC-32 for file 'cost.npy'"),
], ids=["deflate", "crc"])
def test_a_corrupted_member_is_one_line(base, where, found):
    """A byte changed inside the deflated data, or the CRC of the entry changed (local header and
    directory): zlib or the zip's CRC check notices."""
    data = bytearray(open(base + ".npz", "rb").read())
    with zipfile.ZipFile(base + ".npz") as z:
        info = z.getinfo("cost.npy")
    if where == "data":
        data[info.header_offset + 30 + len("cost.npy") + 20] ^= 0xFF
    else:                                      # the CRC-32 fields: local header, directory
        for at in (info.header_offset + 14, _central_entry(data, "cost.npy") + 16):
            data[at] ^= 0xFF
    open(base + ".npz", "wb").write(bytes(data))
    assert load_error(base) == (f"{base}.npz: expected the npz (zip of .npy arrays) written by "
                                f"MotionGraph.save, found a corrupted file ({found})")


def _central_entry(data: bytes, name: str) -> int:
    """Offset of ``name``'s entry in the zip's central directory."""
    i = data.find(b"PK\x01\x02")
    while data[i + 46:i + 46 + len(name)] != name.encode():
        i = data.find(b"PK\x01\x02", i + 1)
    return i


def test_a_cached_graph_with_a_truncated_npz_is_a_model_error(base, tmp_path):
    """The zoo retrains a cache entry on ModelError (a BadZipFile escaped it before)."""
    from mrdlib.course.zoo import _CachedGraph
    folder = tmp_path / "cache"
    folder.mkdir()
    for ext in (".npz", ".json"):
        (folder / ("graph" + ext)).write_bytes(open(base + ext, "rb").read()[:100])
    (folder / "graph.json").write_bytes(open(base + ".json", "rb").read())
    (folder / "database.json").write_text('{"fingerprint": "x"}')
    with pytest.raises(ModelError, match="unreadable cached motion graph .*BadZipFile"):
        _CachedGraph.load(folder)


@pytest.mark.parametrize("changes, expected", [
    ({"cost": None}, "expected the arrays take_rotations, take_root, take_lengths, take, start, "
                     "stop, head_pos, head_vel, tail_pos, tail_vel, nodes, src, dst, cost, "
                     "natural, found cost missing"),
    ({"extra": np.zeros(3)}, "expected only the arrays MotionGraph.save writes (take_rotations, "
                             "take_root, take_lengths, take, start, stop, head_pos, head_vel, "
                             "tail_pos, tail_vel, nodes, src, dst, cost, natural, emb), found an "
                             "entry 'extra.npy'"),
    ({"src": np.zeros(3, dtype=object)}, "src.npy: expected a plain numeric array, found dtype "
                                         "object"),
], ids=["missing", "extra", "object"])
def test_npz_members_are_checked(base, changes, expected):
    edit_npz(base, **changes)
    assert load_error(base) == f"{base}.npz: {expected}"


def _zeros_npz(path, others, name, shape, dtype="<f8"):
    """A valid npz of the arrays ``others`` and a member ``name`` of ``shape`` zeros, streamed
    (never held in memory)."""
    header = {"descr": dtype, "fortran_order": False, "shape": shape}
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        for key, value in others.items():
            if key + ".npy" != name:
                z.writestr(key + ".npy", _npy_bytes(value))
        with z.open(name, "w", force_zip64=True) as f:
            np.lib.format.write_array_header_1_0(f, header)
            chunk = bytes(1 << 20)
            left = int(np.prod(shape)) * np.dtype(dtype).itemsize
            while left:
                f.write(chunk[:min(left, len(chunk))])
                left -= min(left, len(chunk))


def _load_error_with_peak(base):
    """(the one-line error of loading ``base``, the peak traced bytes while loading it)."""
    tracemalloc.start()
    try:
        msg = load_error(base)
        return msg, tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def test_a_compression_bomb_is_refused_before_it_is_unpacked(base):
    """160 MiB of zeros deflate to 160 kB: refused by the sizes the zip declares (budget 64 MiB +
    32 x the file), with nothing unpacked (the other arrays are read in none of it)."""
    rows = 160 * 2**20 // (72 * 8)
    _zeros_npz(base + ".npz", arrays(base), "take_rotations.npy", (rows, 24, 3))
    size = os.path.getsize(base + ".npz")
    assert size < 1 << 20
    with zipfile.ZipFile(base + ".npz") as z:
        declared = sum(i.file_size for i in z.infolist())
    msg, peak = _load_error_with_peak(base)
    assert msg == (f"{base}.npz: expected arrays of at most {mg.npz_budget(size)} bytes unpacked "
                   f"(64 MiB + 32 x the file's {size} bytes), found entries declaring {declared} "
                   f"bytes")
    assert peak < 4 << 20


def test_a_header_that_declares_more_than_its_entry_holds_allocates_nothing(base):
    """A .npy header saying (10**9, 24, 3) float64 (576 GB) in a small entry: numpy would
    allocate the whole array before reading."""
    a = arrays(base)
    header = {"descr": "<f8", "fortran_order": False, "shape": (10**9, 24, 3)}
    with zipfile.ZipFile(base + ".npz", "w", zipfile.ZIP_DEFLATED) as z:
        for key, value in a.items():
            with z.open(key + ".npy", "w") as f:
                if key == "take_rotations":
                    np.lib.format.write_array_header_1_0(f, header)
                    f.write(value.tobytes())
                else:
                    np.lib.format.write_array(f, value)
    msg, peak = _load_error_with_peak(base)
    n = len(a["take_rotations"]) * 72 * 8
    assert msg == (f"{base}.npz: take_rotations.npy: expected its .npy header (shape "
                   f"(1000000000, 24, 3), float64: 576000000000 bytes) to match the entry's {n} "
                   f"bytes of data, found a forged or corrupted header")
    assert peak < 4 << 20


def test_a_zip_of_many_entries_or_another_compression_is_refused(base):
    with zipfile.ZipFile(base + ".npz", "w") as z:
        for i in range(mg.MAX_NPZ_MEMBERS + 1):
            z.writestr(f"a{i}.npy", b"")
    directory = sum(46 + len(f"a{i}.npy") for i in range(65))      # 46-byte entry + name
    assert load_error(base) == (f"{base}.npz: expected a zip of at most 64 arrays, found a "
                                f"directory of 65 entries ({directory} bytes)")


def test_a_member_compressed_otherwise_is_refused(saved_base, base):
    a = arrays(saved_base)
    with zipfile.ZipFile(base + ".npz", "w", zipfile.ZIP_DEFLATED) as z:
        for key, value in a.items():
            kind = zipfile.ZIP_BZIP2 if key == "cost" else zipfile.ZIP_DEFLATED
            info = zipfile.ZipInfo(key + ".npy")
            info.compress_type = kind
            z.writestr(info, _npy_bytes(value))
    assert load_error(base) == (f"{base}.npz: cost.npy: expected a stored or deflated entry (as "
                                f"numpy writes), found compression method 12")


def _npy_bytes(value) -> bytes:
    import io
    buf = io.BytesIO()
    np.lib.format.write_array(buf, value)
    return buf.getvalue()


# ---- the arrays: dtypes, shapes, lengths, ranges, order, finiteness ------------------------------

@pytest.mark.parametrize("make, expected", [
    (lambda a: {"src": a["src"].astype(float)}, "src: expected an integer array, found dtype "
                                                "float64"),
    (lambda a: {"natural": a["natural"].astype(np.int8)}, "natural: expected a bool array, "
                                                          "found dtype int8"),
    (lambda a: {"take_rotations": a["take_rotations"].astype(np.int64)},
     "take_rotations: expected a float array, found dtype int64"),
    (lambda a: {"cost": np.where(np.arange(len(a["cost"])) == 3, np.nan, a["cost"])},
     "cost: expected finite values, found 1 NaN/inf entries"),
    (lambda a: {"dst": np.r_[a["dst"][:-1], len(a["nodes"])]},
     "dst: expected node positions in [0, {n_nodes}), found values from 0 to {n_nodes}"),
    (lambda a: {"src": np.r_[-1, a["src"][1:]]},
     "src: expected node positions in [0, {n_nodes}), found values from -1 to {last}"),
    (lambda a: {"cost": a["cost"][:-1]}, "cost: expected shape ({n_edges},) (one per edge, as "
                                         "src), found shape ({n_edges_1},)"),
    (lambda a: {"nodes": np.r_[a["nodes"][:-1], len(a["take"])]},
     "nodes: expected clip indices in [0, {n_clips}), found values from 0 to {n_clips}"),
    (lambda a: {"take_root": a["take_root"][:-1]},
     "take_root: expected shape ({frames}, 3) (one root per frame of take_rotations), found "
     "shape ({frames_1}, 3)"),
    (lambda a: {"take_rotations": a["take_rotations"].reshape(-1, 72)},
     "take_rotations: expected shape (?, 24, 3) (frames x 24 joints x axis-angle), found shape "
     "({frames}, 72)"),
    (lambda a: {"take_lengths": a["take_lengths"] + 1},
     "take_lengths: expected frame counts summing to the {frames} frames of take_rotations, "
     "found a sum of {frames_3}"),
    (lambda a: {"take_lengths": np.r_[a["take_lengths"][:-1], -5, a["take_lengths"][-1] + 5]},
     "take_lengths: expected frame counts in [0, {frames_1_}), found values from -5 to {last_len}"),
    (lambda a: {"take": np.r_[a["take"][:-1], 3]},
     "take: expected take indices in [0, 3), found values from 0 to 3"),
    (lambda a: {"stop": np.r_[a["stop"][:-1], a["take_lengths"][-1] + 1]},
     "start, stop: expected 0 <= start < stop <= the frames of the clip's take, found a clip "
     "outside its take"),
    (lambda a: {"start": a["stop"]},
     "start, stop: expected 0 <= start < stop <= the frames of the clip's take, found a clip "
     "outside its take"),
    (lambda a: {"head_vel": a["head_vel"][:, :23]},
     "head_vel: expected shape ({n_clips}, 24, 3) (clips x joints x 3), found shape "
     "({n_clips}, 23, 3)"),
    (lambda a: {"tail_vel": a["tail_vel"][:, :4]},
     "tail_vel: expected shape ({n_clips}, 8, 24, 3) (clips x tail frames x joints x 3), found "
     "shape ({n_clips}, 4, 24, 3)"),
    (lambda a: {"emb": a["emb"][:-1]},
     "emb: expected shape ({n_clips}, ?) (one embedding per clip), found shape ({n_clips_1}, 8)"),
    (lambda a: {"src": a["src"][::-1].copy(), "dst": a["dst"][::-1].copy()},
     "src, dst: expected edges sorted by (src, dst), found them out of order"),
    (lambda a: {"take_rotations": np.where(np.arange(len(a["take_rotations"]))[:, None, None]
                                           == 0, 1e200, a["take_rotations"])},
     "take 0 ('take000', frames 0..80): Motion.rotations: expected axis-angle vectors of finite "
     "norm (below about 1e154 rad), found a norm that overflows (largest |entry| 1e+200)"),
], ids=["float-src", "int-natural", "int-rotations", "nan-cost", "dst-outside", "src-negative",
        "short-cost", "nodes-outside", "short-root", "flat-rotations", "lengths-sum",
        "negative-length", "take-outside", "stop-outside", "empty-clip", "joints", "tail",
        "emb-rows", "unsorted", "overflow"])
def test_arrays_are_checked(saved_base, base, make, expected):
    a = arrays(saved_base)
    edit_npz(base, **make(a))
    n_edges, frames = len(a["src"]), len(a["take_rotations"])
    values = {"n_nodes": len(a["nodes"]), "n_edges": n_edges, "n_edges_1": n_edges - 1,
              "n_clips": len(a["take"]), "n_clips_1": len(a["take"]) - 1, "frames": frames,
              "frames_1": frames - 1, "frames_1_": frames + 1, "frames_3": frames + 3,
              "last": a["src"][-1], "last_len": a["take_lengths"][-1] + 5}
    assert load_error(base) == f"{base}.npz: {expected.format(**values)}"
