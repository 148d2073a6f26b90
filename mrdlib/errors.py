"""Exceptions of mrdlib: every error a caller can fix is a ``ValueError`` subclass of ours.

Messages name the file or argument, what was expected and what was found.
"""
from __future__ import annotations


class MrdError(ValueError):
    """Base class of mrdlib's caller-facing errors."""


class DataError(MrdError):
    """A data file or array is missing, malformed, of the wrong shape or holds NaN/inf."""


class UnsafePickleError(DataError):
    """A pickle asked to build an object outside the allow-list (it was not executed)."""


class AudioError(DataError):
    """An audio file is missing, empty, corrupt, silent or too short to analyse."""


class ModelError(MrdError):
    """A model folder or checkpoint is missing, corrupted or does not match."""


def check_finite(name: str, array) -> None:
    """Raise DataError naming ``name`` when ``array`` holds NaN or inf."""
    import numpy as np

    a = array.detach().cpu().numpy() if hasattr(array, "detach") else np.asarray(array)
    if a.dtype.kind in "fc" and not np.isfinite(a).all():
        bad = int((~np.isfinite(a)).sum())
        raise DataError(f"{name}: expected finite values, found {bad} NaN/inf entries of {a.size}")


def describe(value) -> str:
    """A short "found ..." text for messages: an array's type, shape and dtype, else repr + type."""
    shape = getattr(value, "shape", None)
    if shape is not None and getattr(value, "dtype", None) is not None and len(shape) > 0:
        return f"{type(value).__name__} of shape {tuple(shape)} and dtype {value.dtype}"
    text = repr(value)
    text = text if len(text) <= 60 else text[:57] + "..."
    return f"{text} ({type(value).__name__})"


def check_positive(name: str, value, what: str = "a positive, finite number"):
    """Return ``value`` unchanged when it is a real number (or 0-d real array), finite and > 0;
    else raise DataError naming ``name``. O(1): meant for rates such as fps."""
    import numbers

    import numpy as np

    real = isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))
    if not real and isinstance(value, np.ndarray) and value.ndim == 0:
        real = value.dtype.kind in "iuf"
    if not real:
        raise DataError(f"{name}: expected {what}, found {describe(value)}")
    if not (np.isfinite(value) and value > 0):
        raise DataError(f"{name}: expected {what}, found {value!r}")
    return value


class TruncatedAudioWarning(UserWarning):
    """An audio file holds fewer samples than its header declares (a cut-off download or copy):
    only the readable part is used."""


def describe_keys(mapping, limit: int = 12) -> str:
    """The keys of a dict for messages, sorted by repr (keys of mixed types cannot be sorted)."""
    keys = sorted(repr(k) for k in mapping)
    more = f", ... ({len(keys)} keys)" if len(keys) > limit else ""
    return "[" + ", ".join(keys[:limit]) + more + "]"


def real_array(name: str, value):
    """``value`` as a float64 numpy array; DataError naming ``name`` unless it holds real numbers
    (int or float; not bool, complex, str, object or ragged lists)."""
    import numpy as np

    if isinstance(value, np.ndarray):
        a = value
    elif isinstance(value, (list, tuple, int, float, np.number)) and not isinstance(value, bool):
        try:
            a = np.asarray(value)
        except (ValueError, TypeError, OverflowError):          # ragged nested lists
            raise DataError(f"{name}: expected a numeric array, found a ragged "
                            f"{type(value).__name__} (rows of different lengths)") from None
    else:
        raise DataError(f"{name}: expected a numeric array, found {describe(value)}")
    if a.dtype.kind not in "iuf":
        extra = " (its imaginary part would be lost)" if a.dtype.kind == "c" else ""
        raise DataError(f"{name}: expected real numbers (int or float), found dtype "
                        f"{a.dtype}{extra}")
    return a.astype(np.float64, copy=False)
