"""Hostile and malformed input files: pickles built opcode by opcode, bad motion files, bad audio.

Anything that could crash or exhaust the interpreter when a defence regresses (object fields in
a dtype, huge declared arrays, huge ranges) runs in a subprocess with a memory limit and a
timeout, so a regression fails its test instead of killing pytest.
"""
from __future__ import annotations

import collections
import os
import pickle
import pickletools
import re
import struct
import subprocess
import sys
import textwrap
import time
import warnings

import numpy as np
import pytest
import soundfile as sf

from mrdlib import audio as A
from mrdlib import export
from mrdlib import motion as motion_module
from mrdlib.data import aistpp, finedance, safe_pickle
from mrdlib.errors import AudioError, DataError, TruncatedAudioWarning, UnsafePickleError
from mrdlib.motion import Motion

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
STUB_MOTIONS = os.path.join(ROOT, "data_stubs", "aistpp", "motions")
CORE = "numpy._core.multiarray"


# ------------------------------------------------------------------ pickles, opcode by opcode

def s(text: str) -> bytes:
    """BINUNICODE."""
    b = text.encode()
    return b"X" + struct.pack("<I", len(b)) + b


def i(n: int) -> bytes:
    """An int: BININT1 when small, else LONG1."""
    if 0 <= n < 256:
        return b"K" + bytes([n])
    nb = (n.bit_length() + 8) // 8
    return b"\x8a" + bytes([nb]) + n.to_bytes(nb, "little", signed=True)


def by(data: bytes) -> bytes:
    """BINBYTES."""
    return b"B" + struct.pack("<I", len(data)) + data


def glob(module: str, name: str) -> bytes:
    return b"c" + module.encode() + b"\n" + name.encode() + b"\n"


def tup(*items: bytes) -> bytes:
    return b"(" + b"".join(items) + b"t"


def call(fn: bytes, *args: bytes) -> bytes:
    return fn + tup(*args) + b"R"


def build(obj: bytes, state: bytes) -> bytes:
    return obj + state + b"b"


def pk(body: bytes) -> bytes:
    return b"\x80\x02" + body + b"."


N, TRUE, FALSE, MINUS_1 = b"N", b"\x88", b"\x89", b"J\xff\xff\xff\xff"


def dtype(spec: str, state: bytes | None = None) -> bytes:
    d = call(glob("numpy", "dtype"), s(spec), FALSE, TRUE)
    return build(d, state) if state is not None else d


def plain_dtype(spec: str, order: str = "<") -> bytes:
    """A dtype as numpy pickles it: dtype(spec, False, True) + BUILD (3, order, None x3, ...)."""
    return dtype(spec, tup(i(3), s(order), N, N, N, MINUS_1, MINUS_1, i(0)))


def dtype_with_field(spec: str, field: bytes, size: int = 8, flags: int = 0) -> bytes:
    """dtype(spec) whose BUILD state adds a field 'x' of dtype ``field``, declaring ``flags``."""
    fields = b"}" + s("x") + tup(field, i(0)) + b"s"
    return dtype(spec, tup(i(3), s("|"), N, tup(s("x")), fields, i(size), i(1), i(flags)))


def object_field_dtype() -> bytes:
    """The crash of the issue: a V8 dtype given an object field while declaring flags 0."""
    obj = dtype("O8", tup(i(3), s("|"), N, N, N, MINUS_1, MINUS_1, i(63)))
    return dtype_with_field("V8", obj)


def reconstruct(shape=(0,), typecode: bytes = b"C\x01b") -> bytes:
    return call(glob(CORE, "_reconstruct"), glob("numpy", "ndarray"), tup(*map(i, shape)),
                typecode)


def array_via_build(shape, dt: bytes, data: bytes) -> bytes:
    return build(reconstruct(), tup(i(1), tup(*map(i, shape)), dt, FALSE, by(data)))


def array_via_frombuffer(shape, dt: bytes, data: bytes) -> bytes:
    return call(glob("numpy._core.numeric", "_frombuffer"), by(data), dt, tup(*map(i, shape)),
                s("C"))


def run_isolated(data: bytes, *, touch: bool = True, mem_gib: float = 1.5,
                 timeout: float = 60.0) -> subprocess.CompletedProcess:
    """``safe_pickle.loads(data, 'hostile.pkl')`` in a fresh interpreter limited to ``mem_gib``
    of address space; on success it prints LOADED and touches every element (repr, sum)."""
    code = textwrap.dedent(f"""
        import resource, sys
        from mrdlib.data import safe_pickle
        from mrdlib.errors import MrdError
        limit = int({mem_gib} * 2**30)
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
        try:
            x = safe_pickle.loads({data!r}, "hostile.pkl")
        except MrdError as e:
            print(type(e).__name__ + ": " + str(e))
            sys.exit(0)
        print("LOADED", type(x).__name__, flush=True)
        if {touch!r}:
            print(repr(x)[:200], flush=True)
            import numpy as np
            print(np.asarray(x).ravel()[:1].tolist(), flush=True)
    """)
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", PYTHONPATH=ROOT)
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=timeout, env=env, cwd=ROOT)


# ------------------------------------------------------------------ attack 1: object fields

@pytest.mark.parametrize("make", [
    lambda dt: array_via_build((1,), dt, b"A" * 8),
    lambda dt: array_via_frombuffer((1,), dt, b"A" * 8),
    lambda dt: call(glob(CORE, "scalar"), dt, by(b"A" * 8)),
], ids=["_reconstruct+BUILD", "_frombuffer", "scalar"])
def test_object_field_dtype_is_refused_without_crashing(make):
    data = pk(make(object_field_dtype()))
    out = run_isolated(data)
    assert out.returncode == 0, f"interpreter died (rc {out.returncode}): {out.stderr[-500:]}"
    assert "LOADED" not in out.stdout
    assert out.stdout.startswith("UnsafePickleError: hostile.pkl: refused to load: ")
    assert "numpy.dtype('O8')" in out.stdout or "numpy.dtype('V8')" in out.stdout


def test_dtype_outside_the_numeric_whitelist_is_refused():
    for spec in ("V8", "O8", "U3", "S4", "M8[s]"):
        with pytest.raises(UnsafePickleError) as e:
            safe_pickle.loads(pk(array_via_frombuffer((1,), plain_dtype(spec), b"A" * 8)), "w.pkl")
        assert str(e.value).startswith(f"w.pkl: refused to load: numpy.dtype({spec!r}): expected "
                                       f"a numeric dtype")


@pytest.mark.parametrize("state", [
    dtype_with_field("f8", plain_dtype("i8")),                         # fields on a float
    dtype("f8", tup(i(3), s("<"), N, N, N, MINUS_1, MINUS_1, i(63))),  # refcount/object flags
    dtype("f8", tup(i(3), s("<"), tup(plain_dtype("f8"), tup(i(2))), N, N, i(16), i(8), i(0))),
    dtype("f8", tup(i(3), s("?"), N, N, N, MINUS_1, MINUS_1, i(0))),   # not a byte order
], ids=["fields", "flags", "subarray", "byte-order"])
def test_dtype_state_of_a_build_is_checked(state):
    with pytest.raises(UnsafePickleError) as e:
        safe_pickle.loads(pk(array_via_frombuffer((1,), state, b"A" * 8)), "st.pkl")
    msg = str(e.value)
    assert msg.startswith("st.pkl: refused to load: a dtype state ")
    assert "on numpy.dtype('f8'); expected (3, byte order, None, None, None, -1, -1, 0)" in msg


def test_plain_dtype_state_keeps_its_byte_order():
    big = safe_pickle.loads(pk(array_via_frombuffer((2,), plain_dtype("u2", ">"), b"\x00\x01" * 2)))
    assert big.dtype == np.dtype(">u2") and big.tolist() == [1, 1]


# ------------------------------------------------------------------ attack 2: huge ranges

@pytest.mark.parametrize("name", ["set", "frozenset", "range", "slice", "complex"])
def test_builtins_that_expand_or_are_not_needed_are_refused(name):
    data = pk(call(glob("builtins", "set"), call(glob("builtins", "range"), i(10**10))))
    if name != "set":
        data = pk(call(glob("builtins", name), i(10**10)))
    out = run_isolated(data, timeout=30)
    assert out.returncode == 0, out.stderr[-500:]
    assert out.stdout.startswith(f"UnsafePickleError: hostile.pkl: refused to load: the pickle "
                                 f"asks for builtins.{name}")


def test_set_of_range_pickle_is_67_bytes_or_less_and_refused_fast():
    data = pk(call(glob("builtins", "set"), call(glob("builtins", "range"), i(10**10))))
    assert len(data) <= 67
    start = time.perf_counter()
    with pytest.raises(UnsafePickleError, match="builtins.set"):
        safe_pickle.loads(data, "r.pkl")
    assert time.perf_counter() - start < 1.0


# ------------------------------------------------------------------ attack 3: huge arrays

HUGE = (10**7, 72)                 # 5.4 GiB of float64


@pytest.mark.parametrize("body, expected", [
    (reconstruct(HUGE, plain_dtype("f8")),
     "_reconstruct(numpy.ndarray, (10000000, 72), numpy.dtype('f8')); expected "
     "_reconstruct(numpy.ndarray, (0,), b'b')"),
    (array_via_build(HUGE, plain_dtype("f8"), b"A" * 8),
     "ndarray state: an array of shape (10000000, 72) and dtype float64 needs 5760000000 bytes "
     "of data, the pickle holds 8"),
    (array_via_frombuffer(HUGE, plain_dtype("f8"), b"A" * 8),
     "_frombuffer: an array of shape (10000000, 72) and dtype float64 needs 5760000000 bytes "
     "of data, the pickle holds 8"),
    (call(glob("numpy", "ndarray"), tup(*map(i, HUGE))), "a call of numpy.ndarray"),
], ids=["_reconstruct-shape", "BUILD", "_frombuffer", "ndarray()"])
def test_declared_array_size_is_checked_before_allocating(body, expected):
    data = pk(body)
    assert len(data) < 260
    out = run_isolated(data, mem_gib=1.0)
    assert out.returncode == 0, out.stderr[-500:]
    assert out.stdout.startswith("UnsafePickleError: hostile.pkl: refused to load: " + expected)


def test_array_data_must_match_its_shape_exactly():
    with pytest.raises(UnsafePickleError, match=r"needs 16 bytes of data, the pickle holds 24"):
        safe_pickle.loads(pk(array_via_build((2,), plain_dtype("f8"), b"\0" * 24)))
    with pytest.raises(UnsafePickleError, match=r"expected a shape .* found \(-1,\)"):
        safe_pickle.loads(pk(array_via_frombuffer((-1,), plain_dtype("f8"), b"")))


def test_huge_memo_index_allocates_nothing():
    # LONG_BINPUT 2**31 - 1: the C unpickler sizes its memo array by the index (16 GiB).
    out = run_isolated(b"\x80\x04N" + b"r\xff\xff\xff\x7f" + b".", touch=False, mem_gib=1.0)
    assert out.returncode == 0 and out.stdout.startswith("LOADED NoneType"), out.stdout


# ------------------------------------------------------------------ memory amplification

POSES = np.arange(14000 * 72, dtype=np.float64).reshape(14000, 72)   # 8,064,000 bytes


def budget_message(path: str, size: int, found: int) -> str:
    return (f"{path}: expected a pickle that builds at most {4 * size + 2**20} bytes (4 x its "
            f"{size} bytes + 1048576, each reference to a shared value counted), found {found} "
            f"bytes or more")


def load_isolated(loader: str, path: str, mem_gib: float = 1.0) -> str:
    """``loader(path)`` (``aistpp.load_motion``, ``safe_pickle.load``) in a fresh interpreter
    limited to ``mem_gib`` of address space; returns its stdout: the MrdError or LOADED."""
    code = textwrap.dedent(f"""
        import resource
        resource.setrlimit(resource.RLIMIT_AS, ({int(mem_gib * 2**30)}, {int(mem_gib * 2**30)}))
        from mrdlib.data import aistpp, safe_pickle
        from mrdlib.errors import MrdError
        try:
            {loader}({path!r})
            print("LOADED")
        except MrdError as e:
            print(type(e).__name__ + ": " + str(e))
    """)
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", PYTHONPATH=ROOT)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=60, env=env, cwd=ROOT)
    assert out.returncode == 0, out.stderr[-500:]
    return out.stdout


def test_a_memoised_array_referenced_300_times_is_refused(tmp_path):
    # One array and 299 BINGETs of it: an 8.4 MB file that np.asarray would stack into 2.4 GB.
    path = str(tmp_path / "amp.pkl")
    data = pickle.dumps({"smpl_poses": [POSES] * 300, "smpl_trans": np.zeros((14000, 3))},
                        protocol=4)
    gets = [arg for op, arg, _ in pickletools.genops(data) if op.name == "BINGET"]
    assert len(data) < 8_500_000 and max(gets.count(k) for k in set(gets)) == 299
    with open(path, "wb") as f:
        f.write(data)
    built = POSES.nbytes + 14000 * 3 * 8               # the two arrays, built once
    limit = 4 * len(data) + 2**20
    uses = (limit - built) // POSES.nbytes + 1         # the reference that goes over
    assert uses == 4
    assert load_isolated("aistpp.load_motion", path) == "DataError: " + budget_message(
        path, len(data), built + uses * POSES.nbytes) + "\n"


def test_one_memoised_bytes_as_the_data_of_300_arrays_is_refused(tmp_path):
    raw = POSES.tobytes()
    fb = glob("numpy._core.numeric", "_frombuffer")
    dt = plain_dtype("f8") + b"q\x01"
    first = fb + tup(by(raw) + b"q\x00", dt, tup(i(14000), i(72)), s("C")) + b"R"
    again = fb + tup(b"h\x00", b"h\x01", tup(i(14000), i(72)), s("C")) + b"R"
    data = pk(b"](" + first + again * 299 + b"e")
    assert len(data) < 8_100_000
    path = str(tmp_path / "bytes.pkl")
    with open(path, "wb") as f:
        f.write(data)
    arrays = (4 * len(data) + 2**20) // len(raw) + 1   # the array that goes over
    assert arrays == 5
    assert load_isolated("safe_pickle.load", path) == "DataError: " + budget_message(
        path, len(data), arrays * len(raw)) + "\n"


@pytest.mark.parametrize("shape, built, uses", [
    ("array", 8000, 4), ("list", 8000, 4), ("str", 0, 5), ("bytes", 0, 5)])
def test_shared_values_are_within_the_budget_of_four_times_the_file(monkeypatch, shape, built,
                                                                     uses):
    """With no slack, the bytes built stay within 4 x the file's size: an 8000-byte array (or a
    list holding one) built once loads at 4 uses, not 5; a string or bytes, the file's own
    bytes at its first use, loads at 5, not 6."""
    monkeypatch.setattr(safe_pickle, "BUDGET_SLACK", 0)
    value = {"array": np.ones(1000), "list": [np.ones(1000)], "str": "x" * 8000,
             "bytes": b"x" * 8000}[shape]
    ok, over = (pickle.dumps([value] * n, protocol=4) for n in (uses, uses + 1))
    assert len(safe_pickle.loads(ok)) == uses
    with pytest.raises(DataError) as e:
        safe_pickle.loads(over, "over.pkl")
    size = len(over)
    assert str(e.value) == (f"over.pkl: expected a pickle that builds at most {4 * size} bytes "
                            f"(4 x its {size} bytes + 0, each reference to a shared value "
                            f"counted), found {built + uses * 8000} bytes or more")


def test_big_endian_arrays_count_their_byte_swapped_copy(monkeypatch):
    monkeypatch.setattr(safe_pickle, "BUDGET_SLACK", 0)
    big = pickle.dumps(np.arange(1000, dtype=">f8"), protocol=2)     # BUILD path: swapped
    assert safe_pickle.loads(big).dtype == np.dtype("f8")
    monkeypatch.setattr(safe_pickle, "MAX_AMPLIFICATION", 1)
    with pytest.raises(DataError, match=r"found 16000 bytes or more$"):
        safe_pickle.loads(big)


# ------------------------------------------------------------------ bounded structure

def test_nesting_is_bounded():
    data = b"\x80\x02" + b"]" * 40 + b"a" * 39 + b"."
    with pytest.raises(UnsafePickleError, match="n.pkl: refused to load: containers nested "
                                                "deeper than 32"):
        safe_pickle.loads(data, "n.pkl")
    assert len(safe_pickle.loads(b"\x80\x02" + b"]" * 30 + b"a" * 29 + b".")) == 1


def test_shared_references_count_at_each_use():
    # L0 = [1]; L(k+1) = [Lk] * 8 via the memo: 8**8 = 16.7 M leaves from a 200-byte pickle.
    body = b"]K\x01a" + b"q\x00"
    for level in range(1, 9):
        body += b"](" + b"h" + bytes([level - 1]) + b"2" * 7 + b"e" + b"q" + bytes([level])
    data = b"\x80\x02" + body + b"."
    assert len(data) < 200
    with pytest.raises(UnsafePickleError, match="more than 1000000 values"):
        safe_pickle.loads(data, "fan.pkl")


def test_a_list_containing_itself_is_refused():
    data = b"\x80\x02]q\x00h\x00a."            # x = []; x.append(x)
    with pytest.raises(UnsafePickleError, match="a container that contains itself"):
        safe_pickle.loads(data)


def test_colliding_big_int_keys_are_refused():
    # Every k * modulus hashes to 0: inserting n of them costs n**2 / 2 probes (hash flooding).
    modulus = sys.hash_info.modulus
    data = b"\x80\x02}" + b"".join(i(k * modulus) + N + b"s" for k in range(1, 20_001)) + b"."
    start = time.perf_counter()
    with pytest.raises(UnsafePickleError, match="flood.pkl: refused to load: a dict key of 64 "
                                                "bits"):
        safe_pickle.loads(data, "flood.pkl")
    assert time.perf_counter() - start < 5.0


def test_dict_entries_are_bounded():
    data = b"\x80\x02}(" + b"".join(i(k) + N for k in range(10_001)) + b"u."
    with pytest.raises(UnsafePickleError, match="refused to load: more than 10000 dict entries"):
        safe_pickle.loads(data)
    assert len(safe_pickle.loads(b"\x80\x02}(" + b"".join(i(k) + N for k in range(10_000))
                                 + b"u.")) == 10_000


def test_single_setitems_count_towards_the_dict_entry_bound():
    # 10,001 SETITEM opcodes of one entry each, into one dict and into 10,001 dicts.
    def one_dict(n):
        return b"\x80\x02}" + b"".join(i(k) + N + b"s" for k in range(n)) + b"."

    many = b"\x80\x02(" + (b"}" + i(0) + N + b"s") * 10_001 + b"l."
    for data in (one_dict(10_001), many):
        with pytest.raises(UnsafePickleError) as e:
            safe_pickle.loads(data, "keys.pkl")
        assert str(e.value) == ("keys.pkl: refused to load: more than 10000 dict entries; "
                                "expected only numeric numpy arrays and plain containers "
                                "(nothing was executed)")
    assert len(safe_pickle.loads(one_dict(10_000))) == 10_000


def nested_list(depth: int, inner: bytes = b"") -> bytes:
    """``depth`` lists, each holding the next; ``inner`` (if any) goes into the innermost."""
    return b"]" * depth + inner + (b"a" if inner else b"") + b"a" * (depth - 1)


def test_a_shared_value_is_nested_where_it_is_used_again():
    # A 20-deep list, memoised, then fetched (BINGET) inside another 20-deep list: 40 deep.
    shared = nested_list(20) + b"q\x00"
    data = b"\x80\x02(" + shared + nested_list(20, b"h\x00") + b"l."
    with pytest.raises(UnsafePickleError) as e:
        safe_pickle.loads(data, "deep.pkl")
    assert str(e.value) == ("deep.pkl: refused to load: containers nested deeper than 32; "
                            "expected only numeric numpy arrays and plain containers (nothing "
                            "was executed)")
    ok = b"\x80\x02(" + shared + nested_list(10, b"h\x00") + b"l."   # 1 + 10 + 20 = 31 deep
    first, second = safe_pickle.loads(ok)
    assert second[0][0][0][0][0][0][0][0][0][0] is first


@pytest.mark.parametrize("key, found", [(tup(i(1)), "tuple"), (b"]", "list")])
def test_dict_keys_must_be_scalars(key, found):
    with pytest.raises(UnsafePickleError, match=f"a dict key of type {found}"):
        safe_pickle.loads(b"\x80\x02}" + key + N + b"s.")


@pytest.mark.parametrize("payload, opcode", [
    (pickle.dumps({1, 2}, protocol=4), "EMPTY_SET"),
    (pickle.dumps(frozenset({1}), protocol=4), "FROZENSET"),
    (b"\x80\x02(cos\nsystem\nS'true'\no.", "OBJ"),
    (b"(S'true'\nios\nsystem\n.", "INST"),
    (b"\x80\x02\x82\x01.", "EXT1"),
    (b"\x80\x02P0\n.", "PERSID"),
    (b"\x80\x04\x95\x06\x00\x00\x00\x00\x00\x00\x00\x8c\x01a)\x81.", "NEWOBJ"),
])
def test_opcodes_that_build_objects_are_refused_before_loading(payload, opcode):
    with pytest.raises(UnsafePickleError, match=f"o.pkl: refused to load: opcode {opcode} at "):
        safe_pickle.loads(payload, "o.pkl")


def test_build_and_reduce_only_on_stand_ins():
    with pytest.raises(UnsafePickleError, match="a BUILD on dict"):
        safe_pickle.loads(b"\x80\x02}}b.")
    with pytest.raises(UnsafePickleError, match="a call of numpy.ndarray"):
        safe_pickle.loads(pk(call(glob("numpy", "ndarray"), tup(i(2)))))


def test_opcode_and_file_size_limits(monkeypatch, tmp_path):
    monkeypatch.setattr(safe_pickle, "MAX_OPCODES", 100)
    with pytest.raises(UnsafePickleError, match="more than 100 opcodes"):
        safe_pickle.loads(b"\x80\x02" + b"N0" * 60 + b"N.")
    monkeypatch.setattr(safe_pickle, "MAX_FILE_BYTES", 1000)
    big = tmp_path / "big.pkl"
    big.write_bytes(pickle.dumps(np.zeros(200), protocol=4))
    with pytest.raises(DataError, match=r"big.pkl: expected a pickle of at most 1000 bytes, "
                                        r"found 1\d\d\d bytes"):
        safe_pickle.load(big)


def test_directory_given_as_pickle(tmp_path):
    with pytest.raises(DataError, match="expected a pickle file, found a directory"):
        safe_pickle.load(tmp_path)


# ------------------------------------------------------------------ what must still load

@pytest.mark.parametrize("protocol", range(0, pickle.HIGHEST_PROTOCOL + 1))
def test_numeric_pickles_load_as_plain_pickle_does(protocol):
    values = [np.arange(6, dtype="f4").reshape(2, 3), np.asfortranarray(np.ones((2, 3))),
              np.ones((4, 6))[::2, ::3], np.arange(5, dtype=">u2"), np.zeros((0, 72)),
              np.array(True), np.array([1 + 2j]), np.float32(1.5), np.int64(7), np.dtype(">i4"),
              np.ones((3, 4, 5)).transpose(2, 0, 1),
              {"a": [1, 2.5, "x", b"y", None, True, (1, 2)], 3: np.int8(-1)},
              collections.OrderedDict(a=1, b=np.zeros(3))]
    for value in values:
        data = pickle.dumps(value, protocol=protocol)
        ours, ref = safe_pickle.loads(data), pickle.loads(data)
        assert type(ours) is type(ref)
        if isinstance(ref, np.ndarray):
            assert ours.dtype == ref.dtype and ours.shape == ref.shape
            assert ours.flags.writeable
            np.testing.assert_array_equal(ours, ref)
        else:
            assert repr(ours) == repr(ref)


def test_stub_and_real_aistpp_files_still_load(real_paths):
    stubs = sorted(os.path.join(STUB_MOTIONS, f) for f in os.listdir(STUB_MOTIONS))
    assert stubs and real_paths
    for path in stubs + real_paths:
        mine, ref = safe_pickle.load(path), pickle.load(open(path, "rb"))
        assert sorted(mine) == sorted(ref)
        for key in ref:
            np.testing.assert_array_equal(mine[key], ref[key])
        assert aistpp.load_motion(path).n_frames == len(ref["smpl_poses"])


# ------------------------------------------------------------------ motion loaders' content

def _pkl(tmp_path, content, name="gBR_sBM_cAll_d01_mBR0_ch01.pkl"):
    path = tmp_path / name
    path.write_bytes(pickle.dumps(content, protocol=4))
    return path


GOOD_TRANS = np.zeros((2, 3))


@pytest.mark.parametrize("content, expected", [
    ("a string", "expected a dict of arrays, found str"),
    ({1: "x", "smpl_trans": GOOD_TRANS},
     "expected key 'smpl_poses' in the AIST++ motion dict, found keys ['smpl_trans', 1]"),
    ({"smpl_poses": [[0.0] * 72, [0.0] * 71], "smpl_trans": GOOD_TRANS},
     "smpl_poses: expected a numeric array, found a ragged list (rows of different lengths)"),
    ({"smpl_poses": {"a": 1}, "smpl_trans": GOOD_TRANS},
     "smpl_poses: expected a numeric array, found {'a': 1} (dict)"),
    ({"smpl_poses": [["0.5"] * 72] * 2, "smpl_trans": GOOD_TRANS},
     "smpl_poses: expected real numbers (int or float), found dtype <U3"),
    ({"smpl_poses": np.zeros((2, 72), complex), "smpl_trans": GOOD_TRANS},
     "smpl_poses: expected real numbers (int or float), found dtype complex128 (its imaginary "
     "part would be lost)"),
    ({"smpl_poses": np.zeros((2, 72)), "smpl_trans": np.ones((2, 3), np.complex64)},
     "smpl_trans: expected real numbers (int or float), found dtype complex64"),
    ({"smpl_poses": np.zeros((2, 72)), "smpl_trans": [[1e308] * 3] * 2, "smpl_scaling": [0.5]},
     "smpl_trans / smpl_scaling (the root in metres): expected finite values, found 6 NaN/inf"),
    ({"smpl_poses": np.zeros((2, 72)), "smpl_trans": GOOD_TRANS, "smpl_scaling": "big"},
     "smpl_scaling: expected a numeric array, found 'big' (str)"),
], ids=["str", "mixed-keys", "ragged", "dict", "strings", "complex", "complex-trans",
        "bad-translation", "str-scaling"])
def test_aistpp_content_errors_name_file_expected_and_found(tmp_path, content, expected):
    path = _pkl(tmp_path, content)
    with pytest.raises(DataError) as e:
        aistpp.load_motion(path)
    assert str(e.value).startswith(f"{path}: {expected}")


@pytest.mark.parametrize("content, expected", [
    ({1: "x", "smpl_trans": GOOD_TRANS},
     "expected key 'smpl_poses' in an EDGE pickle, found keys ['smpl_trans', 1]"),
    ([1, 2], "expected a dict of arrays (an EDGE pickle), found list"),
    ({"smpl_poses": np.zeros((2, 72), complex), "smpl_trans": GOOD_TRANS},
     "smpl_poses: expected real numbers (int or float), found dtype complex128"),
    ({"smpl_poses": np.zeros((2, 72)), "smpl_trans": np.zeros((3, 3))},
     "smpl_trans: expected shape (2, 3), found (3, 3)"),
    ({"smpl_poses": np.zeros((2, 72)), "smpl_trans": np.full((2, 3), np.inf)},
     "smpl_trans: expected finite values, found 6 NaN/inf"),
], ids=["mixed-keys", "list", "complex", "trans-shape", "trans-inf"])
def test_edge_pickle_content_errors(tmp_path, content, expected):
    path = _pkl(tmp_path, content, "dance.pkl")
    with pytest.raises(DataError) as e:
        export.read_edge_pickle(path)
    assert str(e.value).startswith(f"{path}: {expected}")


def _npy(tmp_path, array, name="001.npy", allow_pickle=False):
    path = tmp_path / name
    np.save(path, array, allow_pickle=allow_pickle)
    return path


@pytest.mark.parametrize("make, expected", [
    (lambda: np.full((2, 315), "1.0"),
     "expected a (T, 315) array of real numbers, found dtype <U3"),
    (lambda: np.zeros((2, 315), complex),
     "expected a (T, 315) array of real numbers, found dtype complex128 (its imaginary part "
     "would be lost)"),
    (lambda: np.zeros((2, 315), bool),
     "expected a (T, 315) array of real numbers, found dtype bool"),
    (lambda: np.array([[{}] * 315] * 2, dtype=object),
     "expected a (T, 315) array of real numbers, found dtype object"),
    (lambda: np.zeros(315), "expected shape (T, 315), found (315,)"),
], ids=["strings", "complex", "bool", "object", "1-d"])
def test_finedance_content_errors(tmp_path, make, expected):
    path = _npy(tmp_path, make(), allow_pickle=True)
    with pytest.raises(DataError) as e:
        finedance.load_motion(path)
    assert str(e.value) == f"{path}: {expected}"


def test_finedance_truncated_and_foreign_files(tmp_path):
    path = _npy(tmp_path, np.zeros((100, 315), np.float32))
    data = path.read_bytes()
    header = len(data) - 100 * 315 * 4
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(DataError) as e:
        finedance.load_motion(path)
    assert str(e.value) == (f"{path}: expected 126000 bytes of data for shape (100, 315) "
                            f"float32, found {len(data) // 2 - header} (a truncated file)")
    npz = tmp_path / "z.npy"
    np.savez(tmp_path / "z", a=np.zeros((2, 315)))
    os.replace(tmp_path / "z.npz", npz)
    pkl = tmp_path / "p.npy"
    pkl.write_bytes(pickle.dumps(np.zeros((2, 315))))
    for bad in (npz, pkl):
        with pytest.raises(DataError) as e:
            finedance.load_motion(bad)
        assert str(e.value).startswith(f"{bad}: expected a numeric .npy array, found unreadable")
    folder = tmp_path / "dir.npy"
    folder.mkdir()
    with pytest.raises(DataError) as e:
        finedance.load_motion(folder)
    assert str(e.value) == f"{folder}: expected a FineDance motion file, found a directory"


def test_finedance_loads_with_allow_pickle_false(tmp_path, monkeypatch):
    calls = []
    real_load = np.load

    def spy(*args, **kwargs):
        calls.append(kwargs)
        return real_load(*args, **kwargs)

    monkeypatch.setattr(finedance.np, "load", spy)
    finedance.load_motion(_npy(tmp_path, np.zeros((2, 315), np.float32)))
    assert calls and all(c.get("allow_pickle") is False for c in calls)


AA_OVERFLOW = ("expected axis-angle vectors of finite norm (below about 1e154 rad), found a norm "
               "that overflows (largest |entry| 1e+200)")


@pytest.mark.parametrize("kind", ["aistpp", "edge", "finedance"])
def test_a_rotation_that_overflows_names_the_file(tmp_path, kind):
    poses = np.zeros((2, 72))
    poses[1, 7] = 1e200                     # finite, but its squared norm is inf
    if kind == "finedance":
        array = np.zeros((2, 315))
        array[1, 3 + 6 * 5] = 1e300
        path, load = _npy(tmp_path, array), finedance.load_motion
        expected = (f"{path}: the 6D rotations (columns 3-314): rotation_6d_to_matrix: d6: "
                    f"expected two 3-vectors of finite norm, found norms from 0 to inf (largest "
                    f"|entry| 1e+300)")
    else:
        content = {"smpl_poses": poses, "smpl_trans": GOOD_TRANS}
        path = _pkl(tmp_path, {**content, "full_pose": 0} if kind == "edge" else content)
        load = export.read_edge_pickle if kind == "edge" else aistpp.load_motion
        expected = f"{path}: smpl_poses: {AA_OVERFLOW}"
    with pytest.raises(DataError) as e:
        load(path)
    assert str(e.value) == expected


def test_a_motion_refuses_rotations_that_overflow():
    rotations = np.zeros((2, 24, 3))
    rotations[1, 2, 0] = -1e200
    with pytest.raises(DataError) as e:
        Motion(rotations, np.zeros((2, 3)), 30)
    assert str(e.value) == f"Motion.rotations: {AA_OVERFLOW}"
    rotations[1, 2, 0] = 1e150                      # squared: 1e300, still finite
    assert Motion(rotations, np.zeros((2, 3)), 30).rotations[1, 2, 0] == 1e150


@pytest.mark.parametrize("frames, fps, rate, found", [
    (2, 1e-308, 30, "30 fps, giving inf frames"),
    (100, 30, 1e7, "10000000.0 fps, giving 3.333e+07 frames"),
    (1, 1e-300, 1e300, "1e+300 fps, giving inf frames"),
])
def test_resample_refuses_rates_that_make_too_many_frames(frames, fps, rate, found):
    m = Motion(np.zeros((frames, 24, 3)), np.zeros((frames, 3)), fps)
    with pytest.raises(DataError) as e:
        m.resample(rate)
    assert str(e.value) == (f"Motion.resample fps: expected a frame rate giving at most 1000000 "
                            f"frames ({frames} frames at {fps:g} fps), found {found}")


def test_resample_makes_up_to_its_frame_limit(monkeypatch):
    monkeypatch.setattr(motion_module, "MAX_RESAMPLE_FRAMES", 20)
    m = Motion(np.zeros((10, 24, 3)), np.zeros((10, 3)), 30)
    assert len(m.resample(60)) == 20
    with pytest.raises(DataError, match=r"giving at most 20 frames .* found 63 fps, giving 21 "):
        m.resample(63)


def _special_files(tmp_path, ext):
    """Names ending in ``ext`` for things that are not regular files, with what is there."""
    fifo = tmp_path / f"fifo{ext}"
    os.mkfifo(fifo)
    (tmp_path / f"zero{ext}").symlink_to("/dev/zero")
    (tmp_path / f"random{ext}").symlink_to("/dev/urandom")
    (tmp_path / f"loop{ext}").symlink_to(tmp_path / f"loop{ext}")
    (tmp_path / f"dir{ext}").mkdir()
    return [(fifo, "a FIFO (named pipe)"), (tmp_path / f"zero{ext}", "a character device"),
            (tmp_path / f"random{ext}", "a character device"),
            (tmp_path / f"loop{ext}", "a symlink loop"), (tmp_path / f"dir{ext}", "a directory"),
            (tmp_path / f"none{ext}", "nothing (file not found)")]


@pytest.mark.timeout(60)
@pytest.mark.parametrize("load, ext, what", [
    (aistpp.load_motion, ".pkl", "a pickle file"),
    (export.read_edge_pickle, ".pkl", "a pickle file"),
    (safe_pickle.load, ".pkl", "a pickle file"),
    (finedance.load_motion, ".npy", "a FineDance motion file"),
], ids=["aistpp", "edge", "pickle", "finedance"])
def test_only_regular_files_are_read_as_motion(tmp_path, load, ext, what):
    for path, found in _special_files(tmp_path, ext):
        with pytest.raises(DataError) as e:
            load(path)
        assert str(e.value) == f"{path}: expected {what}, found {found}"


def test_a_motion_file_named_like_an_option_is_a_file(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    _pkl(tmp_path, {"smpl_poses": np.zeros((2, 72)), "smpl_trans": GOOD_TRANS}, "-m.pkl")
    _npy(tmp_path, np.zeros((2, 315)), "-m.npy")
    assert len(aistpp.load_motion("-m.pkl")) == 2
    assert aistpp.load_motion("-m.pkl").meta["source"] == "-m.pkl"
    assert len(finedance.load_motion("-m.npy")) == 2
    assert sorted(safe_pickle.load("-m.pkl")) == ["smpl_poses", "smpl_trans"]


# ------------------------------------------------------------------ audio

SR = 22050


def _tone(seconds=3.0, sr=SR, amp=0.5):
    t = np.arange(int(seconds * sr)) / sr
    return (amp * np.sin(2 * np.pi * 440 * t)).astype(np.float32)


def _wav(path, y=None, sr=SR, subtype="PCM_16"):
    sf.write(path, _tone() if y is None else y, sr, subtype=subtype)
    return path


def _no_decoding(monkeypatch):
    """Make any decode fail the test: header checks must refuse before decoding."""
    def refuse(*args, **kwargs):
        raise AssertionError("decoded a file whose header should have been refused")
    monkeypatch.setattr(sf, "read", refuse)
    monkeypatch.setattr(A, "_decode_with_ffmpeg", refuse)


def test_implausible_sample_rate_refused_before_decoding(tmp_path, monkeypatch):
    data = bytearray(_wav(tmp_path / "src.wav").read_bytes()[:6000])
    data[24:32] = struct.pack("<II", 1, 2)           # 1 Hz, 2 bytes per second
    path = tmp_path / "one_hz.wav"
    path.write_bytes(bytes(data))
    _no_decoding(monkeypatch)
    with pytest.raises(AudioError) as e:
        A.load_audio(path, SR)
    assert str(e.value) == (f"{path}: expected a sample rate between 1000 and 384000 Hz in the "
                            f"file's header, found 1 Hz")
    fast = tmp_path / "fast.wav"
    _wav(fast, _tone(0.1, 400_000), 400_000)
    with pytest.raises(AudioError, match="fast.wav: expected a sample rate .* found 400000 Hz"):
        A.load_audio(fast, SR)


def test_implausible_sample_rate_refused_on_the_ffmpeg_path(tmp_path, monkeypatch):
    data = bytearray(_wav(tmp_path / "src.wav").read_bytes()[:6000])
    data[24:32] = struct.pack("<II", 1, 2)
    path = tmp_path / "one_hz.wav"
    path.write_bytes(bytes(data))

    def unreadable(*args, **kwargs):
        raise RuntimeError("pretend libsndfile cannot read it")
    monkeypatch.setattr(sf, "info", unreadable)
    monkeypatch.setattr(A, "_decode_with_ffmpeg", lambda *a, **k: pytest.fail("decoded"))
    with pytest.raises(AudioError, match=r"one_hz.wav: expected a sample rate .* found 1 Hz"):
        A.load_audio(path, SR)


def test_implausible_declared_length_refused_before_decoding(tmp_path, monkeypatch):
    data = bytearray(_wav(tmp_path / "src.wav").read_bytes()[:6000])
    assert data[36:40] == b"data"
    data[40:44] = struct.pack("<I", 2 * 3600 * SR * 2)     # 2 hours of 16-bit mono
    path = tmp_path / "long.wav"
    path.write_bytes(bytes(data))
    _no_decoding(monkeypatch)
    with pytest.raises(AudioError) as e:
        A.load_audio(path, SR)
    assert str(e.value) == f"{path}: expected at most 1800 s of audio, found a header declaring " \
                           f"7200.0 s"


def test_huge_amplitude_is_an_audio_error_naming_the_file(tmp_path):
    path = _wav(tmp_path / "loud.wav", np.full(SR, 1e20, np.float32) * np.sign(_tone(1.0)),
                subtype="FLOAT")
    for load in (lambda: A.load_audio(path, SR), lambda: A.music_features(path, SR)):
        with pytest.raises(AudioError) as e:
            load()
        assert str(e.value) == (f"{path}: expected samples in [-1, 1] (float PCM), found peak "
                                f"amplitude 1e+20, above 1e+06: not audio")
    with pytest.raises(AudioError, match="audio array: expected samples in"):
        A.music_features(np.full(SR, 1e20, np.float32), SR)


def test_nan_samples_in_a_file_name_the_file(tmp_path):
    y = _tone(2.0)
    y[:100] = np.nan
    path = _wav(tmp_path / "nan.wav", y, subtype="FLOAT")
    for load in (lambda: A.load_audio(path, 16000), lambda: A.music_features(path, 44100)):
        with pytest.raises(AudioError) as e:
            load()
        assert str(e.value) == f"{path}: expected finite samples, found 100 NaN/inf of {y.size}"


def test_directory_as_music_says_directory(tmp_path):
    with pytest.raises(AudioError) as e:
        A.load_audio(tmp_path, SR)
    assert str(e.value) == f"{tmp_path}: expected an audio file, found a directory"


def _mp3(tmp_path, seconds=3.0, sr=44100):
    import imageio_ffmpeg
    wav, mp3 = _wav(tmp_path / "for_mp3.wav", _tone(seconds, sr), sr), tmp_path / "song.mp3"
    subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-v", "error", "-y", "-i", str(wav),
                    "-codec:a", "libmp3lame", "-b:a", "128k", str(mp3)], check=True)
    return mp3


def _cut_in_half(path, name):
    data = path.read_bytes()
    out = path.parent / name
    out.write_bytes(data[: len(data) // 2])
    return out


def _load_catching(path, sr=SR):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        y = A.load_audio(path, sr)
    return y, [w for w in caught if issubclass(w.category, TruncatedAudioWarning)]


def _force_ffmpeg(monkeypatch):
    def unreadable(*args, **kwargs):
        raise RuntimeError("pretend libsndfile cannot read it")
    monkeypatch.setattr(sf, "info", unreadable)


@pytest.mark.parametrize("kind", ["wav", "flac", "mp3", "mp3-ffmpeg"])
def test_truncated_audio_warns_with_the_readable_part(tmp_path, monkeypatch, kind):
    if kind == "wav":
        full = _wav(tmp_path / "song.wav")
    elif kind == "flac":
        full = tmp_path / "song.flac"
        sf.write(full, _tone(), SR, format="FLAC")
    else:
        full = _mp3(tmp_path)
    if kind == "mp3-ffmpeg":
        _force_ffmpeg(monkeypatch)
    rate = sf.info(full).samplerate if kind != "mp3-ffmpeg" else 44100   # no resampling
    y_full, warned = _load_catching(full, rate)
    assert not warned and abs(y_full.size / rate - 3.0) < 0.05
    half = _cut_in_half(full, "half." + full.suffix[1:])
    y, warned = _load_catching(half, rate)
    assert len(warned) == 1
    readable = y.size / rate
    assert 1.0 < readable < 2.0
    assert str(warned[0].message) == (
        f"{half}: truncated audio: the header declares 3.000 s, only {readable:.3f} s could be "
        f"read; using the readable {readable:.3f} s")


def test_no_warning_when_ffmpeg_rounds_the_duration_up(tmp_path, monkeypatch):
    # ffmpeg prints durations in centiseconds: 22215 frames (1.00748 s) are "00:00:01.01".
    path = _wav(tmp_path / "intact.wav", _tone(22215 / SR))
    assert A._ffmpeg_probe(str(path)) == (SR, 1.01)
    _force_ffmpeg(monkeypatch)
    y, warned = _load_catching(path)
    assert y.size == 22215 and not warned


@pytest.mark.parametrize("dtype", [np.complex64, np.complex128])
def test_complex_audio_arrays_are_refused_not_truncated_to_their_real_part(dtype):
    from mrdlib import audio
    from mrdlib.errors import AudioError
    from mrdlib.music import Music
    y = (np.sin(np.linspace(0, 200, 22050)) * (1 + 1j)).astype(dtype)
    with pytest.raises(AudioError, match=f"found dtype {np.dtype(dtype).name}"):
        audio.load_audio(y, 22050)
    with pytest.raises(AudioError, match="expected a numeric array of samples"):
        Music.load(y, sr=22050)


# ---- extreme finite values: a root beyond the body's range ------------------------------------

@pytest.mark.parametrize("trans", [9e299, 1e200, -2e5])
def test_a_root_far_from_the_origin_is_refused_naming_the_file(tmp_path, trans):
    """Finite but absurd translations passed the finite checks, then overflowed in float32 (a
    blank image, exit 0)."""
    import pickle

    from mrdlib.data import aistpp
    poses = np.zeros((4, 72))
    root = np.zeros((4, 3))
    root[2, 0] = trans
    path = tmp_path / "far.pkl"
    with open(path, "wb") as f:
        pickle.dump({"smpl_poses": poses, "smpl_trans": root, "smpl_scaling": np.array([1.0])}, f)
    with pytest.raises(DataError, match=rf"far\.pkl: smpl_trans / smpl_scaling \(the root in "
                                        rf"metres\): expected positions within 100000 m of the "
                                        rf"origin, found {re.escape(f'{abs(trans):g}')} m"):
        aistpp.load_motion(str(path))


def test_a_finedance_root_far_from_the_origin_is_refused(tmp_path):
    from mrdlib.data import finedance
    a = np.zeros((3, 315))
    a[:, 3:] = np.tile([1, 0, 0, 0, 1, 0], 52)          # identity 6D rotations
    a[1, 2] = 1e200
    path = tmp_path / "far.npy"
    np.save(path, a)
    with pytest.raises(DataError, match=r"far\.npy: the root \(columns 0-2\): expected positions "
                                        r"within 100000 m of the origin, found 1e\+200 m"):
        finedance.load_motion(str(path))


def test_a_motion_takes_roots_up_to_the_limit_and_refuses_beyond():
    from mrdlib.motion import MAX_METRES, Motion
    root = np.zeros((2, 3))
    root[1, 1] = -MAX_METRES
    assert Motion(np.zeros((2, 24, 3)), root, 30).root[1, 1] == -MAX_METRES
    root[1, 1] = np.nextafter(-MAX_METRES, -np.inf)
    with pytest.raises(DataError, match=r"Motion\.root: expected positions within 100000 m"):
        Motion(np.zeros((2, 24, 3)), root, 30)
