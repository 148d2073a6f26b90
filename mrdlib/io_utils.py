"""Atomic file writing (write to a temporary file in the target folder, then rename) and content
fingerprints (SHA-256 of files and arrays)."""
from __future__ import annotations

import contextlib
import hashlib
import os
import tempfile


@contextlib.contextmanager
def atomic_path(path, suffix: str | None = None):
    """Yield a temporary path next to ``path``; on success rename it onto ``path``, on error
    delete it (nothing half-written is ever left at ``path``)."""
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    suffix = suffix if suffix is not None else os.path.splitext(path)[1]
    fd, tmp = tempfile.mkstemp(prefix=".tmp-", suffix=suffix, dir=folder)
    os.close(fd)
    try:
        yield tmp
        os.chmod(tmp, 0o666 & ~_umask())   # mkstemp makes 0600; a written file gets normal rights
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.remove(tmp)
        raise


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write_bytes(path, data: bytes) -> None:
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            f.write(data)


def atomic_write_text(path, text: str) -> None:
    atomic_write_bytes(path, text.encode("utf-8"))


def save_safetensors(path, tensors: dict) -> None:
    """Write a dict of torch tensors as safetensors, atomically (detached, on the CPU, contiguous)."""
    from safetensors.torch import save_file
    with atomic_path(path) as tmp:
        save_file({k: v.detach().cpu().contiguous() for k, v in tensors.items()}, tmp)


def load_safetensors(path) -> dict:
    """Read a safetensors file; a corrupt one raises ``ModelError`` naming it (never unpickles)."""
    from safetensors.torch import load_file
    from .errors import ModelError
    try:
        return load_file(os.fspath(path))
    except Exception as e:  # safetensors raises its own error types on a corrupt header
        raise ModelError(f"{path}: could not read the saved weights, expected a safetensors file, "
                         f"found unreadable data ({type(e).__name__}: {e})") from None


def sha256_file(path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def fingerprint_arrays(*arrays) -> str:
    """A short, order-sensitive fingerprint of numpy arrays (shape, dtype and bytes)."""
    import numpy as np
    h = hashlib.sha256()
    for a in arrays:
        a = np.ascontiguousarray(a)
        h.update(str((a.shape, a.dtype.str)).encode())
        h.update(a.tobytes())
    return h.hexdigest()[:16]
