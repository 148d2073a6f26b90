"""Smoke tests of benchmarks/pipeline.py's helpers.

The figures themselves are measured, not tested.
"""
import importlib.util
import os
import subprocess
import sys

import numpy as np
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BENCH = os.path.join(ROOT, "benchmarks", "pipeline.py")


@pytest.fixture(scope="module")
def bench():
    spec = importlib.util.spec_from_file_location("bench_pipeline", BENCH)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_maxrss_units(bench):
    # Linux reports kilobytes, macOS bytes: 2 GB either way
    assert bench.maxrss_gb(2_000_000_000 // 1024, "linux") == pytest.approx(2.0, rel=1e-3)
    assert bench.maxrss_gb(2_000_000_000, "darwin") == pytest.approx(2.0)


def test_write_song_is_a_wav_of_the_requested_length(bench, tmp_path):
    from mrdlib import audio
    from mrdlib.data.synth import make_song
    path = bench.write_song(str(tmp_path / "song.wav"), 3.0, style="HO", seed=3)
    y = audio.load_audio(path, audio.FEATURE_SR)
    assert len(y) / audio.FEATURE_SR == pytest.approx(3.0, abs=1e-3)
    # the same song as the synthesiser's (16-bit wav, resampled): strongly correlated
    ref = audio.load_audio(make_song("HO", 3.0, 3).audio, audio.FEATURE_SR, source_sr=22050)
    assert np.corrcoef(y, ref)[0, 1] > 0.99


def test_help_runs_without_models():
    out = subprocess.run([sys.executable, BENCH, "--help"], capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 0
    assert "peak_rss_gb_10min" in out.stdout


def test_slope_is_the_least_squares_slope(bench):
    assert bench.slope([1, 5, 10, 30], [100 + 2 * m for m in (1, 5, 10, 30)]) == pytest.approx(2.0)
    xs, ys = [1.0, 5.0, 10.0, 30.0], [300.0, 310.0, 330.0, 380.0]
    assert bench.slope(xs, ys) == pytest.approx(np.polyfit(xs, ys, 1)[0])
    assert bench.slope([3.0], [1.0]) == 0.0 and bench.slope([2.0, 2.0], [1.0, 5.0]) == 0.0


def test_help_names_the_video_memory_figures_and_options():
    out = subprocess.run([sys.executable, BENCH, "--help"], capture_output=True, text=True,
                         timeout=60).stdout
    for text in ("peak_rss_mb_by_minutes", "rss_mb_per_extra_minute", "--minutes", "--quick",
                 "--size", "--memory-only"):
        assert text in out, text


def test_quick_video_memory_runs_mrd_generate_with_the_video(tmp_path):
    """The smoke run of the whole-command memory measurement: two short songs, each through
    `mrd generate --stage 2` with the video in a fresh process (the course models come from the
    zoo cache); it prints the figures and writes nothing."""
    stored = os.path.join(ROOT, "benchmarks", "results", "pipeline.json")
    before = open(stored, "rb").read() if os.path.exists(stored) else None
    r = subprocess.run([sys.executable, BENCH, "--quick", "--memory-only", "--minutes", "0.05",
                        "0.1"], capture_output=True, text=True, cwd=ROOT, timeout=900,
                       env=dict(os.environ, MRD_PROGRESS="0"))
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    import json
    figs = json.loads(r.stdout[r.stdout.index("\n{") + 1:])
    assert set(figs["peak_rss_mb_by_minutes"]) == {"0.05", "0.1"}
    assert figs["rss_mb_per_extra_minute_target"] == 10
    assert isinstance(figs["rss_mb_per_extra_minute"], float)
    assert figs["video_render_size"]["panel_width"] == 96
    for key, peak in figs["peak_rss_mb_by_minutes"].items():
        stages = figs["stage_peak_rss_mb_by_minutes"][key]
        assert set(stages) == {"load", "fit", "generate", "exports", "video", "publish"}
        assert peak == pytest.approx(max(stages.values())
                                     + figs["ffmpeg_peak_rss_mb_by_minutes"][key], abs=0.11)
        assert figs["ffmpeg_peak_rss_mb_by_minutes"][key] > 0        # ffmpeg was watched
        check = figs["video_check"][key]
        assert check["info"]["video"] == "h264" and check["info"]["audio"] == "aac"
        assert (check["info"]["width"], check["info"]["height"]) == (192, 72)
        assert "dance.mp4" in check["outputs"] and "dance.bvh" in check["outputs"]
        assert figs["video_wall_s_by_minutes"][key] > 0
    after = open(stored, "rb").read() if os.path.exists(stored) else None
    assert after == before                                    # --quick writes nothing
