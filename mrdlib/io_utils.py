"""Atomic file writing (write to a temporary file in the target folder, then rename) and content
fingerprints (SHA-256 of files and arrays)."""
from __future__ import annotations

import contextlib
import hashlib
import os
import tempfile


@contextlib.contextmanager
def atomic_path(path, suffix: str | None = None):
    """Yield a temporary path next to ``path``, ``.NAME.tmp-XXXXXXXX<suffix>``; on success rename
    it onto ``path``, on error delete it (nothing half-written is ever left at ``path``).

    The temporary file is locked (``flock``) while it is written; the ones a killed run left for
    the same ``path`` (recognised by their name, and not locked by a live run) are removed first
    (``clean_stale``)."""
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    suffix = suffix if suffix is not None else os.path.splitext(path)[1]
    clean_stale(path, suffix=suffix)
    fd, tmp = tempfile.mkstemp(prefix=f".{_stale_name(path)}.tmp-", suffix=suffix, dir=folder)
    _flock(fd)
    try:
        yield tmp
        os.chmod(tmp, 0o666 & ~_umask())   # mkstemp makes 0600; a written file gets normal rights
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.remove(tmp)
        raise
    finally:
        os.close(fd)


def _stale_name(path) -> str:
    """The NAME in the temporary names of ``path`` (its base name, cut to leave room for the
    ``.NAME.tmp-XXXXXXXX<suffix>`` of 255 bytes)."""
    return os.path.basename(os.path.abspath(os.fspath(path)))[:200]


def _flock(fd) -> bool:
    """An exclusive, non-blocking flock on ``fd``; False where it is held or not possible."""
    try:
        import fcntl
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except (ImportError, OSError):
        return False
    return True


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
    """Write a dict of torch tensors as safetensors, atomically (detached, on the CPU,
    contiguous)."""
    from safetensors.torch import save_file
    with atomic_path(path) as tmp:
        try:
            save_file({k: v.detach().cpu().contiguous() for k, v in tensors.items()}, tmp)
        except Exception as e:       # SafetensorError, not an OSError, also for a full disk
            raise _as_os_error(e, path) from None


def _as_os_error(e: Exception, path):
    """The ``OSError`` (naming ``path``) behind a library's own error type (safetensors' and
    libsndfile's errors are not OSErrors): the errno of its ``(os error N)`` or ``[Errno N]``
    text, else EIO with the library's message. ``e`` itself when it holds no I/O error."""
    import errno
    import re
    text = str(e)
    code = re.search(r"\(os error (\d+)\)|\[Errno (\d+)\]", text)
    if code:
        n = int(code.group(1) or code.group(2))
        return OSError(n, os.strerror(n), os.fspath(path))
    if re.search(r"I/O error|IoError|No space|disk full", text, re.I):
        return OSError(errno.EIO, " ".join(text.split()), os.fspath(path))
    return e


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


# ---- folders written as a unit -------------------------------------------------------------------
#: How the temporary siblings of a folder NAME are named: ``.NAME.tmp-XXXXXXXX`` (being written,
#: or after the swap, the previous content being deleted) and ``.NAME.old-XXXXXXXX`` (the previous
#: content moved aside, only where an atomic swap is not available).
_STALE_KINDS = ("tmp", "old")
_RENAME_EXCHANGE = 2
_AT_FDCWD = -100


def _stale_pattern(name: str, suffix: str = ""):
    import re
    return re.compile(r"\." + re.escape(name) + r"\.(tmp|old)-[A-Za-z0-9_]{8}("
                      + re.escape(suffix) + r")?\Z")


def _lock(path):
    """An fd holding an exclusive flock on the folder ``path`` (None where the lock is not
    possible); a crashed process's lock is released by the kernel."""
    try:
        import fcntl
    except ImportError:                       # not POSIX: no lock (stale folders look in use)
        return None
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except OSError:
        return None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        os.close(fd)
        return None
    return fd


def _unlock(fd) -> None:
    if fd is not None:
        os.close(fd)


def clean_stale(folder, suffix: str | None = None) -> list:
    """Remove the temporary siblings of ``folder`` left by a killed run (recognised by their name,
    and not locked by a live run). A previous content moved aside is put back where ``folder``
    is missing (the run died between its two renames). With ``suffix``, ``folder`` is a file's
    path and its temporary files (``atomic_path``: ``.NAME.tmp-XXXXXXXX<suffix>``) go too.
    Returns what was removed or restored."""
    folder = os.path.abspath(os.fspath(folder))
    parent, name = os.path.split(folder)
    pattern = _stale_pattern(_stale_name(folder) if suffix is not None else name, suffix or "")
    try:
        entries = sorted(os.listdir(parent))
    except OSError:
        return []
    done = []
    for entry in entries:
        match = pattern.match(entry)
        path = os.path.join(parent, entry)
        if not match or os.path.islink(path):
            continue
        if not os.path.isdir(path):
            if suffix is not None and match.group(1) == "tmp" and os.path.isfile(path):
                done += _remove_unlocked_file(path)
            continue
        if match.group(2):                    # a folder named like a file's temporary: not ours
            continue
        fd = _lock(path)
        if fd is None:                        # a live run holds it (or it cannot be locked)
            continue
        try:
            if match.group(1) == "old" and not os.path.lexists(folder):
                os.rename(path, folder)
            else:
                _remove(path)
            done.append(path)
        finally:
            _unlock(fd)
    return done


def _remove_unlocked_file(path: str) -> list:
    """[path] after deleting the file ``path`` unless a live run holds its lock; else []."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return []
    try:
        if not _flock(fd):
            return []
        os.remove(path)
        return [path]
    except OSError:
        return []
    finally:
        os.close(fd)


def _exchange(a: str, b: str) -> bool:
    """Swap the paths ``a`` and ``b`` atomically (Linux renameat2 RENAME_EXCHANGE); False where
    the system or file system cannot."""
    import ctypes
    import errno
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        fn = libc.renameat2
    except (OSError, AttributeError):
        return False
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    if fn(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.EINVAL, errno.ENOSYS, getattr(errno, "ENOTSUP", -1),
               getattr(errno, "EOPNOTSUPP", -1)):
        return False
    raise OSError(err, os.strerror(err), b)


@contextlib.contextmanager
def _signals_deferred():
    """SIGINT/SIGTERM arriving inside are held back and re-delivered at the end (main thread only),
    so a rename sequence and its clean-up run to completion."""
    import signal
    import threading
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    pending = []
    saved = {}
    for sig in (signal.SIGINT, signal.SIGTERM):
        saved[sig] = signal.signal(sig, lambda signum, frame: pending.append(signum))
    try:
        yield
    finally:
        for sig, handler in saved.items():
            signal.signal(sig, handler)
        for sig in pending[:1]:
            handler = saved[sig]
            if callable(handler):
                handler(sig, None)
            elif handler == signal.SIG_DFL:
                os.kill(os.getpid(), sig)


def _publish(tmp: str, folder: str) -> None:
    """Put the finished ``tmp`` at ``folder``, deleting what ``folder`` held before. One atomic
    swap where the system has one (a kill at any moment leaves the old or the new content at
    ``folder``); else two renames, undone by ``clean_stale`` if the run dies between them."""
    import secrets
    if not os.path.lexists(folder):
        os.rename(tmp, folder)
        return
    if _exchange(tmp, folder):
        _remove(tmp)                                  # now the previous content
        return
    parent, name = os.path.split(folder)
    old = os.path.join(parent, f".{name}.old-{secrets.token_hex(4)}")
    fd = _lock(folder)
    try:
        os.rename(folder, old)
        try:
            os.rename(tmp, folder)
        except BaseException:
            os.rename(old, folder)
            raise
    finally:
        _unlock(fd)
    _remove(old)


def _remove(path: str) -> None:
    """Delete a folder tree or a file, as far as possible."""
    import shutil
    if os.path.isdir(path) and not os.path.islink(path):
        shutil.rmtree(path, ignore_errors=True)
    else:
        with contextlib.suppress(OSError):
            os.remove(path)


def _mode_of(folder: str, default: int) -> int:
    """The permission bits of the existing folder ``folder``, else ``default``."""
    import stat
    try:
        st = os.stat(folder)
    except OSError:
        return default
    return stat.S_IMODE(st.st_mode) if stat.S_ISDIR(st.st_mode) else default


def _created_parents(folder: str) -> list:
    """The missing ancestors of ``folder``, outermost first."""
    missing = []
    parent = os.path.dirname(folder)
    while parent and not os.path.lexists(parent):
        missing.append(parent)
        up = os.path.dirname(parent)
        if up == parent:
            break
        parent = up
    return missing[::-1]


@contextlib.contextmanager
def staged_folder(folder, *, check=None):
    """Write a folder as a unit: yields a temporary sibling ``.NAME.tmp-XXXXXXXX`` to fill; on
    success it replaces ``folder`` whole (with one atomic swap on Linux), on any error or
    interrupt it is deleted, so ``folder`` holds its previous content, all of it, or the new.

    ``check(folder)`` (raising when the existing ``folder`` must not be replaced) runs before
    anything is created and again right before publishing. Stale siblings of killed runs are
    removed first (``clean_stale``). Missing parents are created, and removed again on failure."""
    folder = os.path.realpath(os.path.abspath(os.fspath(folder)))
    parent, name = os.path.split(folder)
    if check is not None and os.path.lexists(folder):
        check(folder)
    created = _created_parents(folder)
    tmp = lock = None
    try:
        os.makedirs(parent, exist_ok=True)
        clean_stale(folder)
        tmp = tempfile.mkdtemp(prefix=f".{name}.tmp-", dir=parent)
        lock = _lock(tmp)
        yield tmp
        # mkdtemp makes 0700: the folder gets the rights of the one it replaces (a private
        # --out stays private), else the normal ones
        os.chmod(tmp, _mode_of(folder, 0o777 & ~_umask()))
        with _signals_deferred():
            if check is not None and os.path.lexists(folder):
                check(folder)
            _publish(tmp, folder)
            tmp = None
    except BaseException:
        with _signals_deferred():
            if tmp is not None:
                _remove(tmp)
            for path in reversed(created):
                with contextlib.suppress(OSError):
                    os.rmdir(path)                   # only if empty: never someone else's files
        raise
    finally:
        _unlock(lock)


def check_regular_file(path, what: str) -> str:
    """``path`` (as a str) when it names a regular file (through symlinks); else ``DataError``
    naming it, ``what`` was expected and what is there instead: nothing, a directory, a device
    (``/dev/zero`` would never end), a FIFO (would wait for a writer), a socket, a symlink loop.
    One ``stat``: nothing is opened. A name starting with ``-`` is a file like any other."""
    import errno
    import stat

    from .errors import DataError

    path = os.fspath(path)
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        raise DataError(f"{path}: expected {what}, found nothing (file not found)") from None
    except OSError as e:
        found = {errno.ELOOP: "a symlink loop", errno.ENOTDIR: "a path through a file",
                 errno.EACCES: "a path it may not read", errno.ENAMETOOLONG: "too long a name"}
        raise DataError(f"{path}: expected {what}, found "
                        f"{found.get(e.errno, e.strerror or type(e).__name__)}") from None
    if stat.S_ISREG(mode):
        return path
    raise DataError(f"{path}: expected {what}, found {file_kind(mode)}")


def file_kind(mode: int) -> str:
    """What a ``stat`` mode that is not a regular file names: "a directory", "a character
    device", "a block device", "a FIFO (named pipe)", "a socket" or "a special file"."""
    import stat
    kinds = ((stat.S_ISDIR, "a directory"), (stat.S_ISCHR, "a character device"),
             (stat.S_ISBLK, "a block device"), (stat.S_ISFIFO, "a FIFO (named pipe)"),
             (stat.S_ISSOCK, "a socket"))
    return next((name for test, name in kinds if test(mode)), "a special file")
