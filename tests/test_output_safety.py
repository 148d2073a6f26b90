"""Outputs are written as units and model folders are verified whole.

`mrd generate`/`mrd demo`/`MotionRAGDiff.save` write into a temporary sibling folder and swap it
in at the end: an interrupt, a kill, a full disk or a read-only folder leaves the previous output
as it was (all of it), no temporary files and no new folder; a folder holding anything mrd did not
write is refused. A model folder's manifest has a checksum, lists every file and matches the
profile.

Subprocess runs use a saved model folder (`--model`), so they do not depend on the zoo cache."""
import contextlib
import errno
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading

import pytest

from mrdlib import io_utils
from mrdlib.course import manifest as mf
from mrdlib.course.pipeline import MotionRAGDiff
from mrdlib.data.synth import make_song, write_wav
from mrdlib.errors import ModelError, MrdError

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TIMEOUT = 900


# ---- helpers -------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def pipe():
    return MotionRAGDiff.fit()


@pytest.fixture(scope="module")
def model(pipe, tmp_path_factory):
    return pipe.save(tmp_path_factory.mktemp("model") / "m")


@pytest.fixture(scope="module")
def song(tmp_path_factory):
    path = tmp_path_factory.mktemp("song") / "song.wav"
    s = make_song("HO", 4.0, seed=1)
    write_wav(path, s.audio, s.sr)
    return str(path)


@pytest.fixture(scope="module")
def long_song(tmp_path_factory):
    """8 s: rendering its video takes seconds, time enough to send a signal mid-way."""
    path = tmp_path_factory.mktemp("song") / "long.wav"
    s = make_song("BR", 8.0, seed=2)
    write_wav(path, s.audio, s.sr)
    return str(path)


@pytest.fixture(scope="module")
def video_set(model, long_song, tmp_path_factory):
    """A previous output of `mrd generate` with every file (video included)."""
    out = tmp_path_factory.mktemp("prev") / "out"
    r = _mrd("generate", long_song, "--out", str(out), "--stage", "1", "--model", model)
    assert r.returncode == 0, r.stderr
    assert {"dance.mp4", "dance.bvh", mf_marker()} <= set(os.listdir(out))
    return out


def mf_marker():
    from mrdlib.course.demo import OUTPUT_MARKER
    return OUTPUT_MARKER


def _env():
    return {**os.environ, "MRD_PROGRESS": "0", "PYTHONUNBUFFERED": "1"}


def _mrd(*args):
    return subprocess.run([sys.executable, "-m", "mrdlib", *args], capture_output=True, text=True,
                          cwd=ROOT, env=_env(), timeout=TIMEOUT)


def _default_sigint():
    """In the child: SIGINT as a terminal sends it. A job started in the background by a
    non-interactive shell inherits SIGINT ignored, and Python then installs no handler."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _signal_after(args, line, sig):
    """Run `mrd ARGS`, send ``sig`` once stdout shows ``line``; (returncode, stdout, stderr)."""
    with tempfile.TemporaryFile("w+") as err:
        proc = subprocess.Popen([sys.executable, "-u", "-m", "mrdlib", *args], cwd=ROOT,
                                env=_env(), stdout=subprocess.PIPE, stderr=err, text=True,
                                preexec_fn=_default_sigint)
        watchdog = threading.Timer(TIMEOUT, proc.kill)
        watchdog.start()
        try:
            seen = []
            for text in proc.stdout:
                seen.append(text)
                if line in text:
                    proc.send_signal(sig)
                    break
            seen.append(proc.stdout.read())
            proc.wait()
        finally:
            watchdog.cancel()
        err.seek(0)
        stderr = err.read()
    assert any(line in s for s in seen), (line, seen, stderr)
    return proc.returncode, "".join(seen), stderr


def snapshot(folder) -> dict:
    """relative path -> bytes of every file under ``folder`` (hidden ones included)."""
    out = {}
    for root, _, files in os.walk(folder):
        for f in files:
            p = os.path.join(root, f)
            out[os.path.relpath(p, folder)] = open(p, "rb").read()
    return out


def assert_no_temp(parent):
    """No temporary sibling folders or files left in ``parent`` or below."""
    for root, dirs, files in os.walk(parent):
        for name in dirs + files:
            assert ".tmp-" not in name and ".old-" not in name, os.path.join(root, name)


def one_line_error(r, *needles):
    assert r.returncode == 2, (r.stdout, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("mrd: error: "), r.stderr
    for n in needles:
        assert str(n) in lines[0], (n, lines[0])


def _fake_set(folder, command="generate", files=None):
    """A hand-made previous output (small enough for a tiny disk)."""
    os.makedirs(folder)
    files = files or {"dance.bvh": b"old bvh", "dance.mp4": b"old video"}
    for name, data in files.items():
        with open(os.path.join(folder, name), "wb") as f:
            f.write(data)
    listed = {"command": command, "files": sorted(files) + [mf_marker()]}
    with open(os.path.join(folder, mf_marker()), "w") as f:
        json.dump(listed, f)


def _can_mount(path) -> str:
    """'' when a tmpfs can be mounted at ``path`` (root and `mount` allowed), else why not."""
    if not hasattr(os, "geteuid") or os.geteuid() != 0:
        return "a tmpfs needs root"
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(path)],
                       capture_output=True, text=True)
    if r.returncode != 0:
        return f"mount -t tmpfs is not allowed here ({r.stderr.strip()})"
    subprocess.run(["umount", str(path)], check=True)
    return ""


@contextlib.contextmanager
def tmpfs(path, size):
    path.mkdir(exist_ok=True)
    why = _can_mount(path)
    if why:
        pytest.skip(why)
    subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)], check=True)
    try:
        yield path
    finally:
        subprocess.run(["umount", "-l", str(path)], check=False)


# ---- 1. only what mrd wrote is replaced ---------------------------------------------------------
def test_save_replaces_only_a_model_folder(pipe, tmp_path):
    target = tmp_path / "m"
    target.mkdir()
    (target / "notes.txt").write_text("mine")
    with pytest.raises(ModelError, match=r"m: expected a model folder .*found other files "
                                         r"\(notes.txt\)"):
        pipe.save(target)
    assert (target / "notes.txt").read_text() == "mine"
    (target / "notes.txt").unlink()
    pipe.save(target)                                  # an empty folder is fine
    (target / "graph.json.bak").write_text("a user's copy")
    with pytest.raises(ModelError, match=r"m: expected a model folder holding only .*"
                                         r"found graph.json.bak"):
        pipe.save(target)
    assert (target / "graph.json.bak").exists()
    (target / "graph.json.bak").unlink()
    (target / "graph.npz").write_bytes(b"damaged")     # a damaged model folder is still ours
    pipe.save(target)                                  # a model folder is replaced whole
    MotionRAGDiff.load(target)
    assert_no_temp(tmp_path)


def test_failed_save_leaves_the_previous_model(pipe, model, tmp_path, monkeypatch):
    target = tmp_path / "m"
    shutil.copytree(model, target)
    old = snapshot(target)

    def full_disk(path):
        open(str(path) + ".npz", "wb").write(b"half")
        raise OSError(errno.ENOSPC, "No space left on device", str(path) + ".npz")
    monkeypatch.setattr(pipe.graph, "save", full_disk)
    with pytest.raises(ModelError, match=r"m: cannot write the model folder \(No space left"):
        pipe.save(target)
    assert snapshot(target) == old
    with pytest.raises(ModelError):
        pipe.save(tmp_path / "new" / "m")
    assert not (tmp_path / "new").exists()
    assert_no_temp(tmp_path)


def test_demo_refuses_a_model_folder_of_user_files(model, tmp_path):
    out = tmp_path / "d"
    (out / "model").mkdir(parents=True)
    (out / "model" / "notes.txt").write_text("mine")
    r = _mrd("demo", "--out", str(out), "--no-video")
    one_line_error(r, out / "model", "notes.txt")
    assert (out / "model" / "notes.txt").read_text() == "mine"
    # a previous demo output whose model folder got a user's file is refused too
    shutil.rmtree(out)
    _fake_set(out, "demo", {"metrics.md": b"old"})
    shutil.copytree(model, out / "model")
    (out / "model" / "notes.txt").write_text("mine")
    r = _mrd("demo", "--out", str(out), "--no-video")
    one_line_error(r, out / "model", "notes.txt")
    assert (out / "model" / "notes.txt").exists()


def test_generate_refuses_folders_it_did_not_write(model, song, tmp_path):
    out = tmp_path / "o"
    out.mkdir()
    (out / "song.wav").write_text("the user's")
    r = _mrd("generate", song, "--out", str(out), "--stage", "1", "--no-video", "--model", model)
    one_line_error(r, "--out", out, "song.wav")
    _fake_set(tmp_path / "demo_out", "demo", {"metrics.md": b"x"})
    r = _mrd("generate", song, "--out", str(tmp_path / "demo_out"), "--stage", "1",
             "--no-video", "--model", model)
    one_line_error(r, "mrd demo")
    assert (out / "song.wav").exists() and (tmp_path / "demo_out" / "metrics.md").exists()


# ---- 2. output sets are written as a unit -------------------------------------------------------
def test_generate_replaces_its_previous_output_whole(model, song, video_set, tmp_path):
    out = tmp_path / "out"
    shutil.copytree(video_set, out)
    r = _mrd("generate", song, "--out", str(out), "--stage", "1", "--no-video", "--model", model)
    assert r.returncode == 0, r.stderr
    names = set(os.listdir(out))
    assert names == {"dance.bvh", "dance_aistpp.pkl", "contact_sheet.png", mf_marker()}
    listed = json.loads((out / mf_marker()).read_text())
    assert listed["command"] == "generate" and set(listed["files"]) == names
    assert str(out / "dance.bvh") in r.stdout and ".tmp-" not in r.stdout
    assert_no_temp(tmp_path)


@pytest.mark.parametrize("sig, line", [
    (signal.SIGINT, "loading the model folder"),
    (signal.SIGTERM, "generated "),            # while writing the BVH, pickle, PNG
    (signal.SIGINT, "rendering"),
    (signal.SIGTERM, "rendering"),
])
def test_interrupted_generate_leaves_the_previous_output(model, long_song, video_set, tmp_path,
                                                         sig, line):
    out = tmp_path / "out"
    shutil.copytree(video_set, out)
    old = snapshot(out)
    rc, _, err = _signal_after(["generate", long_song, "--out", str(out), "--stage", "1",
                                "--seed", "7", "--model", model], line, sig)
    assert rc == 130 and "interrupted" in err and "Traceback" not in err, err
    assert snapshot(out) == old
    assert_no_temp(tmp_path)


def test_interrupted_generate_leaves_no_new_folder(model, long_song, tmp_path):
    out = tmp_path / "a" / "b" / "out"
    rc, _, err = _signal_after(["generate", long_song, "--out", str(out), "--stage", "1",
                                "--model", model], "rendering", signal.SIGTERM)
    assert rc == 130, err
    assert not (tmp_path / "a").exists()


def test_killed_generate_leaves_the_previous_output_and_is_cleaned_next_run(
        model, song, long_song, video_set, tmp_path):
    out = tmp_path / "out"
    shutil.copytree(video_set, out)
    old = snapshot(out)
    rc, _, _ = _signal_after(["generate", long_song, "--out", str(out), "--stage", "1",
                              "--seed", "3", "--model", model], "rendering", signal.SIGKILL)
    assert rc == -signal.SIGKILL
    assert snapshot(out) == old
    stale = [n for n in os.listdir(tmp_path) if n.startswith(".out.tmp-")]
    assert stale, os.listdir(tmp_path)                # the killed run's folder, beside out
    r = _mrd("generate", song, "--out", str(out), "--stage", "1", "--no-video", "--model", model)
    assert r.returncode == 0, r.stderr
    assert "dance.mp4" not in os.listdir(out)        # the new set, whole
    assert_no_temp(tmp_path)


def test_failed_generate_creates_no_folder(model, song, tmp_path):
    out = tmp_path / "x" / "y" / "out"
    r = _mrd("generate", song, "--out", str(out), "--model", str(tmp_path / "nomodel"))
    one_line_error(r, "manifest.json")
    bad = tmp_path / "bad.wav"
    bad.write_bytes(b"RIFF\x00\x00garbage" * 10)
    r = _mrd("generate", str(bad), "--out", str(out), "--model", model)
    one_line_error(r, "bad.wav")
    assert not (tmp_path / "x").exists()


def test_full_disk_at_the_video_step(model, song, tmp_path, monkeypatch, capsys):
    from mrdlib import render
    from mrdlib.cli import main
    out = tmp_path / "out"
    _fake_set(out)
    old = snapshot(out)

    def full_disk(frames, path, *a, **k):
        open(path, "wb").write(b"half a video")
        raise OSError(errno.ENOSPC, "No space left on device", path)
    monkeypatch.setattr(render, "render_frames", lambda motion: [[[[0, 0, 0]]]])
    monkeypatch.setattr(render, "write_video", full_disk)
    code = main(["generate", song, "--out", str(out), "--stage", "1", "--model", model])
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1, err
    assert f"{out / 'dance.mp4'}: cannot write the output (No space left on device)" in err
    assert snapshot(out) == old
    code = main(["generate", song, "--out", str(tmp_path / "new"), "--stage", "1",
                 "--model", model])
    assert code == 2 and not (tmp_path / "new").exists()
    assert_no_temp(tmp_path)


def test_full_disk_on_a_small_tmpfs(model, song, tmp_path):
    with tmpfs(tmp_path / "disk", "128k") as disk:
        out = disk / "out"
        _fake_set(out)
        old = snapshot(out)
        r = _mrd("generate", song, "--out", str(out), "--stage", "1", "--no-video",
                 "--model", model)
        one_line_error(r, out, "No space left on device")
        assert ".tmp-" not in r.stderr
        assert snapshot(out) == old
        assert os.listdir(disk) == ["out"]


@contextlib.contextmanager
def read_only(folder):
    """Make ``folder`` unwritable: chmod 0o500 for a normal user; as root (whom chmod does not
    stop) a tmpfs remounted read-only; else skip."""
    if os.geteuid() != 0:
        os.chmod(folder, 0o500)
        try:
            yield
        finally:
            os.chmod(folder, 0o700)
        return
    why = _can_mount(folder)
    if why:
        pytest.skip(f"running as root, where chmod does not stop writes, and {why}")
    saved = snapshot(folder)
    subprocess.run(["mount", "-t", "tmpfs", "-o", "size=1m", "tmpfs", str(folder)], check=True)
    try:
        for rel, data in saved.items():
            os.makedirs(os.path.dirname(os.path.join(folder, rel)), exist_ok=True)
            open(os.path.join(folder, rel), "wb").write(data)
        subprocess.run(["mount", "-o", "remount,ro", str(folder)], check=True)
        yield
    finally:
        subprocess.run(["umount", "-l", str(folder)], check=False)


def test_read_only_output_folder(model, song, tmp_path):
    parent = tmp_path / "ro"
    parent.mkdir()
    _fake_set(parent / "out")
    with read_only(parent):
        old = snapshot(parent)
        for out in (parent / "out", parent / "new"):
            r = _mrd("generate", song, "--out", str(out), "--stage", "1", "--no-video",
                     "--model", model)
            one_line_error(r, "--out", out)
        assert snapshot(parent) == old


def test_demo_is_published_whole_and_survives_an_interrupt_while_scoring(tmp_path):
    out = tmp_path / "d"
    r = _mrd("demo", "--out", str(out), "--eval-songs", "2", "--no-video")
    assert r.returncode == 0, r.stderr
    names = set(os.listdir(out))
    assert {"model", "music.wav", "dance.bvh", "metrics.md", "metrics.json", mf_marker()} <= names
    MotionRAGDiff.load(out / "model")
    old = snapshot(out)
    rc, _, err = _signal_after(["demo", "--out", str(out), "--eval-songs", "2", "--no-video",
                                "--seed", "4"], "scoring the held-out songs", signal.SIGINT)
    assert rc == 130 and "Traceback" not in err, err
    assert snapshot(out) == old
    assert_no_temp(tmp_path)


# ---- 3. model folders verified whole ------------------------------------------------------------
def _copy(model, tmp_path, name="m"):
    dst = tmp_path / name
    shutil.copytree(model, dst)
    return dst


def _edit_manifest(folder, change, sign=True):
    path = folder / "manifest.json"
    m = json.loads(path.read_text())
    change(m)
    if sign:
        m["signature"] = mf.checksum(m)
    path.write_text(json.dumps(m))


def test_an_edited_manifest_is_refused(model, tmp_path):
    bad = _copy(model, tmp_path)
    _edit_manifest(bad, lambda m: m.update(profile="paper"), sign=False)
    with pytest.raises(ModelError, match="checksum does not match"):
        MotionRAGDiff.load(bad)
    _edit_manifest(bad, lambda m: None)               # checksum recomputed: settings still differ
    with pytest.raises(ModelError, match="other settings of profile 'paper'"):
        MotionRAGDiff.load(bad)


def test_every_file_is_listed_and_checked(model, tmp_path, song):
    bad = _copy(model, tmp_path)
    npz = bad / "graph.npz"
    npz.write_bytes(b"PK not a zip")
    with pytest.raises(ModelError, match="graph.npz: checksum differs"):
        MotionRAGDiff.load(bad)
    r = _mrd("generate", song, "--out", str(tmp_path / "o"), "--stage", "1", "--no-video",
             "--model", str(bad))
    one_line_error(r, "graph.npz")
    shutil.copy(os.path.join(model, "graph.npz"), npz)
    (bad / "diffusion" / "extra.bin").write_bytes(b"x")
    with pytest.raises(ModelError, match=r"diffusion/extra.bin: found in the model folder but "
                                         r"not listed"):
        MotionRAGDiff.load(bad)
    (bad / "diffusion" / "extra.bin").unlink()
    npz.unlink()
    _edit_manifest(bad, lambda m: m["files"].pop("graph.npz"))
    with pytest.raises(ModelError, match=r"expected graph.npz \(an artefact the loader reads\)"):
        MotionRAGDiff.load(bad)
    assert not (tmp_path / "o").exists()


#: case -> (how the manifest is spoilt, what the error says); dicts get their checksum
#: recomputed, so each check is reached by itself (the checksum would refuse any of them
#: otherwise).
BAD_MANIFESTS = {
    "a list": (lambda m: [], "expected a JSON object, found a corrupted manifest (list)"),
    "missing files": (lambda m: {k: v for k, v in m.items() if k != "files"},
                      "expected the key 'files'"),
    "files a list": (lambda m: {**m, "files": list(m["files"])}, "expected 'files' to be a dict"),
    "digest not a string": (lambda m: {**m, "files": {k: 1 for k in m["files"]}},
                            "corrupted entry"),
    "name outside": (lambda m: {**m, "files": {**m["files"], "../x": "0" * 64}},
                     "corrupted entry '../x'"),
    "versions null": (lambda m: {**m, "versions": None}, "expected 'versions' to be a dict"),
    "format a string": (lambda m: {**m, "format": "2"}, "expected 'format' to be an integer"),
    "profile a number": (lambda m: {**m, "profile": 3}, "expected 'profile' to be a profile"),
    "no signature": (lambda m: {k: v for k, v in m.items() if k != "signature"},
                     "expected the key 'signature'"),
    "old format": (lambda m: {**m, "format": 1}, "expected manifest format 2, found 1"),
    "settings missing": (lambda m: {k: v for k, v in m.items() if k != "profile_settings"},
                         "to record 'profile_settings'"),
}


@pytest.mark.parametrize("case", sorted(BAD_MANIFESTS))
def test_malformed_manifest_is_one_model_error(model, tmp_path, case):
    bad = _copy(model, tmp_path)
    spoil, says = BAD_MANIFESTS[case]
    new = spoil(json.loads((bad / "manifest.json").read_text()))
    if isinstance(new, dict) and "signature" in new:
        new["signature"] = mf.checksum(new)
    (bad / "manifest.json").write_text(json.dumps(new))
    with pytest.raises(ModelError) as e:
        MotionRAGDiff.load(bad)
    text = str(e.value)
    assert "\n" not in text and str(bad) in text and says in text, text


def test_profile_must_agree_with_the_model(model, song, tmp_path):
    from mrdlib import profiles
    with pytest.raises(ModelError, match="made for profile 'tiny', but 'paper' was asked for"):
        MotionRAGDiff.load(model, profile="paper")
    tiny = profiles.resolve("tiny")
    other = tiny.replace(refine=profiles.RefineConfig(strength=0.5))
    with pytest.raises(ModelError, match=r"other settings of profile 'tiny' \(differing: refine"):
        MotionRAGDiff.load(model, profile=other)
    assert MotionRAGDiff.load(model, profile=tiny).profile is tiny
    r = _mrd("generate", song, "--out", str(tmp_path / "o"), "--model", model,
             "--profile", "paper")
    one_line_error(r, "made for profile 'tiny'")
    assert not (tmp_path / "o").exists()


# ---- the publishing primitive --------------------------------------------------------------------
KILL_SCRIPT = r"""
import os, sys
from mrdlib import io_utils
folder, where = sys.argv[1], sys.argv[2]
die = lambda *a, **k: os._exit(9)
if where.startswith("fallback"):
    io_utils._exchange = lambda a, b: False
if where == "after-swap":
    io_utils._remove = die
if where == "fallback-between-renames":
    real, calls = os.rename, []
    def rename(a, b):
        calls.append(a)
        if len(calls) == 2:
            die()
        real(a, b)
    os.rename = rename
if where == "fallback-after-renames":
    io_utils._remove = die
with io_utils.staged_folder(folder) as tmp:
    open(os.path.join(tmp, "new"), "w").write("new")
    if where == "writing":
        die()
"""


@pytest.mark.parametrize("where, expect", [
    ("writing", "old"), ("after-swap", "new"),
    ("fallback-between-renames", "old"), ("fallback-after-renames", "new")])
def test_a_kill_at_any_step_leaves_old_or_new(tmp_path, where, expect):
    folder = tmp_path / "set"
    folder.mkdir()
    (folder / "old").write_text("old")
    r = subprocess.run([sys.executable, "-c", KILL_SCRIPT, str(folder), where], cwd=ROOT,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 9, r.stderr
    if where != "fallback-between-renames":           # there, `folder` waits for the clean-up
        assert os.listdir(folder) == [expect]
    assert any(n.startswith(".set.") for n in os.listdir(tmp_path))
    io_utils.clean_stale(folder)                      # what the next run does first
    assert os.listdir(folder) == [expect]
    assert os.listdir(tmp_path) == ["set"]


def test_a_live_run_is_not_cleaned_and_signals_wait_for_the_swap(tmp_path):
    # Ctrl-C's handler, also where pytest was started in the background (SIGINT ignored there)
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        _live_run_is_not_cleaned(tmp_path)
    finally:
        signal.signal(signal.SIGINT, previous)


def _live_run_is_not_cleaned(tmp_path):
    folder = tmp_path / "set"
    reached = []
    with pytest.raises(KeyboardInterrupt):
        with io_utils.staged_folder(folder) as tmp:
            io_utils.clean_stale(folder)               # another run starting now
            assert os.path.isdir(tmp)
            open(os.path.join(tmp, "new"), "w").write("new")
            with io_utils._signals_deferred():
                os.kill(os.getpid(), signal.SIGINT)    # held back until the block ends
                reached.append(os.path.isdir(tmp))
    assert reached == [True]
    assert not folder.exists() and os.listdir(tmp_path) == []


def test_an_existing_folder_is_swapped_in_one_step(tmp_path, monkeypatch):
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir()
    b.mkdir()
    (a / "x").write_text("a")
    if not io_utils._exchange(str(a), str(b)):
        pytest.skip("no atomic exchange here (renameat2 RENAME_EXCHANGE): two renames are used")
    assert os.listdir(b) == ["x"] and os.listdir(a) == []
    real, swaps = io_utils._exchange, []
    monkeypatch.setattr(io_utils, "_exchange", lambda x, y: swaps.append(y) or real(x, y))
    monkeypatch.setattr(os, "rename", lambda *args: pytest.fail("renamed in two steps"))
    with io_utils.staged_folder(b) as tmp:
        open(os.path.join(tmp, "new"), "w").write("new")
    assert swaps == [os.path.realpath(b)] and os.listdir(b) == ["new"]
    assert sorted(os.listdir(tmp_path)) == ["a", "b"]


def test_check_runs_before_publishing(tmp_path):
    folder = tmp_path / "set"
    folder.mkdir()

    def refuse(f):
        if os.listdir(f):
            raise MrdError(f"{f}: not ours")
    with pytest.raises(MrdError, match="not ours"):
        with io_utils.staged_folder(folder, check=refuse) as tmp:
            open(os.path.join(tmp, "new"), "w").write("new")
            (folder / "theirs").write_text("appeared meanwhile")
    assert os.listdir(folder) == ["theirs"] and os.listdir(tmp_path) == ["set"]
