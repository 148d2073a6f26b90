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
