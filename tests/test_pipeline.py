"""The whole system: MotionRAGDiff fit/generate/save/load and `mrd generate`/`mrd demo` inputs.

The course models come from the zoo cache (trained once, deterministically, on the first use)."""
import json
import os
import subprocess
import sys

import numpy as np
import pytest

from mrdlib.course.pipeline import MotionRAGDiff, course_world
from mrdlib.data.synth import make_song, write_wav
from mrdlib.errors import AudioError, DataError, ModelError

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.fixture(scope="module")
def pipe():
    return MotionRAGDiff.fit()


@pytest.fixture(scope="module")
def saved(pipe, tmp_path_factory):
    return pipe.save(tmp_path_factory.mktemp("model") / "m")


def test_output_covers_music_exactly_for_any_length(pipe):
    for seconds in (0.7, 3.3, 21.0):
        song = make_song("HO", seconds, seed=5)
        expected = int(len(song.audio) * 30 // song.sr)
        g1 = pipe.generate(song.audio, song.sr, stage=1)
        assert len(g1.motion) == expected and g1.motion.fps == 30
        g2 = pipe.generate(song.audio, song.sr, stage=2, seed=1)
        assert len(g2.motion) == expected and len(g2.motion_mg) == expected
        assert np.isfinite(g2.motion.joints()).all()


def test_stage2_is_deterministic_for_a_seed(pipe):
    song = make_song("JS", 6.0, seed=2)
    a = pipe.generate(song.audio, song.sr, stage=2, seed=3, eta=0.0)
    b = pipe.generate(song.audio, song.sr, stage=2, seed=3, eta=0.0)
    np.testing.assert_array_equal(a.motion.rotations, b.motion.rotations)


def test_save_load_round_trip(pipe, saved):
    q = MotionRAGDiff.load(saved)
    song = make_song("LO", 5.0, seed=9)
    a = pipe.generate(song.audio, song.sr, stage=2, seed=0, eta=0.0)
    b = q.generate(song.audio, song.sr, stage=2, seed=0, eta=0.0)
    np.testing.assert_allclose(b.motion.rotations, a.motion.rotations, atol=1e-6)
    manifest = json.load(open(os.path.join(saved, "manifest.json")))
    assert manifest["profile"] == "tiny" and manifest["files"]
    assert {"mrdlib", "torch", "numpy"} <= set(manifest["versions"])


def test_corrupted_or_mismatched_folder_fails_clearly(saved, tmp_path):
    import shutil
    bad = tmp_path / "bad"
    shutil.copytree(saved, bad)
    victim = next(p for p in sorted(bad.rglob("*.safetensors")))
    victim.write_bytes(victim.read_bytes()[:-7] + b"garbage")
    with pytest.raises(ModelError, match="checksum"):
        MotionRAGDiff.load(bad)
    with pytest.raises(ModelError, match="profile"):
        MotionRAGDiff.load(saved, profile="paper")
    with pytest.raises(ModelError, match="manifest.json"):
        MotionRAGDiff.load(tmp_path)
    (tmp_path / "broken").mkdir()
    (tmp_path / "broken" / "manifest.json").write_text("{nope")
    with pytest.raises(ModelError, match="corrupted"):
        MotionRAGDiff.load(tmp_path / "broken")


def test_generate_rejects_bad_music(pipe, tmp_path):
    with pytest.raises(DataError, match="sr"):
        pipe.generate(np.zeros(1000, np.float32))
    silent = tmp_path / "silent.wav"
    write_wav(silent, np.zeros(22050 * 2, np.float32), 22050)
    with pytest.raises(AudioError, match="silent.wav"):
        pipe.generate(str(silent))
    with pytest.raises(DataError, match="stage"):
        pipe.generate(make_song("BR", 2.0, seed=0).audio, 22050, stage=3)


def test_course_world_keeps_test_songs_out_of_the_graph(pipe):
    world = course_world()
    test_names = {s.name for s in world.split("test")}
    assert test_names and not test_names & set(pipe.graph.bank.names)


def _mrd(*args, cwd=None):
    env = {**os.environ, "MRD_PROGRESS": "0"}
    return subprocess.run([sys.executable, "-m", "mrdlib", *args], capture_output=True, text=True,
                          cwd=cwd or ROOT, env=env, timeout=900)


def test_cli_generate_mp3_stage1(pipe, tmp_path):
    import imageio_ffmpeg
    song = make_song("BR", 180.0, seed=11)
    wav, mp3 = tmp_path / "s.wav", tmp_path / "song.mp3"
    write_wav(wav, song.audio, song.sr)
    subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-v", "error", "-y", "-i", str(wav),
                    "-b:a", "96k", str(mp3)], check=True)
    r = _mrd("generate", str(mp3), "--out", str(tmp_path / "out"), "--stage", "1", "--no-video")
    assert r.returncode == 0, r.stderr
    from mrdlib.data import aistpp
    m = aistpp.load_motion(tmp_path / "out" / "dance_aistpp.pkl")
    assert abs(m.duration - 180.0) < 0.2
    assert (tmp_path / "out" / "dance.bvh").read_text().startswith("HIERARCHY")


@pytest.mark.parametrize("case", ["missing", "empty", "corrupt", "short"])
def test_cli_bad_music_says_what_and_writes_nothing(tmp_path, case):
    music = tmp_path / f"{case}.wav"
    if case == "empty":
        music.write_bytes(b"")
    elif case == "corrupt":
        music.write_bytes(b"RIFF\x00\x00garbage" * 10)
    elif case == "short":
        write_wav(music, make_song("HO", 2.0, seed=0).audio[:2000], 22050)
    out = tmp_path / "out"
    r = _mrd("generate", str(music), "--out", str(out))
    assert r.returncode == 2
    assert music.name in r.stderr and "Traceback" not in r.stderr
    assert not out.exists() or not any(out.iterdir())


def test_cli_unwritable_output_and_missing_model(tmp_path):
    song = tmp_path / "song.wav"
    write_wav(song, make_song("HO", 3.0, seed=0).audio, 22050)
    blocker = tmp_path / "file"
    blocker.write_text("x")
    r = _mrd("generate", str(song), "--out", str(blocker / "sub"))
    assert r.returncode == 2 and "--out" in r.stderr
    r = _mrd("generate", str(song), "--out", str(tmp_path / "o"),
             "--model", str(tmp_path / "nomodel"))
    assert r.returncode == 2 and "manifest.json" in r.stderr


def test_cli_help_has_examples():
    for cmd in (["--help"], ["demo", "--help"], ["generate", "--help"], ["render", "--help"],
                ["evaluate", "--help"], ["train", "--help"]):
        r = _mrd(*cmd)
        assert r.returncode == 0, (cmd, r.stderr)
    assert "examples" in _mrd("generate", "--help").stdout


def test_the_cached_course_graph_is_the_graph_built_from_the_world(pipe):
    """fit() loads the course graph from the zoo cache; it must equal a graph built now from the
    course world's training split (same clips, edges, costs, embeddings) and give the same
    stage-1 dance."""
    from mrdlib.graph.stage1 import Embedder, build_graph, stage1
    built = build_graph(list(course_world().split("train")),
                        Embedder.from_contrastive(pipe.contrastive))
    a, b = pipe.graph, built
    np.testing.assert_array_equal(a.nodes, b.nodes)
    for f in ("src", "dst", "natural"):
        np.testing.assert_array_equal(getattr(a.edges, f), getattr(b.edges, f))
    np.testing.assert_allclose(a.edges.cost, b.edges.cost, rtol=1e-6)
    np.testing.assert_allclose(a.bank.emb, b.bank.emb, rtol=1e-6)
    song = make_song("BR", 6.0, seed=61)
    from mrdlib import audio
    feats = audio.music_features(song.audio, song.sr)
    emb = Embedder.from_contrastive(pipe.contrastive)
    np.testing.assert_allclose(stage1(feats, a, emb).motion_mg.joints(),
                               stage1(feats, b, emb).motion_mg.joints(), atol=1e-6)
