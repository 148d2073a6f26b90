"""Build, check and list the course notebooks.

Each notebook's source is ``notebooks/src/NN_name.py`` (jupytext percent format); the product is
``notebooks/NN_name.ipynb`` with stored outputs, produced in the ``tiny`` profile::

    python tools/nbtool.py build            # every notebook
    python tools/nbtool.py build 02 05      # some
    python tools/nbtool.py check            # each .ipynb's cells equal its source (no hand edits)

``build`` = jupytext -> execute in place (nbclient, cwd notebooks/) -> ``nbstripout --keep-output
--keep-count`` -> atomic write. Strict nbval in CI then proves the stored outputs are fresh.
"""
from __future__ import annotations

import argparse
import glob
import os
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
NB_DIR = os.path.join(ROOT, "notebooks")
SRC_DIR = os.path.join(NB_DIR, "src")
KERNELSPEC = {"display_name": "Python 3 (ipykernel)", "language": "python", "name": "python3"}
CELL_TIMEOUT_S = 600


def sources(selection=()):
    paths = sorted(glob.glob(os.path.join(SRC_DIR, "[0-9][0-9]_*.py")))
    if selection:
        paths = [p for p in paths if os.path.basename(p)[:2] in selection
                 or os.path.basename(p) in selection]
    return paths


def target_of(src: str) -> str:
    return os.path.join(NB_DIR, os.path.basename(src)[:-3] + ".ipynb")


def to_notebook(src: str):
    import jupytext
    nb = jupytext.read(src, fmt="py:percent")
    nb.metadata = {"kernelspec": dict(KERNELSPEC),
                   "language_info": {"name": "python"}}
    for cell in nb.cells:
        cell.metadata = {k: v for k, v in cell.metadata.items() if k in ("tags",)}
    return nb


def merge_adjacent_streams(nb) -> None:
    """Join each run of consecutive stream outputs of one name (stdout, stderr) into one output,
    in place. The kernel splits a cell's printing into chunks by timing, so without this the
    stored layout changes from build to build; the text, and its order around figures, stay."""
    for cell in nb.cells:
        merged = []
        for out in cell.get("outputs", []):
            prev = merged[-1] if merged else None
            if (out.get("output_type") == "stream" and prev is not None
                    and prev.get("output_type") == "stream" and prev.get("name") == out["name"]):
                prev["text"] = "".join(prev["text"]) + "".join(out["text"])
            else:
                merged.append(out)
        if "outputs" in cell:
            cell["outputs"] = merged


def build(src: str) -> float:
    import nbformat
    from nbclient import NotebookClient
    from nbstripout import strip_output

    nb = to_notebook(src)
    env_backup = dict(os.environ)
    os.environ.update({"MRD_PROFILE": "tiny", "MRD_PROGRESS": "0", "PYTHONHASHSEED": "0"})
    os.environ.pop("MPLBACKEND", None)
    t0 = time.time()
    try:
        NotebookClient(nb, timeout=CELL_TIMEOUT_S, kernel_name="python3",
                       resources={"metadata": {"path": NB_DIR}}).execute()
    finally:
        os.environ.clear()
        os.environ.update(env_backup)
    seconds = time.time() - t0
    nb = strip_output(nb, keep_output=True, keep_count=True, keep_id=False)
    merge_adjacent_streams(nb)
    for cell in nb.cells:  # execution timestamps would change on every build
        cell.metadata = {k: v for k, v in cell.metadata.items() if k in ("tags",)}
    nb.metadata = {"kernelspec": dict(KERNELSPEC), "language_info": {"name": "python"}}
    sys.path.insert(0, ROOT)
    from mrdlib.io_utils import atomic_write_text
    atomic_write_text(target_of(src), nbformat.writes(nb) + "\n")
    return seconds


def check(src: str) -> list[str]:
    """Problems of the stored notebook of ``src`` (empty when it matches its source)."""
    import nbformat
    target = target_of(src)
    if not os.path.exists(target):
        return [f"{target}: missing (run python tools/nbtool.py build)"]
    stored = nbformat.read(target, as_version=4)
    fresh = to_notebook(src)
    a = [(c.cell_type, c.source) for c in stored.cells]
    b = [(c.cell_type, c.source) for c in fresh.cells]
    if a != b:
        return [f"{target}: cells differ from {os.path.relpath(src, ROOT)} (rebuild it)"]
    return []


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("command", choices=["build", "check", "list"])
    p.add_argument("which", nargs="*", help="notebook numbers (02) or source file names")
    args = p.parse_args(argv)
    srcs = sources(args.which)
    if not srcs:
        print("no notebook sources matched", args.which, file=sys.stderr)
        return 2
    if args.command == "list":
        for s in srcs:
            print(os.path.relpath(s, ROOT), "->", os.path.relpath(target_of(s), ROOT))
        return 0
    if args.command == "check":
        problems = [msg for s in srcs for msg in check(s)]
        for msg in problems:
            print(msg)
        return 1 if problems else 0
    for s in srcs:
        print(f"building {os.path.basename(target_of(s))} ...", flush=True)
        print(f"  done in {build(s):.1f} s", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
