"""Progress: a tqdm bar on a terminal, a few plain lines elsewhere (CI, ``2> log``, a notebook
runner), nothing with ``MRD_PROGRESS=0`` or ``CI``."""
from __future__ import annotations

import io
import os
import re
import subprocess
import sys

import numpy as np

from mrdlib import progress

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
LINE = re.compile(r"mrd: render: (\d+)/900 frame \((\d+)%\), \d+\.\d s")


class Terminal(io.StringIO):
    def isatty(self):
        return True


def test_a_log_gets_a_line_at_each_quarter(monkeypatch):
    log = io.StringIO()
    monkeypatch.setattr(sys, "stderr", log)
    monkeypatch.delenv("CI", raising=False)
    monkeypatch.delenv("MRD_PROGRESS", raising=False)
    bar = progress.track(range(900), None, desc="render", unit="frame")
    assert isinstance(bar, progress.PlainProgress)
    assert list(bar) == list(range(900))
    text = log.getvalue()
    assert "\r" not in text
    found = [LINE.fullmatch(line).groups() for line in text.splitlines()]
    assert found == [("225", "25"), ("450", "50"), ("675", "75"), ("900", "100")]


def test_unknown_length_and_postfix_give_one_line_at_the_end(monkeypatch):
    log = io.StringIO()
    monkeypatch.setattr(sys, "stderr", log)
    bar = progress.track(iter(range(7)), True, desc="encode", unit="frame")
    bar.set_postfix(loss="0.5000")
    assert sum(1 for _ in bar) == 7
    assert re.fullmatch(r"mrd: encode: 7 frame, \d+\.\d s, loss=0\.5000\n", log.getvalue())


def test_resumed_training_counts_from_its_start(monkeypatch):
    log = io.StringIO()
    monkeypatch.setattr(sys, "stderr", log)
    bar = progress.track(range(6, 8), True, desc="train", initial=6, total=8)
    assert list(bar) == [6, 7]
    assert [line.split(",")[0] for line in log.getvalue().splitlines()] == \
        ["mrd: train: 8/8 it (100%)"]


def test_a_terminal_gets_a_tqdm_bar_and_off_means_off(monkeypatch):
    from tqdm.auto import tqdm
    monkeypatch.setattr(sys, "stderr", Terminal())
    bar = progress.track(range(3), True, desc="render")
    assert isinstance(bar, tqdm)
    bar.close()
    r = range(3)
    assert progress.track(r, False) is r
    monkeypatch.setenv("MRD_PROGRESS", "0")
    assert progress.track(r, None) is r


def test_a_long_render_into_a_log_writes_a_few_plain_lines(tmp_path):
    """End to end: `mrd render` of 400 frames (a progress bar is due) with stderr into a file."""
    from mrdlib.export import write_aistpp_pickle
    from mrdlib.motion import Motion
    rng = np.random.default_rng(0)
    m = Motion(rng.normal(0, 0.1, (400, 24, 3)), np.tile([0.0, 0.9, 0.0], (400, 1)), 30.0)
    motion = write_aistpp_pickle(tmp_path / "m.pkl", m)
    env = {k: v for k, v in os.environ.items() if k not in ("CI", "MRD_PROGRESS")}
    with open(tmp_path / "log", "w") as log:
        r = subprocess.run([sys.executable, "-m", "mrdlib", "render", str(motion), "--out",
                            str(tmp_path / "x.mp4"), "--width", "32", "--height", "24"],
                           cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=log, timeout=300)
    text = (tmp_path / "log").read_text()
    assert r.returncode == 0, text
    assert "\r" not in text
    lines = text.splitlines()
    assert [re.sub(r", \d+\.\d s$", "", line) for line in lines] == [
        "mrd: render: 100/400 frame (25%)", "mrd: render: 200/400 frame (50%)",
        "mrd: render: 300/400 frame (75%)", "mrd: render: 400/400 frame (100%)"], text
