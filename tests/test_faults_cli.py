"""Faults, second pass (issue 29, part C): the command line, rendering and outputs.

Errors that escaped as tracebacks are one line, exit 2; every MrdError type of the library maps to
one line; `mrd render` streams; the user's files (inputs inside --out, folders they made, a
private folder's rights) survive every run, and a killed run's temporary files are removed by the
next one; the metrics and write_video refuse values they cannot score or write."""
from __future__ import annotations

import errno
import importlib
import json
import os
import pkgutil
import re
import stat
import subprocess
import sys
import tempfile

import numpy as np
import pytest

import mrdlib
from mrdlib import io_utils
from mrdlib.cli import main
from mrdlib.errors import DataError, MrdError

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MOTIONS = os.path.join(ROOT, "data_stubs", "aistpp_real", "motions")


def _motion_file():
    return os.path.join(MOTIONS, sorted(f for f in os.listdir(MOTIONS) if f.endswith(".pkl"))[0])


def _error_line(err: str) -> str:
    assert "Traceback" not in err, err
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("mrd: error: "), err
    return lines[0]


@pytest.fixture
def quiet(monkeypatch):
    monkeypatch.setenv("MRD_PROGRESS", "0")


@pytest.fixture(scope="module")
def song(tmp_path_factory):
    from mrdlib.data.synth import make_song, write_wav
    path = tmp_path_factory.mktemp("song") / "song.wav"
    s = make_song("HO", 3.0, seed=1)
    write_wav(path, s.audio, s.sr)
    return str(path)


def _fake_set(folder, command="generate", files=None, folders=()):
    """A hand-made previous output of `mrd COMMAND` (its .mrd-output.json lists ``files``)."""
    from mrdlib.course.demo import OUTPUT_MARKER
    os.makedirs(folder, exist_ok=True)
    files = files or {"dance.bvh": b"old bvh", "dance.mp4": b"old video"}
    for name, data in files.items():
        os.makedirs(os.path.dirname(os.path.join(folder, name)) or folder, exist_ok=True)
        with open(os.path.join(folder, name), "wb") as f:
            f.write(data)
    for name in folders:
        os.makedirs(os.path.join(folder, name))
    with open(os.path.join(folder, OUTPUT_MARKER), "w") as f:
        json.dump({"command": command, "files": sorted(files) + [OUTPUT_MARKER]}, f)


def _snapshot(folder) -> dict:
    out = {}
    for root, dirs, files in os.walk(folder):
        for d in dirs:
            out[os.path.relpath(os.path.join(root, d), folder) + "/"] = None
        for f in files:
            p = os.path.join(root, f)
            out[os.path.relpath(p, folder)] = open(p, "rb").read()
    return out


# ---- 1. exceptions that escaped as tracebacks ----------------------------------------------------
def _all_error_types() -> list:
    """Every MrdError subclass of the library: each module that defines an exception class is
    imported first (found by its source: ``class X(...Error...)``)."""
    pattern = re.compile(r"^class \w+\([^)]*(Error|Missing)[^)]*\):", re.M)
    pkg = os.path.dirname(mrdlib.__file__)
    for info in pkgutil.walk_packages(mrdlib.__path__, "mrdlib."):
        rel = info.name.split(".")[1:]
        path = os.path.join(pkg, *rel) + (os.sep + "__init__.py" if info.ispkg else ".py")
        if os.path.isfile(path) and pattern.search(open(path, encoding="utf-8").read()):
            importlib.import_module(info.name)
    seen, todo = [], [MrdError]
    while todo:
        cls = todo.pop()
        seen.append(cls)
        todo += cls.__subclasses__()
    return sorted(set(seen), key=lambda c: f"{c.__module__}.{c.__qualname__}")


def test_every_library_error_type_is_one_line_and_exit_2(monkeypatch, capsys):
    from mrdlib.cli import render as render_cli
    types = _all_error_types()
    names = {c.__name__ for c in types}
    assert {"MrdError", "DataError", "UnsafePickleError", "AudioError", "ModelError",
            "SynthesiserMissing"} <= names, names
    for cls in types:
        def fail(args, cls=cls):
            raise cls(f"x.pkl: expected {cls.__name__}, found\nline two\n")
        monkeypatch.setattr(render_cli, "render_command", fail)
        assert main(["render", "m.pkl", "--out", "x.gif"]) == 2, cls
        assert capsys.readouterr().err == \
            f"mrd: error: x.pkl: expected {cls.__name__}, found | line two\n", cls


def test_save_safetensors_past_the_file_size_limit_is_an_os_error(tmp_path):
    """`ulimit -f` (a full disk fails the same way): safetensors' own error, which is not an
    OSError, becomes one naming the file; no temporary file is left."""
    code = f"""
import os, resource, signal, torch
from mrdlib.io_utils import save_safetensors
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
resource.setrlimit(resource.RLIMIT_FSIZE, (4096, 4096))
try:
    save_safetensors({str(tmp_path / 'w.safetensors')!r}, {{"w": torch.zeros(100000)}})
except OSError as e:
    print(type(e).__name__, e.errno, e.filename, sorted(os.listdir({str(tmp_path)!r})))
"""
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT,
                       env={**os.environ, "PYTHONPATH": ROOT}, timeout=120)
    assert r.stdout == f"OSError {errno.EFBIG} {tmp_path / 'w.safetensors'} []\n", r.stderr


def test_a_full_disk_while_the_model_is_saved(tmp_path):
    """`mrd demo` on a 1 MB tmpfs: the model's safetensors do not fit (a real SafetensorError)."""
    disk = tmp_path / "disk"
    disk.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=1m", "tmpfs", str(disk)],
                       capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip(f"a tmpfs cannot be mounted here ({r.stderr.strip()})")
    try:
        r = subprocess.run([sys.executable, "-m", "mrdlib", "demo", "--out", str(disk / "out"),
                            "--no-video", "--eval-songs", "2"], capture_output=True, text=True,
                           cwd=ROOT, env={**os.environ, "MRD_PROGRESS": "0"}, timeout=600)
        assert r.returncode == 2, r.stderr
        assert _error_line(r.stderr) == (f"mrd: error: {disk / 'out' / 'model'}: cannot write "
                                         f"the model folder (No space left on device)")
        assert os.listdir(disk) == []
    finally:
        subprocess.run(["umount", "-l", str(disk)], check=False)


def test_sample_steps_above_T_are_refused_before_stage_1(song, tmp_path, monkeypatch, capsys,
                                                         quiet):
    import mrdlib.graph.stage1 as stage1_module

    def no_stage1(*a, **k):
        raise AssertionError("stage 1 ran")
    monkeypatch.setattr(stage1_module, "stage1", no_stage1)
    assert main(["generate", song, "--out", str(tmp_path / "o"), "--sample-steps", "1001"]) == 2
    assert _error_line(capsys.readouterr().err) == (
        "mrd: error: --sample-steps 1001: expected at most the 1000 diffusion steps (T) the "
        "course model was trained with, found 1001")
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("option,value,expected", [
    ("--fps", "1e9", "0 or a frame rate in (0, 240]"),
    ("--fps", "241", "0 or a frame rate in (0, 240]"),
    ("--fps", "inf", "0 or a frame rate in (0, 240]"),
    ("--width", "100000", "an integer from 1 to 7680"),
    ("--height", "7681", "an integer from 1 to 7680"),
])
def test_render_refuses_rates_and_sizes_it_cannot_draw(option, value, expected, capsys):
    with pytest.raises(SystemExit) as e:
        main(["render", "m.pkl", "--out", "x.mp4", option, value])
    assert e.value.code == 2
    assert capsys.readouterr().err.splitlines()[-1] == \
        f"mrd render: error: argument {option}: expected {expected}, found {value!r}"


def test_render_takes_the_highest_rate_and_size(tmp_path, quiet, capsys):
    from mrdlib.cli.render import frame_rate, pixels
    assert (frame_rate("240"), frame_rate("0"), pixels("7680"), pixels("1")) == (240, 0, 7680, 1)
    out = tmp_path / "x.gif"
    assert main(["render", _motion_file(), "--out", str(out), "--fps", "240", "--seconds",
                 "0.02", "--width", "32", "--height", "24"]) == 0
    assert "(5 frames at 240 fps" in capsys.readouterr().out and out.exists()


@pytest.mark.parametrize("below", [False, True])
def test_a_cache_variable_naming_a_file(tmp_path, monkeypatch, capsys, below):
    blocker = tmp_path / "passwd"
    blocker.write_text("root:x:0:0")
    value = str(blocker / "cache") if below else str(blocker)
    monkeypatch.setenv("MRD_CACHE", value)
    assert main(["evaluate", "--out", str(tmp_path / "e")]) == 2
    where = f" at {blocker}" if below else ""
    assert _error_line(capsys.readouterr().err) == (
        f"mrd: error: MRD_CACHE={value}: expected a folder for mrdlib's cache of models and "
        f"data, found a file{where}")
    assert blocker.read_text() == "root:x:0:0" and not (tmp_path / "e").exists()


def test_a_cache_folder_yet_to_be_made_is_fine(tmp_path, monkeypatch):
    from mrdlib.cli import check_cache_env
    monkeypatch.setenv("MRD_CACHE", str(tmp_path / "new" / "cache"))
    check_cache_env()
    assert not (tmp_path / "new").exists()


# ---- 2. `mrd render` streams ---------------------------------------------------------------------
def test_render_streams_its_frames(tmp_path, monkeypatch, quiet, capsys):
    from mrdlib import render
    from mrdlib.render.frames import FrameStream
    seen = {}
    real = render.write_video

    def spy(frames, path, *a, **k):
        seen["frames"] = frames
        return real(frames, path, *a, **k)

    def no_array(*a, **k):
        raise AssertionError("render_frames holds every frame")
    monkeypatch.setattr(render, "render_frames", no_array)
    monkeypatch.setattr(render, "write_video", spy)
    out = tmp_path / "x.mp4"
    assert main(["render", _motion_file(), "--out", str(out), "--seconds", "0.5", "--width",
                 "32", "--height", "24", "--view", "front,side"]) == 0
    assert isinstance(seen["frames"], FrameStream)
    assert seen["frames"].shape == (15, 24, 64, 3)
    assert render.video_info(out)["width"] == 64


# ---- 3. files lost or changed -------------------------------------------------------------------
def test_demo_refuses_music_inside_the_output_it_replaces(tmp_path, song, capsys, quiet):
    out = tmp_path / "out"
    music = out / "music.wav"
    _fake_set(out, "demo", {"music.wav": open(song, "rb").read(), "dance.bvh": b"old"})
    old = _snapshot(out)
    assert main(["demo", "--music", str(music), "--out", str(out), "--no-video"]) == 2
    assert _error_line(capsys.readouterr().err) == (
        f"mrd: error: --music {music}: expected an input outside the output folder {out}, which "
        f"the run replaces whole, found it inside; copy it elsewhere or choose another --out")
    assert _snapshot(out) == old
    from mrdlib.course.demo import demo
    with pytest.raises(MrdError, match=r"^music .*music\.wav: expected an input outside"):
        demo(str(out), music=str(music))
    assert _snapshot(out) == old


def test_generate_refuses_inputs_inside_out_and_out_inside_the_model(tmp_path, song, capsys,
                                                                     quiet):
    out = tmp_path / "out"
    _fake_set(out, files={"dance.bvh": b"old", "dance.mp4": b"old"})
    assert main(["generate", str(out / "dance.mp4"), "--out", str(out)]) == 2
    assert _error_line(capsys.readouterr().err).startswith(
        f"mrd: error: MUSIC {out / 'dance.mp4'}: expected an input outside the output folder")
    model = tmp_path / "model"
    model.mkdir()
    (model / "manifest.json").write_text("{}")
    assert main(["generate", song, "--model", str(model), "--out", str(model / "dance")]) == 2
    assert _error_line(capsys.readouterr().err) == (
        f"mrd: error: --out {model / 'dance'}: expected an output folder outside --model "
        f"{model}, found it inside (it would change the input folder); choose another --out")
    assert sorted(os.listdir(model)) == ["manifest.json"]


def test_a_folder_the_user_made_in_an_earlier_output_is_kept(tmp_path, song, capsys, quiet):
    out = tmp_path / "out"
    _fake_set(out, files={"dance.bvh": b"old", "sub/dance.mp4": b"old"},
              folders=["sub/notes", "mine"])
    old = _snapshot(out)
    assert main(["generate", song, "--out", str(out), "--stage", "1", "--no-video"]) == 2
    assert _error_line(capsys.readouterr().err) == (
        f"mrd: error: --out {out}: holds the folder mine/, which `mrd generate` did not write; "
        f"refusing to replace the folder (move it or choose another one)")
    os.rmdir(out / "mine")
    assert main(["generate", song, "--out", str(out), "--stage", "1", "--no-video"]) == 2
    assert "holds the folder sub/notes/," in capsys.readouterr().err
    os.rmdir(out / "sub" / "notes")
    del old["mine/"], old["sub/notes/"]
    assert _snapshot(out) == old
    assert main(["generate", song, "--out", str(out), "--stage", "1", "--no-video"]) == 0


@pytest.mark.parametrize("mode", [0o700, 0o750])
def test_the_output_folder_keeps_its_rights(tmp_path, song, capsys, quiet, mode):
    out = tmp_path / "private"
    out.mkdir()
    out.chmod(mode)
    for _ in range(2):                 # empty, then the previous output
        assert main(["generate", song, "--out", str(out), "--stage", "1", "--no-video"]) == 0
        assert stat.S_IMODE(os.stat(out).st_mode) == mode
    capsys.readouterr()
    new = tmp_path / "new"
    old_mask = os.umask(0o027)
    try:
        assert main(["generate", song, "--out", str(new), "--stage", "1", "--no-video"]) == 0
    finally:
        os.umask(old_mask)
    assert stat.S_IMODE(os.stat(new).st_mode) == 0o750


def _killed_writer(code: str, ready: str):
    """Start python ``code`` (which prints ``ready`` once its temporary files exist), SIGKILL it
    then."""
    proc = subprocess.Popen([sys.executable, "-c", code], cwd=ROOT, stdout=subprocess.PIPE,
                            text=True, env={**os.environ, "PYTHONPATH": ROOT})
    try:
        assert proc.stdout.readline().strip() == ready
    finally:
        proc.kill()
        proc.wait()


def test_a_killed_renders_temporary_files_are_removed_by_the_next_run(tmp_path, quiet):
    """A render killed while it encodes leaves its temporary video and work folder beside the
    output; the next render of that output removes them (a live run's are kept: locked)."""
    out = tmp_path / "dance.mp4"
    from mrdlib.render import write_video
    with io_utils.atomic_path(out) as live:                        # a live run's file
        _killed_writer(f"""
import numpy as np
from mrdlib.render import write_video
def frames():
    for k in range(10_000):
        if k == 5:
            print("writing", flush=True)
        yield np.zeros((16, 16, 3), np.uint8)
        if k >= 5:
            import time; time.sleep(1)
write_video(frames(), {str(out)!r}, 30, audio=np.zeros(44100), sr=44100)
""", "writing")
        left = sorted(set(os.listdir(tmp_path)) - {os.path.basename(live)})
        assert len(left) == 2 and all(n.startswith(".dance.mp4.tmp-") for n in left), left
        assert {os.path.isdir(tmp_path / n) for n in left} == {True, False}
        write_video(np.zeros((3, 16, 16, 3), np.uint8), out, 30)          # the next run
        assert sorted(os.listdir(tmp_path)) == sorted(["dance.mp4", os.path.basename(live)])
        open(live, "wb").write(b"live")
    assert os.listdir(tmp_path) == ["dance.mp4"]        # the live one was published
    assert open(out, "rb").read() == b"live"


def test_earlier_versions_work_folders_in_tmpdir_are_removed(tmp_path, monkeypatch):
    from mrdlib.render import video
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    stale = tmp_path / "mrd-video-abcd1234"
    stale.mkdir()
    (stale / "video.mp4").write_bytes(b"x")
    other = tmp_path / "mrd-video-not-ours"
    other.mkdir()
    video.write_video(np.zeros((2, 8, 8, 3), np.uint8), tmp_path / "o" / "x.mp4", 30)
    assert sorted(os.listdir(tmp_path)) == ["mrd-video-not-ours", "o"]
    assert os.listdir(tmp_path / "o") == ["x.mp4"]


def test_atomic_files_of_a_killed_run_are_removed_and_live_ones_kept(tmp_path):
    target = tmp_path / "w.npy"
    _killed_writer(f"""
from mrdlib.io_utils import atomic_path
with atomic_path({str(target)!r}) as tmp:
    open(tmp, "wb").write(b"half")
    print("writing", flush=True)
    import time; time.sleep(60)
""", "writing")
    (stale,) = os.listdir(tmp_path)
    assert stale.startswith(".w.npy.tmp-") and stale.endswith(".npy")
    other = tmp_path / ".x.npy.tmp-abcd1234.npy"        # another target's: not this run's
    other.write_bytes(b"x")
    with io_utils.atomic_path(target) as tmp:
        assert sorted(os.listdir(tmp_path)) == sorted([other.name, os.path.basename(tmp)])
        with io_utils.atomic_path(target) as tmp2:       # a second live writer
            assert os.path.exists(tmp) and tmp2 != tmp
            open(tmp2, "wb").write(b"second")
        open(tmp, "wb").write(b"first")
    assert sorted(os.listdir(tmp_path)) == sorted([other.name, "w.npy"])
    assert target.read_bytes() == b"first"


# ---- 5. bad values accepted without error --------------------------------------------------------
@pytest.mark.parametrize("value", [1e300, -1e300, 1e6])
def test_pfc_refuses_joints_far_from_the_origin(value):
    from mrdlib.metrics import pfc
    j = np.zeros((10, 24, 3))
    j[::2] = value
    with pytest.raises(DataError) as e:
        pfc(j)
    assert str(e.value) == (f"joints: expected joint positions within 100000 m of the origin, "
                            f"found {abs(value):g} m")
    j[::2] = 1e5
    assert np.isfinite(pfc(j))


@pytest.mark.parametrize("fps", [30, 60])
def test_quality_metrics_refuse_one_frame_dances(fps):
    from mrdlib.metrics import quality_metrics
    rng = np.random.default_rng(0)
    gt = [rng.normal(0, 0.3, (40, 24, 3)) for _ in range(3)]
    gen = [rng.normal(0, 0.3, (5, 24, 3)), rng.normal(0, 0.3, (1, 24, 3))]
    with pytest.raises(DataError) as e:
        quality_metrics(gen, gt, fps=fps, cache=None)
    assert str(e.value) == "generated[1]: expected at least 2 frames, found 1"
    with pytest.raises(DataError) as e:
        quality_metrics(gen[:1] * 2, gt, fps=fps, cache=None, max_frames=1)
    assert str(e.value) == "max_frames: expected None or an integer >= 2, found 1"


@pytest.mark.parametrize("audio,sr,message", [
    (np.array([0.0, np.nan, 0.1]), 44100,
     "write_video audio: expected finite values, found 1 NaN/inf entries of 3"),
    (np.full((4, 2), np.inf), 44100,
     "write_video audio: expected finite values, found 8 NaN/inf entries of 8"),
    (np.zeros(4), float("nan"), "write_video sr: expected a positive, finite sample rate in Hz, "
                                "found nan"),
    (np.zeros(4), 44100.5, "write_video sr: expected a whole number of Hz up to 768000, "
                           "found 44100.5"),
    (np.zeros(4, complex), 44100,
     "write_video audio: expected real samples (int or float), found dtype complex128"),
])
def test_write_video_refuses_bad_audio_before_any_frame(tmp_path, audio, sr, message):
    from mrdlib.render import write_video

    def frames():
        raise AssertionError("a frame was drawn")
        yield
    with pytest.raises(DataError) as e:
        write_video(frames(), tmp_path / "x.mp4", 30, audio=audio, sr=sr)
    assert str(e.value) == message
    assert os.listdir(tmp_path) == []


def test_a_full_disk_while_the_soundtrack_is_written(tmp_path):
    """`ulimit -f`: libsndfile's error (not an OSError) is an OSError naming the video."""
    out = tmp_path / "x.mp4"
    code = f"""
import os, resource, signal
import numpy as np
from mrdlib.render import write_video
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
resource.setrlimit(resource.RLIMIT_FSIZE, (1 << 20, 1 << 20))
try:
    write_video(np.zeros((2, 8, 8, 3), np.uint8), {str(out)!r}, 1 / 60,
                audio=np.zeros(120 * 44100, np.float32), sr=44100)
except OSError as e:
    print(e.filename, "|", e.strerror, "|", os.listdir({str(tmp_path)!r}))
"""
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT,
                       env={**os.environ, "PYTHONPATH": ROOT}, timeout=120)
    assert r.stdout == (f"{out} | could not write the soundtrack (libsndfile: System error.) "
                        f"| []\n"), r.stderr
