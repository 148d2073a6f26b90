"""Hygiene of the stored notebooks (they are a product: lecturers open them without running)."""
import glob
import json
import os
import re
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
NOTEBOOKS = sorted(glob.glob(os.path.join(ROOT, "notebooks", "[0-9][0-9]_*.ipynb")))
SOURCES = sorted(glob.glob(os.path.join(ROOT, "notebooks", "src", "[0-9][0-9]_*.py")))
MAX_BYTES = 2_500_000
KNOWN_MARKERS = {"NBVAL_IGNORE_OUTPUT", "NBVAL_SKIP", "NBVAL_CHECK_OUTPUT",
                 "NBVAL_RAISES_EXCEPTION"}
HEADINGS = ["## Learning objectives", "## Prerequisites", "## Setup", "## Exercise", "## Summary",
            "## What's next", "## References"]


def ids(paths):
    return [os.path.basename(p) for p in paths]


def test_every_source_has_a_notebook_and_back():
    assert SOURCES, "no notebook sources in notebooks/src"
    built = {os.path.basename(p)[:-6] for p in NOTEBOOKS}
    src = {os.path.basename(p)[:-3] for p in SOURCES}
    assert built == src


@pytest.mark.parametrize("path", NOTEBOOKS, ids=ids(NOTEBOOKS))
def test_notebook_hygiene(path):
    nb = json.load(open(path))
    assert nb["metadata"]["kernelspec"]["name"] == "python3"
    assert "widgets" not in nb["metadata"], "widget state saved in metadata"
    assert os.path.getsize(path) <= MAX_BYTES, "notebook over its size budget"
    code = [c for c in nb["cells"] if c["cell_type"] == "code"]
    counts = [c["execution_count"] for c in code]
    assert all(isinstance(n, int) for n in counts), "a code cell was not executed"
    assert counts == list(range(1, len(code) + 1)), "execution counts out of order"
    for c in code:
        src = "".join(c["source"])
        for marker in re.findall(r"#\s*(NBVAL_\w+)", src):
            assert marker in KNOWN_MARKERS, f"unknown marker {marker}"
        for out in c.get("outputs", []):
            assert out["output_type"] != "error", f"stored error output in: {src[:60]}"
            if out.get("name") == "stderr":
                pytest.fail(f"stderr (warning or progress bar) stored in: {src[:60]}")
        # the kernel splits printing into chunks by timing; the build joins consecutive ones,
        # so the stored layout is the same on every build
        outs = c.get("outputs", [])
        for a, b in zip(outs, outs[1:]):
            assert not (a["output_type"] == b["output_type"] == "stream"
                        and a["name"] == b["name"]), f"split stream output stored in: {src[:60]}"
    markdown = "\n".join("".join(c["source"]) for c in nb["cells"] if c["cell_type"] == "markdown")
    assert markdown.lstrip().startswith("# "), "first cell must be the title"
    positions = [markdown.find(h) for h in HEADINGS]
    missing = [h for h, p in zip(HEADINGS, positions) if p < 0]
    assert not missing, f"template headings missing: {missing}"
    assert positions == sorted(positions), "template headings out of order"
    setup = [c for c in code if "setup_notebook(" in "".join(c["source"])]
    assert setup, "no Setup cell calling mrdlib.setup_notebook()"
    assert any(o.get("output_type") == "display_data" and "image/png" in o.get("data", {})
               for c in code for o in c.get("outputs", [])), "no stored PNG figure"


def test_stored_notebooks_match_their_sources():
    r = subprocess.run([sys.executable, os.path.join(ROOT, "tools", "nbtool.py"), "check"],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr


#: Lecture figures: every stored PNG is written at this resolution or finer (its pHYs chunk).
MIN_STORED_DPI = 150


def stored_png_dpis(nb: dict) -> list:
    """(cell index, dpi or None) of every image/png output of a notebook."""
    import base64
    import io

    from PIL import Image
    out = []
    for i, cell in enumerate(nb["cells"]):
        for o in cell.get("outputs", []):
            png = o.get("data", {}).get("image/png")
            if png:
                im = Image.open(io.BytesIO(base64.b64decode(png)))
                dpi = im.info.get("dpi")
                out.append((i, None if dpi is None else float(min(dpi))))
    return out


def low_resolution_figures(nb: dict, name: str) -> list:
    """One line per stored PNG of ``nb`` under MIN_STORED_DPI (or without a resolution)."""
    # pHYs stores pixels per metre: 150 dpi reads back as 149.9994
    return [f"{name} cell {i}: {dpi} dpi" for i, dpi in stored_png_dpis(nb)
            if dpi is None or dpi < MIN_STORED_DPI - 0.01]


def test_stored_figures_are_lecture_resolution():
    low = [p for path in NOTEBOOKS
           for p in low_resolution_figures(json.load(open(path)), os.path.basename(path))]
    assert not low, low


def test_the_dpi_check_sees_a_low_resolution_figure():
    import base64
    import io

    from PIL import Image

    def notebook(dpi):
        buf = io.BytesIO()
        Image.new("RGB", (8, 8)).save(buf, format="PNG", dpi=(dpi, dpi))
        return {"cells": [{"outputs": [{"data": {"image/png": base64.b64encode(buf.getvalue())
                                                 .decode()}}]}]}

    assert stored_png_dpis(notebook(90)) == [(0, pytest.approx(90, abs=0.01))]
    assert len(low_resolution_figures(notebook(90), "nb")) == 1
    assert low_resolution_figures(notebook(MIN_STORED_DPI), "nb") == []
