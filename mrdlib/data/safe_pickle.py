"""A restricted unpickler for dataset pickles (AIST++ ships motions as pickles).

A pickle may build only plain containers (dict, OrderedDict, list, tuple), scalars (None, bool,
int, float, str, bytes) and numeric numpy arrays, scalars and dtypes. Nothing a pickle names is
ever looked up: each allowed global (``numpy.dtype``, ``numpy.core.multiarray._reconstruct``,
...) maps to a stand-in of ours that checks its arguments and builds the value itself:

- dtypes come only from ``NUMERIC_DTYPES`` plus a byte order; the dtype state a BUILD passes
  (fields, subarrays, flags: how numpy's own ``__setstate__`` can be made to add object fields)
  must be that of a plain numeric dtype, and numpy never sees it;
- an array's declared size (shape x itemsize) must equal the bytes of data the pickle holds,
  checked before anything is allocated, so an array is never bigger than the file;
- the file, the opcodes it holds, the dict keys and the nesting of the result are bounded;
- so is the memory the whole file builds (``MAX_AMPLIFICATION`` x its size + ``BUDGET_SLACK``):
  every array copied out of the pickle's data, plus every further reference to a shared array,
  string or container (a memo reference costs nothing in the pickle, but whoever stacks or copies
  the result pays for each one). One memoised array referenced 300 times, or one memoised
  ``bytes`` used as the data of 300 arrays, is refused instead of taking 300 times its size.

Anything else raises ``UnsafePickleError`` naming the file (nothing was executed); a truncated
or garbled file, or one over the memory budget, raises ``DataError``. The pure-Python
``pickle._Unpickler`` runs the opcodes (its memo is a dict: the C one allocates an array as long
as the largest memo index).
"""
from __future__ import annotations

import collections
import contextvars
import io
import math
import os
import pickle
import pickletools
import reprlib

import numpy as np

from ..errors import DataError, MrdError, UnsafePickleError
from ..io_utils import check_regular_file

MAX_FILE_BYTES = 512 * 2**20    #: bigger files are refused before they are read
MAX_OPCODES = 1_000_000         #: opcodes in one pickle (AIST++ motion files hold about 50)
MAX_DICT_KEYS = 10_000          #: dict entries over the whole pickle (bounds hash flooding)
MAX_DEPTH = 32                  #: nesting of containers in the result
MAX_ITEMS = 1_000_000           #: values in the result, counting a shared value at each use
MAX_NDIM = 32                   #: dimensions of one array
MAX_AMPLIFICATION = 4           #: bytes built per byte of pickle (memo references included) ...
BUDGET_SLACK = 2**20            #: ... plus this much, so tiny files may share small arrays
#: dtype strings a pickle may build (numpy pickles ``dtype('f4', False, True)``).
NUMERIC_DTYPES = frozenset({"b1", "i1", "i2", "i4", "i8", "u1", "u2", "u4", "u8",
                            "f2", "f4", "f8", "c8", "c16"})
_BYTE_ORDERS = ("<", ">", "=", "|")
_SCALAR_KEYS = (str, bytes, int, float, bool, type(None))

#: Opcodes that build plain data. Refused: PERSID/BINPERSID, EXT1/2/4, INST, OBJ, NEWOBJ(_EX),
#: out-of-band buffers, sets (EMPTY_SET, ADDITEMS, FROZENSET): nothing AIST++ needs.
_ALLOWED_OPCODES = frozenset({
    "PROTO", "FRAME", "STOP", "MARK", "POP", "POP_MARK", "DUP",
    "PUT", "BINPUT", "LONG_BINPUT", "MEMOIZE", "GET", "BINGET", "LONG_BINGET",
    "NONE", "NEWTRUE", "NEWFALSE", "INT", "BININT", "BININT1", "BININT2", "LONG", "LONG1",
    "LONG4", "FLOAT", "BINFLOAT", "STRING", "BINSTRING", "SHORT_BINSTRING", "BINBYTES",
    "SHORT_BINBYTES", "BINBYTES8", "BYTEARRAY8", "UNICODE", "BINUNICODE", "SHORT_BINUNICODE",
    "BINUNICODE8", "EMPTY_LIST", "APPEND", "APPENDS", "LIST", "EMPTY_TUPLE", "TUPLE", "TUPLE1",
    "TUPLE2", "TUPLE3", "EMPTY_DICT", "DICT", "SETITEM", "SETITEMS", "GLOBAL", "STACK_GLOBAL",
    "REDUCE", "BUILD",
})

_ALLOWED_CODES = {ord(op.code) for op in pickletools.opcodes if op.name in _ALLOWED_OPCODES}

_short = reprlib.Repr()
_short.maxstring = _short.maxother = 60
_short.maxlong = 40


class _Refused(Exception):
    """Raised inside the unpickler; ``loads`` turns it into an UnsafePickleError naming the file."""


class _OverBudget(Exception):
    """Raised when the file builds more than its budget; ``loads`` makes it a DataError."""


class _Budget:
    """The bytes one ``loads`` may still build; ``spend`` refuses before the allocation."""

    def __init__(self, file_bytes: int):
        self.file_bytes = file_bytes
        self.limit = MAX_AMPLIFICATION * file_bytes + BUDGET_SLACK
        self.spent = 0

    def spend(self, n: int) -> None:
        self.spent += n
        if self.spent > self.limit:
            raise _OverBudget(
                f"expected a pickle that builds at most {self.limit} bytes ({MAX_AMPLIFICATION} "
                f"x its {self.file_bytes} bytes + {BUDGET_SLACK}, each reference to a shared "
                f"value counted), found {self.spent} bytes or more")


#: The budget of the ``loads`` running in this thread (the stand-ins are plain functions).
_BUDGET: contextvars.ContextVar[_Budget] = contextvars.ContextVar("safe_pickle_budget")


def _nbytes(value) -> int:
    """The memory one more reference to a leaf value costs whoever copies the result."""
    if isinstance(value, (bytes, bytearray, np.ndarray, np.generic)):
        return value.nbytes if hasattr(value, "nbytes") else len(value)
    if isinstance(value, str):
        return len(value)
    return 0


# --------------------------------------------------------------------------------------------
# Stand-ins for the globals a numpy pickle names
# --------------------------------------------------------------------------------------------

class _NdarrayToken:
    """What ``numpy.ndarray`` unpickles to: a marker ``_reconstruct`` accepts, not a class."""

    def __repr__(self):
        return "numpy.ndarray"


_NDARRAY = _NdarrayToken()


class _PendingDtype:
    """``numpy.dtype(spec, align, copy)`` of a whitelisted spec, until its state is set."""

    def __init__(self, spec):
        if not isinstance(spec, str) or spec not in NUMERIC_DTYPES:
            raise _Refused(f"numpy.dtype({_short.repr(spec)}): expected a numeric dtype, one of "
                           f"{sorted(NUMERIC_DTYPES)}")
        self.spec = spec
        self.byte_order = "="

    def __setstate__(self, state):
        """Accept numpy's state of a plain numeric dtype only: (3, order, None x3, -1, -1, 0)."""
        ok = (isinstance(state, tuple) and len(state) in (8, 9) and state[0] in (3, 4)
              and state[1] in _BYTE_ORDERS and state[2:5] == (None, None, None)
              and state[5:8] == (-1, -1, 0) and (len(state) == 8 or state[8] is None))
        if not ok:
            raise _Refused(f"a dtype state {_short.repr(state)} on numpy.dtype({self.spec!r}); "
                           f"expected (3, byte order, None, None, None, -1, -1, 0) "
                           f"(no fields, subarrays or flags)")
        self.byte_order = state[1]

    def __repr__(self):
        return f"numpy.dtype({self.spec!r})"

    def resolve(self) -> np.dtype:
        return np.dtype(self.spec).newbyteorder(self.byte_order)


def _dtype_of(value, where: str) -> np.dtype:
    if not isinstance(value, _PendingDtype):
        raise _Refused(f"{where}: expected a numpy.dtype built by the pickle, "
                       f"found {type(value).__name__}")
    return value.resolve()


def _shape_of(value, where: str) -> tuple:
    if (not isinstance(value, tuple) or len(value) > MAX_NDIM
            or not all(type(n) is int and 0 <= n < 2**62 for n in value)):
        raise _Refused(f"{where}: expected a shape (a tuple of at most {MAX_NDIM} non-negative "
                       f"ints), found {_short.repr(value)}")
    return value


def _array_from_bytes(data, dtype: np.dtype, shape: tuple, order: str, where: str) -> np.ndarray:
    """A writable copy of ``data`` as an array; its declared size must equal ``len(data)``."""
    if isinstance(data, str):                       # Python 2 pickles: bytes as latin-1 text
        data = data.encode("latin-1")
    if not isinstance(data, (bytes, bytearray)):
        raise _Refused(f"{where}: expected the array's data as bytes, "
                       f"found {type(data).__name__}")
    count = math.prod(shape)
    if count * dtype.itemsize != len(data):
        raise _Refused(f"{where}: an array of shape {shape} and dtype {dtype} needs "
                       f"{count * dtype.itemsize} bytes of data, the pickle holds {len(data)}")
    if count == 0:
        return np.zeros(shape, dtype)
    _BUDGET.get().spend(len(data))                  # the copy below (or astype's, if swapped)
    flat = np.frombuffer(data, dtype=dtype, count=count)
    return flat.reshape(shape, order=order).copy(order="K")


def _is_flag(value) -> bool:
    return type(value) in (bool, int) and value in (0, 1)


def _std_dtype(spec, align=False, copy=True):
    if not (_is_flag(align) and _is_flag(copy)):
        raise _Refused(f"numpy.dtype({_short.repr(spec)}, {_short.repr(align)}, "
                       f"{_short.repr(copy)}): expected 0/1 flags")
    return _PendingDtype(spec)


class _PendingArray:
    """What ``_reconstruct(ndarray, (0,), b'b')`` returns; BUILD gives it shape, dtype, data."""

    def __init__(self):
        self.array = None

    def __repr__(self):
        return "an array under construction"

    def __setstate__(self, state):
        if isinstance(state, tuple) and len(state) == 5 and state[0] == 1:
            state = state[1:]                       # (version, shape, dtype, fortran, data)
        if not (isinstance(state, tuple) and len(state) == 4 and _is_flag(state[2])):
            raise _Refused(f"an array state {_short.repr(state)}; expected "
                           f"(1, shape, dtype, is_fortran, data)")
        shape, dtype, fortran, data = state
        where = "ndarray state"
        dt = _dtype_of(dtype, where)
        array = _array_from_bytes(data, dt, _shape_of(shape, where), "F" if fortran else "C",
                                  where)
        if not dt.isnative:
            _BUDGET.get().spend(array.nbytes)
            array = array.astype(dt.newbyteorder("="))  # as numpy
        self.array = array


def _std_reconstruct(subtype, shape, typecode):
    if subtype is not _NDARRAY or shape != (0,) or typecode not in (b"b", "b"):
        raise _Refused(f"_reconstruct({_short.repr(subtype)}, {_short.repr(shape)}, "
                       f"{_short.repr(typecode)}); expected _reconstruct(numpy.ndarray, (0,), "
                       f"b'b') as numpy pickles it")
    return _PendingArray()


def _std_frombuffer(buf, dtype, shape, order, axis_order=None):
    where = "_frombuffer"
    dt, shape = _dtype_of(dtype, where), _shape_of(shape, where)
    if order in ("C", "F") and axis_order is None:
        return _array_from_bytes(buf, dt, shape, order, where)
    if order == "K" and isinstance(axis_order, tuple) and sorted(axis_order) == list(
            range(len(shape))):
        return _array_from_bytes(buf, dt, shape, "C", where).transpose(axis_order)
    raise _Refused(f"_frombuffer order {_short.repr(order)}, axis order "
                   f"{_short.repr(axis_order)}; expected 'C' or 'F'")


def _std_scalar(dtype, data):
    dt = _dtype_of(dtype, "scalar")
    return _array_from_bytes(data, dt, (), "C", "scalar")[()]


def _std_ordered_dict(*args):
    if args:
        raise _Refused("OrderedDict with arguments; expected OrderedDict() then its items")
    return collections.OrderedDict()


def _std_codecs_encode(text, encoding="utf-8"):
    """``_codecs.encode(text, 'latin1')``: how protocol-2 pickles spell bytes."""
    if not isinstance(text, str) or encoding not in ("latin1", "latin-1"):
        raise _Refused(f"_codecs.encode with {type(text).__name__}, {_short.repr(encoding)}; "
                       f"expected a str and 'latin1'")
    return text.encode("latin-1")


def _std_empty_bytes(*args):
    """``bytes()``: how protocols 0-2 spell empty bytes (the data of an empty array)."""
    if args:
        raise _Refused(f"bytes{_short.repr(args)}; expected bytes() with no arguments")
    return b""


# (module, name) -> stand-in, across numpy 1.x (numpy.core) and 2.x (numpy._core) paths.
_STAND_INS = {("numpy", "ndarray"): _NDARRAY, ("numpy", "dtype"): _std_dtype,
              ("collections", "OrderedDict"): _std_ordered_dict,
              ("_codecs", "encode"): _std_codecs_encode,
              ("__builtin__", "bytes"): _std_empty_bytes, ("builtins", "bytes"): _std_empty_bytes}
for _core in ("numpy.core", "numpy._core"):
    _STAND_INS[(f"{_core}.multiarray", "_reconstruct")] = _std_reconstruct
    _STAND_INS[(f"{_core}.multiarray", "scalar")] = _std_scalar
    _STAND_INS[(f"{_core}.numeric", "_frombuffer")] = _std_frombuffer
_CALLABLE = {id(f) for f in _STAND_INS.values() if f is not _NDARRAY}


# --------------------------------------------------------------------------------------------
# The unpickler
# --------------------------------------------------------------------------------------------

class _RestrictedUnpickler(pickle._Unpickler):
    """Python's unpickler with stand-in globals and checked REDUCE, BUILD and dict opcodes."""

    dispatch = {k: v for k, v in pickle._Unpickler.dispatch.items() if k in _ALLOWED_CODES}

    def __init__(self, file):
        super().__init__(file, encoding="latin1")
        self._dict_keys = 0

    def find_class(self, module, name):
        if (module, name) in _STAND_INS:
            return _STAND_INS[(module, name)]
        raise _Refused(f"the pickle asks for {module}.{name}")

    def _load_reduce(self):
        args = self.stack.pop()
        func = self.stack[-1]
        if id(func) not in _CALLABLE or not isinstance(args, tuple):
            raise _Refused(f"a call of {_short.repr(func)}")
        try:
            self.stack[-1] = func(*args)
        except TypeError as e:                      # wrong number of arguments
            raise _Refused(f"{func.__name__} with arguments {_short.repr(args)} ({e})") from None

    def _load_build(self):
        state = self.stack.pop()
        target = self.stack[-1]
        if not isinstance(target, (_PendingDtype, _PendingArray)):
            raise _Refused(f"a BUILD on {type(target).__name__}; expected one on a numpy dtype "
                           f"or array")
        target.__setstate__(state)

    def _set_items(self, target, items):
        if type(target) not in (dict, collections.OrderedDict) or len(items) % 2:
            raise _Refused(f"dict items on {type(target).__name__}")
        self._dict_keys += len(items) // 2
        if self._dict_keys > MAX_DICT_KEYS:
            raise _Refused(f"more than {MAX_DICT_KEYS} dict entries")
        for key, value in zip(items[::2], items[1::2]):
            if not isinstance(key, _SCALAR_KEYS):
                raise _Refused(f"a dict key of type {type(key).__name__}; expected str, bytes "
                               f"or a number")
            if isinstance(key, int) and abs(key) >= 2**63:
                raise _Refused(f"a dict key of {key.bit_length()} bits")
            target[key] = value

    def _load_setitem(self):
        value, key = self.stack.pop(), self.stack.pop()
        self._set_items(self.stack[-1], [key, value])

    def _load_setitems(self):
        items = self.pop_mark()
        self._set_items(self.stack[-1], items)

    def _load_dict(self):
        items = self.pop_mark()
        self.append({})
        self._set_items(self.stack[-1], items)

    dispatch[pickle.REDUCE[0]] = _load_reduce
    dispatch[pickle.BUILD[0]] = _load_build
    dispatch[pickle.SETITEM[0]] = _load_setitem
    dispatch[pickle.SETITEMS[0]] = _load_setitems
    dispatch[pickle.DICT[0]] = _load_dict


def _check_opcodes(data: bytes) -> None:
    """Refuse opcodes outside ``_ALLOWED_OPCODES`` and pickles of more than ``MAX_OPCODES``."""
    for n, (op, _arg, pos) in enumerate(pickletools.genops(data)):
        if op.name not in _ALLOWED_OPCODES:
            raise _Refused(f"opcode {op.name} at byte {pos}")
        if n >= MAX_OPCODES:
            raise _Refused(f"more than {MAX_OPCODES} opcodes")


class _Resolver:
    """Replace stand-ins by numpy values, rebuild containers, bound nesting and size.

    A value the pickle shares (memo references) is built once but counted at each use: its
    items against ``MAX_ITEMS``, its bytes against the file's budget (after the first use, whose
    bytes were counted when the array was copied out of the pickle, or are the file's own).
    """

    def __init__(self, budget: _Budget):
        self.items = 0
        self.budget = budget
        self.bytes = 0                              # bytes of the leaves resolved so far
        self.done: dict[int, tuple] = {}            # id -> (value, items, height, bytes)
        self.leaves: set[int] = set()               # ids of leaves with bytes met once
        self.active: set[int] = set()

    def resolve(self, obj, depth: int = 0):
        if depth > MAX_DEPTH:
            raise _Refused(f"containers nested deeper than {MAX_DEPTH}")
        if isinstance(obj, _SCALAR_KEYS + (bytearray, np.ndarray, np.generic)):
            self._count(1)
            size = _nbytes(obj)
            if size:
                self.bytes += size
                if id(obj) in self.leaves:          # the pickle's objects outlive this pass
                    self.budget.spend(size)
                self.leaves.add(id(obj))
            return obj
        if id(obj) in self.done:                    # shared: count it again, build it once
            value, items, height, size = self.done[id(obj)]
            if depth + height > MAX_DEPTH:
                raise _Refused(f"containers nested deeper than {MAX_DEPTH}")
            self._count(items)
            self.bytes += size
            self.budget.spend(size)
            return value
        if id(obj) in self.active:
            raise _Refused("a container that contains itself")
        before, bytes_before = self.items, self.bytes
        self.active.add(id(obj))
        value, height = self._build(obj, depth)
        self.active.discard(id(obj))
        self.done[id(obj)] = (value, self.items - before, height, self.bytes - bytes_before)
        return value

    def _build(self, obj, depth):
        self._count(1)
        if isinstance(obj, _PendingDtype):
            return obj.resolve(), 0
        if isinstance(obj, _PendingArray):
            if obj.array is None:
                raise _Refused("an array without its state (no BUILD)")
            self.bytes += obj.array.nbytes          # spent when it was built; again at reuse
            return obj.array, 0
        if type(obj) in (list, tuple):
            parts = [self.resolve(x, depth + 1) for x in obj]
            return type(obj)(parts), 1 + self._height(obj)
        if type(obj) in (dict, collections.OrderedDict):
            parts = [(k, self.resolve(v, depth + 1)) for k, v in obj.items()]
            return type(obj)(parts), 1 + self._height(obj.values())
        raise _Refused(f"a value of type {type(obj).__name__}")

    def _height(self, children) -> int:
        return max((self.done[id(c)][2] for c in children if id(c) in self.done), default=0)

    def _count(self, n: int) -> None:
        self.items += n
        if self.items > MAX_ITEMS:
            raise _Refused(f"more than {MAX_ITEMS} values")


def loads(data: bytes, source: str = "<bytes>"):
    """Unpickle ``data`` with the allow-list. ``source`` names the file in error messages."""
    budget = _Budget(len(data))
    token = _BUDGET.set(budget)
    try:
        _check_opcodes(data)
        obj = _RestrictedUnpickler(io.BytesIO(data)).load()
        return _Resolver(budget).resolve(obj)
    except _OverBudget as e:
        raise DataError(f"{source}: {e}") from None
    except _Refused as e:
        raise UnsafePickleError(
            f"{source}: refused to load: {e}; expected only numeric numpy arrays and plain "
            f"containers (nothing was executed)") from None
    except MrdError:
        raise
    except Exception as e:  # truncated, not a pickle, bad opcode, ...
        raise DataError(f"{source}: expected a pickle of numpy arrays, found unreadable data "
                        f"({type(e).__name__}: {_short.repr(str(e))[1:-1]})") from None
    finally:
        _BUDGET.reset(token)


def load(path):
    """Load the pickle at ``path`` safely (see module docstring)."""
    path = check_regular_file(path, "a pickle file")    # not a device, FIFO or folder
    size = os.path.getsize(path)
    if size > MAX_FILE_BYTES:
        raise DataError(f"{path}: expected a pickle of at most {MAX_FILE_BYTES} bytes, "
                        f"found {size} bytes")
    with open(path, "rb") as f:
        data = f.read()             # not read(MAX_FILE_BYTES): that allocates its size up front
    if not data:
        raise DataError(f"{path}: expected a pickle, found an empty file")
    return loads(data, source=path)


def dumps(obj) -> bytes:
    """Pickle ``obj`` with protocol 4 (readable by Python 3.4+ and by AIST++'s own tools)."""
    return pickle.dumps(obj, protocol=4)
