"""What an ``mrd`` command pays before it does its work: the modules its parsers import, the models
``mrd generate`` loads, the data files the model keys read, and the process settings the command
runs under (``benchmarks/startup.py`` measures the CPU time; nothing here is timed)."""
from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
HEAVY = ("torch", "librosa", "scipy", "numba", "pyrender", "OpenGL", "trimesh", "networkx",
         "matplotlib", "pyglet")


def _python(code: str, timeout: int = 300) -> dict:
    """Run ``code`` in a fresh interpreter; the JSON it prints on its last line."""
    env = dict(os.environ, MRD_PROGRESS="0")
    env.pop("OMP_WAIT_POLICY", None)
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True,
                       text=True, timeout=timeout)
    assert r.returncode == 0, r.stderr[-3000:]
    return json.loads(r.stdout.strip().splitlines()[-1])


PARSE_ONLY = """
import contextlib, io, json, sys
from mrdlib.cli import build_parser
parser = build_parser()
for argv in (["--help"], ["generate", "--help"], ["render", "--help"], ["evaluate", "--help"],
             ["train", "diffusion", "--help"], ["build-model", "--help"], ["demo", "--help"]):
    with contextlib.redirect_stdout(io.StringIO()):
        try:
            parser.parse_args(argv)
        except SystemExit:
            pass
heavy = %r
print(json.dumps(sorted(m for m in sys.modules if m.split(".")[0] in heavy)))
"""


def test_every_parser_and_its_help_import_nothing_heavy():
    """``mrd --help``, ``mrd generate --help``, ...: the parsers are built and run without torch,
    librosa, scipy, numba or the renderer (the commands import them when they run)."""
    assert _python(PARSE_ONLY % (HEAVY,)) == []


STAGE1_GENERATE = """
import gc, json, os, sys
import numpy as np
import soundfile as sf

seen = {}


class WatchTorch:
    # notes the OpenMP wait policy in force when torch (and its OpenMP runtime) first loads
    def find_spec(self, name, path=None, target=None):
        if name == "torch" and "policy" not in seen:
            seen["policy"] = os.environ.get("OMP_WAIT_POLICY")
        return None


sys.meta_path.insert(0, WatchTorch())
from mrdlib.course import zoo


def refuse(*args, **kwargs):
    raise AssertionError("mrd generate --stage 1 loaded the diffusion model")


zoo.diffusion = refuse
from mrdlib.course import pipeline

original = pipeline.MotionRAGDiff.generate


def generate(self, *args, **kwargs):
    seen["gc_threshold"] = gc.get_threshold()[0]
    return original(self, *args, **kwargs)


pipeline.MotionRAGDiff.generate = generate
song, out = sys.argv[1], sys.argv[2]
t = np.arange(3 * 22050) / 22050
sf.write(song, (0.3 * np.sin(2 * np.pi * 220 * t) * (t % 0.5 < 0.05)).astype(np.float32), 22050)
before = gc.get_threshold()
from mrdlib.cli import main
seen["rc"] = main(["generate", song, "--out", out, "--stage", "1", "--no-video"])
seen["policy_after"] = os.environ.get("OMP_WAIT_POLICY")
seen["gc_restored"] = gc.get_threshold() == before
seen["files"] = sorted(os.listdir(out))
print(json.dumps(seen))
"""


def test_stage1_generate_skips_the_diffusion_model_and_runs_with_sleeping_threads(tmp_path):
    """``mrd generate --stage 1`` never loads (nor trains) the diffusion model; torch loads with
    ``OMP_WAIT_POLICY=PASSIVE`` (idle OpenMP threads sleep, they do not spin), and the command
    runs with a raised garbage-collector threshold; both settings are undone afterwards."""
    from mrdlib.cli import GC_THRESHOLD
    code = STAGE1_GENERATE.replace("sys.argv[1], sys.argv[2]",
                                   repr(str(tmp_path / "song.wav")) + ", "
                                   + repr(str(tmp_path / "out")))
    seen = _python(code)
    assert seen["rc"] == 0
    assert seen["policy"] == "PASSIVE" and seen["policy_after"] is None
    assert seen["gc_threshold"] >= GC_THRESHOLD and seen["gc_restored"]
    assert {"dance.bvh", "dance_aistpp.pkl", "contact_sheet.png"} <= set(seen["files"])


def test_passive_threads_keeps_a_users_policy_and_a_loaded_runtime(monkeypatch):
    from mrdlib.cli.generate import passive_threads
    monkeypatch.setenv("OMP_WAIT_POLICY", "ACTIVE")
    with passive_threads():
        assert os.environ["OMP_WAIT_POLICY"] == "ACTIVE"
    assert os.environ["OMP_WAIT_POLICY"] == "ACTIVE"
    monkeypatch.delenv("OMP_WAIT_POLICY")
    monkeypatch.setitem(sys.modules, "torch", sys.modules.get("torch", object()))
    with passive_threads():                 # torch's runtime read its settings already
        assert "OMP_WAIT_POLICY" not in os.environ


def test_fewer_collections_raises_the_threshold_for_the_command_only(monkeypatch):
    import gc

    from mrdlib import cli
    from mrdlib.cli import render as render_cli
    seen = []
    monkeypatch.setattr(render_cli, "render_command", lambda args: seen.append(gc.get_threshold()))
    before = gc.get_threshold()
    assert cli.main(["render", "m.pkl", "--out", "x.gif"]) == 0
    assert seen[0][0] == max(before[0], cli.GC_THRESHOLD) and seen[0][1:] == before[1:]
    assert gc.get_threshold() == before
    with cli.fewer_collections(threshold=1):     # never lowered
        assert gc.get_threshold() == before


# --- the model keys read the data summary, not the windows ---------------------------------------

@pytest.fixture()
def small_world(tmp_path, monkeypatch):
    from mrdlib.profiles import Profile, WorldConfig
    monkeypatch.setenv("MRD_CACHE", str(tmp_path / "cache"))
    return Profile.tiny().replace(world=WorldConfig(12, 3.0))


@pytest.fixture()
def window_loads(monkeypatch):
    """Count ``WindowSet.load`` calls (the real one still runs)."""
    from mrdlib.data.windows import WindowSet
    calls = []
    load = WindowSet.load.__func__

    def counted(cls, path):
        calls.append(os.path.basename(str(path)))
        return load(cls, path)

    monkeypatch.setattr(WindowSet, "load", classmethod(counted))
    return calls


def test_data_summary_stands_for_the_windows_and_is_checked(small_world, window_loads):
    from mrdlib.course import zoo
    data = zoo.contrastive_data(small_world)                   # made: the summary is written
    folder = zoo._data_entry(small_world, small_world.contrastive)
    assert (folder / zoo.DATA_SUMMARY).is_file() and window_loads == []
    summary = zoo.contrastive_data_summary(small_world)
    assert window_loads == []                                   # nothing read but the summary
    assert summary.window == data.train.window
    assert summary.fingerprints == {s: getattr(data, s).fingerprint() for s in zoo.DATA_SPLITS}
    # a split file that changed after the summary was written: the summary is not trusted
    st = (folder / "val.npz").stat()
    os.utime(folder / "val.npz", ns=(st.st_atime_ns, st.st_mtime_ns + 1_000_000))
    assert zoo.contrastive_data_summary(small_world) == summary
    assert sorted(window_loads) == ["test.npz", "train.npz", "val.npz"]
    window_loads.clear()
    assert zoo.contrastive_data_summary(small_world) == summary and window_loads == []
    for broken in ("{not json", json.dumps({"window": 1, "splits": {}})):   # rewritten too
        (folder / zoo.DATA_SUMMARY).write_text(broken)
        assert zoo.contrastive_data_summary(small_world) == summary
        assert len(window_loads) == 3
        window_loads.clear()
    (folder / zoo.DATA_SUMMARY).unlink()                        # an entry made before summaries
    assert zoo.contrastive_data_summary(small_world) == summary and len(window_loads) == 3
    assert (folder / zoo.DATA_SUMMARY).is_file()


def test_cached_models_load_without_reading_the_windows(small_world, window_loads):
    """Once trained, the contrastive and diffusion models come from the cache under the same keys
    without a window file being read (their keys take the fingerprints from the summary)."""
    import dataclasses

    from mrdlib.contrastive import ContrastiveConfig
    from mrdlib.course import zoo
    cfg = ContrastiveConfig.tiny().replace(train={"epochs": 1})
    prof = small_world.replace(contrastive=cfg, diffusion_train=dataclasses.replace(
        small_world.diffusion_train, steps=2))
    cm = zoo.contrastive(prof, progress=False)
    zoo.diffusion(prof, contrastive_model=cm, progress=False)
    entries = sorted(p.name for p in (zoo.cache_dir() / "models").iterdir())
    window_loads.clear()
    cm = zoo.contrastive(prof, progress=False)
    zoo.diffusion(prof, contrastive_model=cm, progress=False)
    assert window_loads == []
    assert sorted(p.name for p in (zoo.cache_dir() / "models").iterdir()) == entries


EXIT_CHECK = """
import atexit, gc, json, sys
atexit.register(lambda: print(json.dumps({"frozen": gc.get_freeze_count()})))  # runs last
from mrdlib import cli
from mrdlib.cli import render
render.render_command = lambda args: 0
assert cli.main(["render", "m.pkl", "--out", "x.gif"]) == 0
assert gc.get_freeze_count() == 0          # frozen only at exit, after the command
"""


def test_the_objects_are_frozen_at_exit_not_before():
    """``mrd`` freezes the collector's objects at exit, so Python's shutdown does not traverse
    them all again."""
    assert _python(EXIT_CHECK)["frozen"] > 1000
