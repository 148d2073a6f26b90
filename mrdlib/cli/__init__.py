"""The ``mrd`` command line (also ``python -m mrdlib``).

    mrd info                         versions, rendering backend, data found
    mrd demo [--music F] [--out D]   the main job (train/load, dance, video, metrics)
    mrd generate MUSIC --out DIR     dance for a music file
    mrd render MOTION --out FILE     a video/GIF/PNG of a motion file
    mrd evaluate                     the metrics table on the stub benchmark
    mrd train contrastive|diffusion  train a course model (--profile paper --data DIR)
    mrd build-model                  assemble a model folder for `mrd generate --model`
"""
from __future__ import annotations

import argparse
import contextlib
import importlib
import os
import sys

from ..errors import MrdError

EPILOG = """examples:
  mrd info
  mrd demo --out mrd_out
  mrd demo --music song.mp3 --out mrd_out
  mrd render data_stubs/aistpp_real/motions/gBR_sBM_cAll_d04_mBR2_ch08.pkl --out dancer.mp4
  mrd train contrastive --profile tiny
  mrd train contrastive --data AIST++_or_FineDance_DIR --out runs/c
  mrd train diffusion --data DIR --contrastive runs/c --out runs/d --model-out runs/m
  mrd generate song.wav --model runs/m --out dance/
"""

#: The command table: (module of mrdlib.cli, function adding its parser, parent command or None).
#: Parsers import nothing heavy (torch, librosa, the renderer load when a command runs), and an
#: import error is a bug to see, not a command to drop.
COMMANDS = (
    ("render", "add_render_parser", None),
    ("generate", "add_pipeline_parsers", None),
    ("evaluate", "add_evaluate_parser", None),
    ("build_model", "add_build_model_parser", None),
    ("train_contrastive", "add_train_contrastive_parser", "train"),
    ("train_diffusion", "add_train_diffusion_parser", "train"),
)


def default_data_dir() -> str:
    """``$MRD_DATA`` or the repository's ``data_stubs``."""
    env = os.environ.get("MRD_DATA")
    if env:
        return env
    here = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    return os.path.join(here, "data_stubs")


def cmd_info(args) -> int:
    import platform
    from importlib import metadata
    lines = [f"mrdlib {__import__('mrdlib').__version__}  python {platform.python_version()}  "
             f"{platform.system()} {platform.machine()}"]
    # The backend first: importing pyrender/OpenGL before it would fix PyOpenGL's platform.
    try:
        from .. import render
        backend_line = f"rendering backend: {render.backend()}"
    except Exception as e:
        backend_line = f"rendering backend: unavailable ({type(e).__name__}: {e})"
    for dist in ("numpy", "scipy", "torch", "librosa", "networkx", "matplotlib", "pyrender",
                 "trimesh", "PyOpenGL", "imageio-ffmpeg", "accelerate"):
        try:
            lines.append(f"  {dist:15s} {metadata.version(dist)}")
        except metadata.PackageNotFoundError:  # an optional part missing is information
            lines.append(f"  {dist:15s} not installed")
    lines.append(backend_line)
    data = default_data_dir()
    lines.append(f"data: {data}" + ("" if os.path.isdir(data) else " (missing)"))
    for sub, pattern in (("aistpp/motions", ".pkl"), ("aistpp_real/motions", ".pkl"),
                         ("finedance/motion", ".npy"), ("aistpp/wav", ".wav")):
        folder = os.path.join(data, sub)
        if os.path.isdir(folder):
            n = sum(f.endswith(pattern) for f in os.listdir(folder))
            lines.append(f"  {sub}: {n} files")
    from ..profiles import current_name
    lines.append(f"profile: {current_name()}  cache: {_cache_dir()}")
    print("\n".join(lines))
    return 0


def _cache_dir() -> str:
    try:
        from ..course.zoo import cache_dir
        return str(cache_dir())
    except Exception:
        return os.environ.get("MRD_CACHE", os.path.expanduser("~/.cache/mrdlib"))


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="mrd", description="MotionRAG-Diff course toolkit",
                                epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    info = sub.add_parser("info", help="versions, rendering backend, data found")
    info.set_defaults(func=cmd_info)
    parents = {"train": sub.add_parser("train", help="train a course model").add_subparsers(
        dest="model", metavar="MODEL", required=True)}
    for module, add_parser, parent in COMMANDS:
        mod = importlib.import_module(f"{__name__}.{module}")
        getattr(mod, add_parser)(parents[parent] if parent else sub)
    return p


def _one_line(text: str) -> str:
    """A message on one line (an ffmpeg log inside an error has several)."""
    return " | ".join(line.strip() for line in str(text).splitlines() if line.strip())


def _raise_interrupt(signum, frame):
    """SIGTERM handler: stop the command as Ctrl-C does (same cleanup, same message)."""
    raise KeyboardInterrupt


def _sigterm_as_interrupt():
    """Install ``_raise_interrupt`` for SIGTERM; returns the previous handler (None off the main
    thread, where Python cannot set handlers)."""
    import signal
    import threading
    if threading.current_thread() is not threading.main_thread():
        return None
    previous = signal.getsignal(signal.SIGTERM)
    signal.signal(signal.SIGTERM, _raise_interrupt)
    return signal.SIG_DFL if previous is None else previous     # None: set outside Python


#: glibc's mmap threshold, fixed (bytes): arrays larger than this live in their own mappings and
#: go back to the system when freed. glibc otherwise raises the threshold after each large free,
#: so a long song's freed arrays stay in the heap, fragmented, and the resident size keeps what
#: each stage once needed (measured: 12.5 -> 7.9 MiB of peak per extra minute of music).
MMAP_THRESHOLD = 128 * 1024


def bound_heap_growth() -> bool:
    """Fix glibc's mmap and trim thresholds at ``MMAP_THRESHOLD`` (``mallopt``); False where
    the C library is not glibc (nothing changes there)."""
    import ctypes
    import ctypes.util
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3
    return bool(mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD)) and \
        bool(mallopt(M_TRIM_THRESHOLD, MMAP_THRESHOLD))


#: The cyclic garbage collector's first-generation threshold while a command runs (Python's
#: default is 700 allocations). A command imports torch, librosa, scipy and pyrender: about a
#: million long-lived objects, which the default threshold has the collector traverse over and
#: over, finding nothing to free (measured: 0.6 of the 5 CPU-s of a 3 s `mrd generate`). At 10,000
#: it runs 14x less often; cyclic garbage waits for at most that many allocations.
GC_THRESHOLD = 10_000


@contextlib.contextmanager
def fewer_collections(threshold: int = GC_THRESHOLD):
    """Raise the collector's first threshold to ``threshold`` (never lower it) for the block;
    the previous thresholds come back afterwards (``main`` runs in-process in tests)."""
    import gc
    before = gc.get_threshold()
    gc.set_threshold(max(before[0], threshold), *before[1:])
    try:
        yield
    finally:
        gc.set_threshold(*before)


_EXIT: dict = {}         # "freeze": the atexit hook is registered


def cheap_exit() -> None:
    """Have ``gc.freeze()`` run at interpreter exit (once per process, whoever calls ``main``).

    Python's shutdown runs the cyclic collector while it tears the modules down, over every
    object torch, librosa, scipy and pyrender made (measured: 0.7-1 CPU-s after a 3 s `mrd
    generate` had written its files); frozen objects are left out of it. Every ``atexit``
    handler still runs and the modules are still torn down; only objects in reference cycles
    are no longer collected then, just before the process ends (the outputs are written and
    closed before)."""
    if not _EXIT.get("freeze"):
        import atexit
        import gc
        atexit.register(gc.freeze)
        _EXIT["freeze"] = True


#: Commands that do not read or write the model cache (``$MRD_CACHE``).
NO_CACHE = ("info", "render")


def check_cache_env() -> None:
    """MrdError naming ``MRD_CACHE`` unless it is unset, a folder, or a path whose nearest
    existing part is a folder (the cache is created there). Creates nothing."""
    value = os.environ.get("MRD_CACHE")
    if not value:
        return
    existing = os.path.abspath(os.path.expanduser(value))
    while not os.path.exists(existing) and os.path.dirname(existing) != existing:
        existing = os.path.dirname(existing)
    if not os.path.isdir(existing):
        where = "" if existing == os.path.abspath(os.path.expanduser(value)) else f" at {existing}"
        raise MrdError(f"MRD_CACHE={value}: expected a folder for mrdlib's cache of models and "
                       f"data, found a file{where}")


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    bound_heap_growth()
    cheap_exit()
    previous = _sigterm_as_interrupt()
    try:
        if args.command not in NO_CACHE:
            check_cache_env()
        with fewer_collections():
            return int(args.func(args) or 0)
    except MrdError as e:
        print(f"mrd: error: {_one_line(e)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("mrd: interrupted (nothing half-written was left behind)", file=sys.stderr)
        return 130
    except OSError as e:        # the last resort: commands name their files themselves
        from .args import os_error_text
        print(f"mrd: error: {_one_line(os_error_text(e))}", file=sys.stderr)
        return 2
    finally:
        if previous is not None:
            import signal
            signal.signal(signal.SIGTERM, previous)
