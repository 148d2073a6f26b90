"""Tests of mrdlib.data.windows (paired music/motion windows)."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from mrdlib import audio
from mrdlib.data.synth import make_song
from mrdlib.data.windows import WindowSet, paired_windows
from mrdlib.errors import DataError
from mrdlib.windows import starts_inside


@pytest.fixture(scope="module")
def songs():
    a = make_song("HO", 4.0, seed=3, dancer=1)
    b = make_song("HO", 4.0, seed=3, dancer=2)      # same music, another dancer
    b.audio = a.audio
    c = make_song("BR", 3.0, seed=4, dancer=1)
    return [a, b, c]


@given(st.integers(0, 300), st.integers(1, 80), st.integers(1, 80))
def test_starts_inside_cover_what_fits(n, window, stride):
    s = starts_inside(n, window, stride)
    assert (s + window <= n).all() and (np.diff(s) == stride).all()
    if len(s):
        assert s[0] == 0 and s[-1] + stride + window > n       # no further window fits
    else:
        assert n < window


def test_windows_are_aligned_pairs(songs):
    ws = paired_windows(songs, window_s=1.0, stride_s=0.5)
    assert ws.window == 28                           # 30 frames rounded down to a multiple of 4
    per_item = [len(starts_inside(min(len(s.motion), len(audio.music_features(s.audio, s.sr))),
                                  28, 15))
                for s in songs]
    assert len(ws) == sum(per_item)
    assert ws.motion.shape == (len(ws), 28, 151) and ws.music.shape == (len(ws), 28, 35)
    assert ws.beats.shape == (len(ws), 28, 3) and ws.motion.dtype == np.float32
    i = int(np.flatnonzero(ws.seq == 2)[1])                  # second window of the third song
    st_ = ws.start[i]
    assert st_ == 15
    assert np.array_equal(ws.motion[i], songs[2].motion.to_vector()[st_:st_ + 28])
    assert np.allclose(ws.music[i], audio.music_features(songs[2].audio, songs[2].sr)[st_:st_ + 28])
    assert ws.names == tuple(s.name for s in songs)


def test_shared_music_is_recognised_and_deduplicated(songs):
    ws = paired_windows(songs, window_s=1.0, stride_s=1.0)
    assert set(ws.music_id[ws.seq == 0]) == set(ws.music_id[ws.seq == 1]) == {0}
    assert set(ws.music_id[ws.seq == 2]) == {1}
    one = ws.one_per_music()
    assert set(one.seq) == {0, 2}
    keys = list(zip(one.music_id, one.start))
    assert len(keys) == len(set(keys))


def test_beats_come_from_the_beat_column(songs):
    ws = paired_windows(songs[:1], window_s=2.0, stride_s=2.0)
    assert np.array_equal(ws.beats[..., 0] > 0.5, ws.music[..., 34] > 0.5)


def test_audio_windows_for_the_spectrogram_encoder(songs):
    ws = paired_windows(songs[2:], window_s=1.0, stride_s=1.0, with_audio=True)
    assert ws.audio.shape == (len(ws), int(round(28 / 30 * 16000)))


def test_save_load_and_fingerprint(tmp_path, songs):
    ws = paired_windows(songs[2:], window_s=1.0, stride_s=0.5)
    ws.save(tmp_path / "w.npz")
    back = WindowSet.load(tmp_path / "w.npz")
    assert back.fingerprint() == ws.fingerprint() and back.names == ws.names
    assert back.subset(np.arange(2)).fingerprint() != ws.fingerprint()
    (tmp_path / "bad.npz").write_bytes(b"nope")
    with pytest.raises(DataError, match="bad.npz"):
        WindowSet.load(tmp_path / "bad.npz")


def test_errors_name_the_problem(songs):
    with pytest.raises(DataError, match="no window"):
        paired_windows(songs[2:], window_s=10.0, stride_s=1.0)
    with pytest.raises(DataError, match="fps"):
        paired_windows(songs, 1.0, 1.0, fps=60)
    with pytest.raises(DataError, match=r"\.motion"):
        paired_windows([SimpleNamespace(audio=np.zeros(10), sr=10)], 1.0, 1.0)
    with pytest.raises(DataError, match="window_s"):
        paired_windows(songs, window_s=0.05, stride_s=1.0)
