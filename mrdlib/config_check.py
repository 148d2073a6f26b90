"""Validation of the configs a model folder's ``config.json`` holds, before anything is built.

A model folder's manifest holds only checksums that anyone can recompute (see
``course.manifest``), so a folder may have been edited on purpose: ``check_config`` refuses a
field of the wrong type, out of range, unknown, NaN or infinite (``ModelError`` naming the file,
the field, what was expected and what was found), and ``check_model_size`` builds the model on
torch's meta device (no memory) and compares its parameters with the weights in the file before
the real model is allocated.
"""
from __future__ import annotations

import dataclasses
import math
import typing

from .errors import ModelError, describe

MAX_INT = 1_000_000                 #: largest int field (sizes, steps, epochs) a config may hold
MAX_SEED = 2**63 - 1
MAX_FLOAT = 1e6                     #: largest |float| field (rates, weights, seconds)
MAX_STR = 64
#: Bytes of parameters and buffers a model may have beyond its weights file (buffers that are
#: not saved, such as positional tables): the rest must be in the file.
UNSAVED_BYTES = 64 * 2**20


def check_config(cls, d, where: str, prefix: str = "") -> None:
    """Refuse (``ModelError``) a dict ``d`` that is not valid JSON for the dataclass ``cls``."""
    if not isinstance(d, dict):
        raise ModelError(f"{where}: {prefix or cls.__name__}: expected an object of the fields "
                         f"of {cls.__name__}, found {describe(d)}")
    hints = typing.get_type_hints(cls)
    fields = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(d) - fields, key=repr)
    if unknown:
        raise ModelError(f"{where}: {prefix}{unknown[0]!s}: expected a field of {cls.__name__} "
                         f"(one of {sorted(fields)}), found an unknown key")
    for name, value in d.items():
        kind, key = hints[name], prefix + name
        if dataclasses.is_dataclass(kind):
            check_config(kind, value, where, key + ".")
            continue
        what = _check_value(kind, value, name)
        if what:
            raise ModelError(f"{where}: {key}: expected {what}, found {describe(value)}")


def _check_value(kind, value, name: str) -> str | None:
    """What ``value`` should have been, or None when it is fine."""
    if kind is bool:
        return None if isinstance(value, bool) else "true or false"
    if kind is int:
        top = MAX_SEED if name == "seed" else MAX_INT
        ok = type(value) is int and 0 <= value <= top
        return None if ok else f"an integer from 0 to {top}"
    if kind is float:
        ok = (type(value) in (int, float) and math.isfinite(value) and abs(value) <= MAX_FLOAT)
        return None if ok else f"a finite number of magnitude at most {MAX_FLOAT:g}"
    if kind is str:
        ok = isinstance(value, str) and len(value) <= MAX_STR
        return None if ok else f"a string of at most {MAX_STR} characters"
    return None                                       # other types are checked by the config


def check_model_size(build, state: dict, where: str, weights: str):
    """Build ``build()`` on the meta device; refuse (``ModelError``) unless its parameters and
    saved buffers have the names and shapes of the tensors in ``state`` (from ``weights``) and
    everything it would allocate is within the file's tensors + ``UNSAVED_BYTES``."""
    import torch

    try:
        with torch.device("meta"):
            model = build()
    except ModelError:
        raise
    except Exception as e:                          # heads that do not divide a width, ...
        raise ModelError(f"{where}: expected a config that builds a model, found one that does "
                         f"not ({type(e).__name__}: {str(e)[:200]})") from None
    wanted = {k: tuple(v.shape) for k, v in model.state_dict().items()}
    found = {k: tuple(v.shape) for k, v in state.items()}
    for key in sorted(set(wanted) | set(found)):
        if wanted.get(key) != found.get(key):
            raise ModelError(f"{weights}: weights do not match the config in {where}: {key} "
                             f"should be {_shape(wanted.get(key))}, found {_shape(found.get(key))}")
    total = sum(t.numel() * t.element_size()
                for t in list(model.parameters()) + list(model.buffers()))
    saved = sum(t.numel() * t.element_size() for t in state.values())
    if total > saved + UNSAVED_BYTES:
        raise ModelError(f"{where}: expected a config whose model takes at most "
                         f"{saved + UNSAVED_BYTES} bytes (its weights + {UNSAVED_BYTES}), found "
                         f"{total} bytes")


def _shape(shape) -> str:
    return "absent" if shape is None else f"of shape {shape}"
