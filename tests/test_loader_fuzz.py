"""Fuzzing the loaders of untrusted files: only mrdlib's own errors may come out, in bounded time
(hypothesis ``deadline``) and memory (tracemalloc's peak, which counts numpy's buffers too).

Derandomized, so CI runs the same examples every time; regressions the fuzzer found are kept as
fixed cases at the bottom.
"""
from __future__ import annotations

import os
import pickle
import struct
import tracemalloc
import warnings
from datetime import timedelta

import numpy as np
import pytest
import soundfile as sf
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from mrdlib import audio as A
from mrdlib.data import aistpp, finedance, safe_pickle
from mrdlib.errors import MrdError, TruncatedAudioWarning

FUZZ = settings(max_examples=80, deadline=timedelta(seconds=3), derandomize=True, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
MiB = 2**20


def only_our_errors(load, *args, budget_bytes: int = 64 * MiB, **kwargs):
    """Call ``load``; MrdError is fine, any other exception fails; so does a memory peak over
    ``budget_bytes``. Returns the value or None."""
    tracemalloc.start()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", TruncatedAudioWarning)
            return load(*args, **kwargs)
    except MrdError:
        return None
    finally:
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        assert peak < budget_bytes, f"{load.__name__} peaked at {peak / MiB:.1f} MiB"


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    return tmp_path_factory.mktemp("fuzz")


@pytest.fixture(scope="module", autouse=True)
def _imports_done():
    """Import librosa's resampler once, so that importing it does not count as memory."""
    A.load_audio(np.full(800, 0.1, np.float32), 16000, source_sr=8000, min_duration_s=0.0)


# ------------------------------------------------------------------ safe_pickle.loads

def _g(module, name):
    return b"c" + module.encode() + b"\n" + name.encode() + b"\n"


def _u(text):
    return b"X" + struct.pack("<I", len(text)) + text.encode()


#: Opcode fragments: containers, stack tricks, memo, the stand-in globals and their typical
#: arguments, refused globals. Random sequences of them reach the stand-ins' argument checks.
TOKENS = [b"N", b"\x88", b"\x89", b"K\x00", b"K\x01", b"K\x08", b"J\xff\xff\xff\xff",
          b"\x8a\x08\x00\x00\x00\x00\x00\x00\x00\x40", b"G\x3f\xf0\x00\x00\x00\x00\x00\x00",
          b"]", b"}", b")", b"(", b"t", b"l", b"d", b"a", b"e", b"s", b"u", b"\x85", b"\x86",
          b"\x87", b"0", b"1", b"2", b"q\x00", b"q\x01", b"h\x00", b"h\x01", b"R", b"b",
          _g("numpy", "dtype"), _g("numpy", "ndarray"),
          _g("numpy._core.multiarray", "_reconstruct"), _g("numpy.core.multiarray", "scalar"),
          _g("numpy._core.numeric", "_frombuffer"), _g("collections", "OrderedDict"),
          _g("_codecs", "encode"), _g("builtins", "bytes"), _g("builtins", "set"),
          _g("os", "system"), _u("f8"), _u("i2"), _u("O8"), _u("V8"), _u("<"), _u("|"), _u("C"),
          _u("latin1"), b"C\x01b", b"C\x08" + b"\x00" * 8, b"C\x02\x00\x01", b"X\x01\x00\x00\x00a"]


@FUZZ
@given(st.binary(max_size=300))
def test_random_bytes(data):
    only_our_errors(safe_pickle.loads, data, "fuzz.pkl", budget_bytes=8 * MiB)


@FUZZ
@given(st.lists(st.sampled_from(TOKENS), max_size=60), st.sampled_from([b"\x80\x02", b"\x80\x04",
                                                                         b""]))
def test_opcode_soup(tokens, proto):
    data = proto + b"".join(tokens) + b"."
    only_our_errors(safe_pickle.loads, data, "soup.pkl", budget_bytes=8 * MiB)


_VALID = [pickle.dumps({"smpl_loss": 0.5, "smpl_poses": np.zeros((3, 72), np.float32),
                        "smpl_trans": np.ones((3, 3)), "smpl_scaling": np.float32(2.0)},
                       protocol=p) for p in range(6)]


@FUZZ
@given(st.sampled_from(_VALID), st.lists(st.tuples(st.floats(0, 1, exclude_max=True),
                                                   st.integers(0, 255)), min_size=1, max_size=6))
def test_mutated_numpy_pickles(data, edits):
    buf = bytearray(data)
    for where, byte in edits:
        buf[int(where * len(buf))] = byte
    only_our_errors(safe_pickle.loads, bytes(buf), "mutated.pkl",
                    budget_bytes=8 * MiB + 50 * len(buf))


# ------------------------------------------------------------------ aistpp.load_motion

def _arrays():
    dtypes = st.sampled_from([np.float32, np.float64, np.int16, np.int64, np.bool_,
                              np.complex64, np.uint8])
    shapes = st.sampled_from([(2, 72), (2, 3), (1,), (), (0, 72), (2, 71), (3, 3)])
    return hnp.arrays(dtypes, shapes, elements=None)


_VALUES = st.recursive(
    st.none() | st.floats() | st.integers(-2**70, 2**70) | st.text(max_size=5) | _arrays(),
    lambda inner: st.lists(inner, max_size=4) | st.tuples(inner, inner), max_leaves=12)


@FUZZ
@given(st.dictionaries(st.sampled_from(["smpl_poses", "smpl_trans", "smpl_scaling", "smpl_loss",
                                        "x"]) | st.integers(0, 3), _VALUES, max_size=5)
       | _VALUES)
def test_aistpp_random_content(folder, content):
    path = os.path.join(folder, "gBR_sBM_cAll_d01_mBR0_ch01.pkl")
    with open(path, "wb") as f:
        f.write(pickle.dumps(content, protocol=4))
    only_our_errors(aistpp.load_motion, path)


@FUZZ
@given(st.binary(max_size=300))
def test_aistpp_random_bytes(folder, data):
    path = os.path.join(folder, "random.pkl")
    with open(path, "wb") as f:
        f.write(data)
    only_our_errors(aistpp.load_motion, path, budget_bytes=8 * MiB)


# ------------------------------------------------------------------ finedance.load_motion

@FUZZ
@given(hnp.arrays(st.sampled_from([np.float32, np.float64, np.int32, np.bool_, np.complex128,
                                   np.dtype("U2")]),
                  st.sampled_from([(2, 315), (1, 315), (0, 315), (2, 314), (315,), (1, 1, 315)]),
                  elements=None),
       st.integers(0, 400), st.binary(max_size=4))
def test_finedance_random_arrays_and_cut_files(folder, array, cut, junk):
    path = os.path.join(folder, "001.npy")
    np.save(path, array, allow_pickle=False)
    with open(path, "rb") as f:
        data = f.read()
    if cut:
        data = data[: max(0, len(data) - cut)] + junk      # truncated, maybe with trailing junk
    with open(path, "wb") as f:
        f.write(data)
    only_our_errors(finedance.load_motion, path)


@FUZZ
@given(st.binary(max_size=200), st.sampled_from([b"", b"\x93NUMPY\x01\x00", b"\x93NUMPY\x02\x00",
                                                 b"\x93NUMPY\x03\x00"]))
def test_finedance_random_bytes(folder, data, magic):
    path = os.path.join(folder, "002.npy")
    with open(path, "wb") as f:
        f.write(magic + data)
    only_our_errors(finedance.load_motion, path, budget_bytes=8 * MiB)


# ------------------------------------------------------------------ audio.load_audio

def _wav_bytes(n=6000, sr=8000):
    import io
    buf = io.BytesIO()
    sf.write(buf, (0.5 * np.sin(np.arange(n) / 3.0)).astype(np.float32), sr, format="WAV",
             subtype="PCM_16")
    return buf.getvalue()


_WAV = _wav_bytes()


@settings(FUZZ, max_examples=60)
@given(st.lists(st.tuples(st.integers(0, 63), st.integers(0, 255)), min_size=1, max_size=6),
       st.integers(0, len(_WAV)))
def test_audio_files_with_mutated_headers(folder, edits, keep):
    buf = bytearray(_WAV[: max(keep, 64)])
    for where, byte in edits:
        buf[where] = byte
    path = os.path.join(folder, "song.wav")
    with open(path, "wb") as f:
        f.write(buf)
    only_our_errors(A.load_audio, path, 8000, min_duration_s=0.01)


@settings(FUZZ, max_examples=40)
@given(st.binary(max_size=400), st.sampled_from(["x.wav", "x.mp3", "x.flac", "x.ogg"]))
def test_audio_random_bytes(folder, data, name):
    path = os.path.join(folder, name)
    with open(path, "wb") as f:
        f.write(data)
    only_our_errors(A.load_audio, path, 22050)


@FUZZ
@given(hnp.arrays(st.sampled_from([np.float32, np.float64, np.int16, np.int32, np.uint8,
                                   np.complex64, np.bool_]),
                  st.one_of(st.tuples(st.integers(0, 20_000)),
                            st.tuples(st.integers(0, 20_000), st.integers(1, 3)),
                            st.tuples(st.integers(1, 3), st.integers(0, 20_000)),
                            st.tuples(st.integers(1, 3), st.integers(1, 3), st.integers(1, 99))),
                  elements=None),
       st.sampled_from([8000, 22050, 44100]), st.sampled_from([0.0, 0.01, 0.5]))
def test_audio_random_arrays(array, source_sr, min_duration_s):
    y = only_our_errors(A.load_audio, array, 16000, source_sr=source_sr,
                        min_duration_s=min_duration_s)
    if y is not None:
        assert y.ndim == 1 and y.dtype == np.float32 and np.isfinite(y).all()


# ------------------------------------------------------------------ fixed regression cases

@pytest.mark.parametrize("data", [
    b"\x80\x02cnumpy\ndtype\nX\x02\x00\x00\x00f8\x85R.",        # a dtype without its flags
    b"\x80\x02cnumpy._core.numeric\n_frombuffer\n)R.",         # a stand-in without arguments
    b"\x80\x02]q\x00h\x00a.",                                  # a list containing itself
    b"\x80\x02}]Ns.",                                          # an unhashable key
])
def test_fixed_cases(data):
    only_our_errors(safe_pickle.loads, data, "case.pkl", budget_bytes=8 * MiB)


def test_fixed_small_pickle_file_reads_without_a_huge_buffer(folder):
    # Found by the fuzzer: f.read(MAX_FILE_BYTES + 1) allocated 512 MiB for any file.
    path = os.path.join(folder, "small.pkl")
    with open(path, "wb") as f:
        f.write(pickle.dumps({}, protocol=4))
    assert only_our_errors(safe_pickle.load, path, budget_bytes=8 * MiB) == {}


def test_fixed_npy_header_length_is_checked_before_reading(folder):
    # Found by the fuzzer: numpy reads a v2 header of the declared length (here 4 GiB) first.
    path = os.path.join(folder, "003.npy")
    with open(path, "wb") as f:
        f.write(b"\x93NUMPY\x02\x00" + b"\xff\xff\xff\xff" + b"{}")
    with pytest.raises(MrdError) as e:
        tracemalloc.start()
        try:
            finedance.load_motion(path)
        finally:
            peak = tracemalloc.get_traced_memory()[1]
            tracemalloc.stop()
    assert str(e.value) == (f"{path}: expected a numeric .npy array, found unreadable data "
                            f"(ValueError: a header of 4294967295 bytes, expected at most 10000)")
    assert peak < 8 * MiB


def test_fixed_huge_float64_samples_are_refused_as_too_loud_not_as_nan():
    # Found by the fuzzer: 1e300 (finite float64) became inf when cast to float32 first.
    with warnings.catch_warnings():
        warnings.simplefilter("error")           # no "overflow encountered in cast" either
        with pytest.raises(MrdError, match=r"audio array: expected samples in \[-1, 1\].*"
                                           r"peak amplitude 1e\+300"):
            A.load_audio(np.full(20_000, 1e300), 16000)
