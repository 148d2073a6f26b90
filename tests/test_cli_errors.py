"""``mrd`` on bad input: one line naming the file or option, what was expected and what was found,
exit 2, no traceback; SIGTERM as Ctrl-C; a light ``mrd --help``."""
from __future__ import annotations

import errno
import os
import re
import signal
import subprocess
import sys

import pytest

from mrdlib.cli import args as cli_args
from mrdlib.cli import main
from mrdlib.errors import MrdError

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MOTIONS = os.path.join(ROOT, "data_stubs", "aistpp_real", "motions")
HEAVY = ("torch", "scipy", "librosa", "pyrender", "matplotlib")
SMALL = ["--seconds", "0.2", "--width", "40", "--height", "30"]


@pytest.fixture(scope="module")
def motion_file():
    files = sorted(f for f in os.listdir(MOTIONS) if f.endswith(".pkl")) \
        if os.path.isdir(MOTIONS) else []
    if not files:
        pytest.fail("no motion in data_stubs/aistpp_real/motions")
    return os.path.join(MOTIONS, files[0])


@pytest.fixture(scope="module")
def env(tmp_path_factory):
    e = dict(os.environ, MRD_PROGRESS="0")
    e.setdefault("MRD_CACHE", str(tmp_path_factory.mktemp("mrd_cache")))
    return e


def mrd(env, *argv, timeout=120):
    return subprocess.run([sys.executable, "-m", "mrdlib", *map(str, argv)], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=timeout)


def one_line_error(err: str, *named: str) -> str:
    """The single stderr line of a failed command; it names ``named`` and says expected/found."""
    assert "Traceback" not in err, err
    lines = err.splitlines()
    assert len(lines) == 1, f"expected one line on stderr, found {len(lines)}:\n{err}"
    line = lines[0]
    assert line.startswith("mrd: error: "), line
    for text in named:
        assert text in line, f"{text!r} not named in: {line}"
    return line


def unwritable_folder(tmp_path):
    """(folder, what the message says of it): a 0o500 folder, or where root writes anyway, a
    folder below a regular file (chmod does not stop root)."""
    ro = tmp_path / "read_only"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        (ro / "probe").write_text("x")
    except PermissionError:
        return ro, "Permission denied"
    finally:
        if (ro / "probe").exists():
            (ro / "probe").unlink()
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder")
    return blocker / "sub", "found a file at"


# --- numeric options: argparse type functions ----------------------------------------------------

BAD_OPTIONS = [
    (["render", "M", "--out", "x.gif"], "--width", "0"),
    (["render", "M", "--out", "x.gif"], "--height", "-1"),
    (["render", "M", "--out", "x.gif"], "--frames", "0"),
    (["render", "M", "--out", "x.gif"], "--seconds", "-3"),
    (["render", "M", "--out", "x.gif"], "--seconds", "0"),
    (["render", "M", "--out", "x.gif"], "--seconds", "inf"),
    (["render", "M", "--out", "x.gif"], "--fps", "-1"),
    (["render", "M", "--out", "x.gif"], "--fps", "nan"),
    (["render", "M", "--out", "x.gif"], "--width", "1.5"),
    (["evaluate"], "--max-frames", "0"),
    (["evaluate"], "--max-frames", "-5"),
    (["train", "contrastive"], "--epochs", "0"),
    (["train", "diffusion"], "--steps", "-2"),
    (["demo", "--out", "o"], "--eval-songs", "1"),
    (["demo", "--out", "o"], "--eval-songs", "0"),
]


@pytest.mark.parametrize("command,option,value", BAD_OPTIONS,
                         ids=[f"{c[0]}{o}={v}" for c, o, v in BAD_OPTIONS])
def test_bad_numbers_are_refused_by_argparse(env, command, option, value):
    r = mrd(env, *command, option, value)
    assert r.returncode == 2, r.stderr
    assert "Traceback" not in r.stderr, r.stderr
    errors = [line for line in r.stderr.splitlines() if "error:" in line]
    assert len(errors) == 1 and errors[0] == r.stderr.splitlines()[-1], r.stderr
    assert re.search(rf"error: argument {option}: expected .+, found '{re.escape(value)}'$",
                     errors[0]), errors[0]


def test_type_functions_accept_and_refuse():
    assert cli_args.positive_int("3") == 3
    assert cli_args.positive_float("0.5") == 0.5
    assert cli_args.non_negative_float("0") == 0.0          # render --fps 0 keeps the file's rate
    assert cli_args.set_size("2") == 2
    for func, bad in ((cli_args.positive_int, "0"), (cli_args.positive_int, "-5"),
                      (cli_args.positive_int, "2.0"), (cli_args.positive_int, "x"),
                      (cli_args.positive_float, "0"), (cli_args.positive_float, "inf"),
                      (cli_args.positive_float, "nan"), (cli_args.non_negative_float, "-0.1"),
                      (cli_args.non_negative_float, "inf"), (cli_args.set_size, "1")):
        with pytest.raises(Exception, match=rf"^expected .+, found '{re.escape(bad)}'$"):
            func(bad)


def test_the_parser_keeps_good_numbers():
    from mrdlib.cli import build_parser
    a = build_parser().parse_args(["render", "m.pkl", "--out", "x.gif", "--fps", "0",
                                   "--seconds", "2.5", "--width", "64"])
    assert (a.fps, a.seconds, a.width, a.height, a.frames) == (0.0, 2.5, 64, 240, 8)
    assert build_parser().parse_args(["evaluate"]).max_frames == 1200


def test_evaluate_choices_are_the_metrics_names():
    from mrdlib.cli import evaluate as evaluate_cli
    from mrdlib.metrics import BAS_VARIANTS, PROTOCOLS
    assert evaluate_cli.PROTOCOL_NAMES == tuple(sorted(PROTOCOLS))
    assert evaluate_cli.BAS_VARIANT_NAMES == tuple(sorted(BAS_VARIANTS))


# --- unwritable outputs ------------------------------------------------------------------------

def test_the_output_check_writes_a_probe(tmp_path, monkeypatch):
    """The modes are not asked (root passes them): a folder that refuses a file is refused."""
    def refuse(*a, dir=None, **k):
        raise PermissionError(errno.EACCES, "Permission denied", os.path.join(dir, ".probe"))
    monkeypatch.setattr(cli_args.tempfile, "mkstemp", refuse)
    with pytest.raises(MrdError) as info:
        cli_args.check_out_file(tmp_path / "new" / "x.gif")
    assert str(info.value) == (f"--out {tmp_path / 'new' / 'x.gif'}: expected a writable folder, "
                               f"found {tmp_path}: Permission denied")
    assert not (tmp_path / "new").exists()                    # the check creates nothing


def test_render_to_an_unwritable_folder(env, motion_file, tmp_path):
    folder, found = unwritable_folder(tmp_path)
    out = folder / "dance.gif"
    r = mrd(env, "render", motion_file, "--out", out, *SMALL)
    assert r.returncode == 2
    one_line_error(r.stderr, f"--out {out}", "expected a", found)
    assert not out.exists()


def test_render_to_a_folder_named_like_a_file(env, motion_file, tmp_path):
    out = tmp_path / "dance.gif"
    out.mkdir()
    r = mrd(env, "render", motion_file, "--out", out, *SMALL)
    assert r.returncode == 2
    one_line_error(r.stderr, f"--out {out}", "expected a file name, found a folder")


def test_render_checks_the_output_before_rendering(motion_file, tmp_path, monkeypatch, capsys):
    from mrdlib import render

    def never(*a, **k):
        raise AssertionError("rendered before --out was checked")
    monkeypatch.setattr(render, "render_frames", never)
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    assert main(["render", motion_file, "--out", str(blocker / "x.gif"), *SMALL]) == 2
    one_line_error(capsys.readouterr().err, str(blocker), "expected a folder, found a file")


@pytest.mark.parametrize("error,named", [
    (OSError(errno.ENOSPC, "No space left on device"), "No space left on device"),
    (IsADirectoryError(errno.EISDIR, "Is a directory", "OUT"), "Is a directory"),
], ids=["disk-full", "is-a-directory"])
def test_render_write_failures_name_the_output(motion_file, tmp_path, monkeypatch, capsys,
                                               error, named):
    from mrdlib import render
    out = tmp_path / "dance.gif"
    if error.filename == "OUT":
        error.filename = str(out)

    def fail(*a, **k):
        raise error
    monkeypatch.setattr(render, "render_frames", lambda *a, **k: None)
    monkeypatch.setattr(render, "write_video", fail)
    assert main(["render", motion_file, "--out", str(out), *SMALL]) == 2
    one_line_error(capsys.readouterr().err, f"--out {out}", "could not write it, found", named)


def test_render_errors_of_other_files_name_that_file(motion_file, tmp_path, monkeypatch, capsys):
    from mrdlib import render

    def fail(*a, **k):
        raise PermissionError(errno.EACCES, "Permission denied", "/opt/elsewhere/libEGL.so")
    monkeypatch.setattr(render, "render_frames", lambda *a, **k: None)
    monkeypatch.setattr(render, "write_video", fail)
    assert main(["render", motion_file, "--out", str(tmp_path / "x.gif"), *SMALL]) == 2
    line = one_line_error(capsys.readouterr().err)
    assert line == "mrd: error: /opt/elsewhere/libEGL.so: Permission denied"


def test_evaluate_to_an_unwritable_folder(env, tmp_path):
    folder, found = unwritable_folder(tmp_path)
    out = folder / "table"
    r = mrd(env, "evaluate", "--out", out)
    assert r.returncode == 2
    one_line_error(r.stderr, f"--out {out}", "expected a", found)
    assert r.stdout == "", "the table was computed before --out was checked"


@pytest.fixture()
def quick_evaluate(monkeypatch):
    """``mrd evaluate`` with a fixed table for the metrics (the writing is what is tested)."""
    import importlib

    from mrdlib.cli import evaluate as evaluate_cli
    metrics_evaluate = importlib.import_module("mrdlib.metrics.evaluate")   # not the function

    class Table:
        def to_markdown(self):
            return "| method |"

        def to_json(self):
            return "{}"
    monkeypatch.setattr(metrics_evaluate, "evaluate", lambda *a, **k: Table())
    monkeypatch.setattr(evaluate_cli, "_beats", lambda ds, names: None)


def test_evaluate_write_failure_names_the_file(quick_evaluate, tmp_path, capsys):
    out = tmp_path / "table"
    (out / "table.md").mkdir(parents=True)             # the file to write is a folder
    assert main(["evaluate", "--out", str(out)]) == 2
    one_line_error(capsys.readouterr().err, f"--out {out / 'table.md'}", "could not write it")


def test_evaluate_disk_full_names_the_file(quick_evaluate, tmp_path, monkeypatch, capsys):
    from mrdlib import io_utils

    def full(path, text):
        raise OSError(errno.ENOSPC, "No space left on device")
    monkeypatch.setattr(io_utils, "atomic_write_text", full)
    out = tmp_path / "table"
    assert main(["evaluate", "--out", str(out)]) == 2
    one_line_error(capsys.readouterr().err, f"--out {out / 'table.md'}", "No space left on device")


def test_train_out_is_checked_first(env, tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    for model in ("contrastive", "diffusion"):
        r = mrd(env, "train", model, "--out", blocker, "--epochs" if model == "contrastive"
                else "--steps", 1)
        assert r.returncode == 2
        one_line_error(r.stderr, f"--out {blocker}", "expected a folder, found a file")


# --- main(): the last resort, one line, signals -----------------------------------------------

def _patch_render_command(monkeypatch, func):
    from mrdlib.cli import render as render_cli
    monkeypatch.setattr(render_cli, "render_command", func)


def test_an_escaping_os_error_is_one_line_naming_the_path(monkeypatch, capsys):
    def fail(args):
        raise PermissionError(errno.EACCES, "Permission denied", "/some/where/file.bin")
    _patch_render_command(monkeypatch, fail)
    assert main(["render", "m.pkl", "--out", "x.gif"]) == 2
    assert capsys.readouterr().err == "mrd: error: /some/where/file.bin: Permission denied\n"


def test_real_bugs_keep_their_traceback(monkeypatch):
    def bug(args):
        raise TypeError("a bug")
    _patch_render_command(monkeypatch, bug)
    with pytest.raises(TypeError, match="a bug"):
        main(["render", "m.pkl", "--out", "x.gif"])


def test_a_multi_line_error_is_printed_on_one_line(monkeypatch, capsys):
    def fail(args):
        raise MrdError("x.mp4: ffmpeg failed to encode the video: first\nsecond\n")
    _patch_render_command(monkeypatch, fail)
    assert main(["render", "m.pkl", "--out", "x.gif"]) == 2
    one_line_error(capsys.readouterr().err, "x.mp4", "first | second")


def test_the_sigterm_handler_is_installed_for_the_command_only(monkeypatch):
    seen = []
    _patch_render_command(monkeypatch, lambda args: seen.append(signal.getsignal(signal.SIGTERM)))
    before = signal.getsignal(signal.SIGTERM)
    assert main(["render", "m.pkl", "--out", "x.gif"]) == 0
    assert seen and seen[0] is not before and callable(seen[0])
    assert signal.getsignal(signal.SIGTERM) is before


SLOW_COMMAND = """
import sys, time
from mrdlib.cli import render
def slow(args):
    print("ready", flush=True)
    time.sleep(60)
render.render_command = slow
from mrdlib.cli import main
sys.exit(main(["render", "m.pkl", "--out", "x.gif"]))
"""


def test_sigterm_is_an_interrupt(env):
    p = subprocess.Popen([sys.executable, "-c", SLOW_COMMAND], cwd=ROOT, env=env, text=True,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        assert p.stdout.readline().strip() == "ready"
        p.send_signal(signal.SIGTERM)
        _, err = p.communicate(timeout=30)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    assert p.returncode == 130, err
    assert err == "mrd: interrupted (nothing half-written was left behind)\n"


# --- mrd --help is light -----------------------------------------------------------------------

def test_help_imports_nothing_heavy(env):
    r = subprocess.run([sys.executable, "-X", "importtime", "-m", "mrdlib", "--help"], cwd=ROOT,
                       env=env, capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and "usage: mrd" in r.stdout, r.stderr[-2000:]
    imported = {line.rsplit("|", 1)[1].strip() for line in r.stderr.splitlines()
                if line.startswith("import time:") and "|" in line}
    # importlib.import_module (how mrdlib.cli loads the commands) is not logged, their imports are
    assert all(f"    {c}" in r.stdout for c in ("render", "evaluate", "train", "generate"))
    assert "mrdlib.cli.args" in imported
    heavy = sorted(m for m in imported if m.split(".")[0] in HEAVY)
    assert not heavy, f"mrd --help imported {heavy[:10]}"
