"""Tests of mrdlib.audio: loading, the 35-D features at exactly 30 fps, beats, extractors."""
from __future__ import annotations

import subprocess

import numpy as np
import pytest
import soundfile as sf
from hypothesis import given, settings
from hypothesis import strategies as st

from mrdlib import audio as A
from mrdlib.errors import AudioError, MrdError

SR = A.FEATURE_SR


def tone(freq=440.0, duration_s=1.0, sr=SR, amp=0.5):
    t = np.arange(int(round(duration_s * sr))) / sr
    return (amp * np.sin(2 * np.pi * freq * t)).astype(np.float32)


@pytest.fixture(scope="module", autouse=True)
def _warm():
    A.warmup()


# ---------------------------------------------------------------- frame counts and layout

@pytest.mark.parametrize("sr", [SR, 44100, 22050])
@pytest.mark.parametrize("duration_s", [0.5, 1.0, 1.2345, 2.99])
def test_frame_count_is_floor_duration_times_30(sr, duration_s):
    n = int(round(duration_s * sr))
    y = A.click_track(120, duration_s, sr) + tone(220.0, duration_s, sr, amp=0.05)[:n]
    feats = A.music_features(y, sr)
    assert feats.shape == (n * 30 // sr, A.N_MUSIC_FEATURES)
    assert feats.dtype == np.float32 and np.isfinite(feats).all()
    assert A.onset_envelope(y, sr).shape == (n * 30 // sr,)


def test_n_feature_frames_exact_at_boundaries():
    # 512 samples at 15360 Hz are exactly one frame; one sample less is not.
    assert A.n_feature_frames(512 * 7, SR) == 7
    assert A.n_feature_frames(512 * 7 - 1, SR) == 6
    assert A.n_feature_frames(44100 * 3, 44100) == 90
    assert A.n_feature_frames(44100 * 3 - 1, 44100) == 89


def test_feature_names_and_slices_cover_the_35_columns():
    assert len(A.FEATURE_NAMES) == A.N_MUSIC_FEATURES == 35
    cols = np.concatenate([np.arange(35)[s] for s in A.FEATURE_SLICES.values()])
    np.testing.assert_array_equal(cols, np.arange(35))
    assert A.FEATURE_NAMES[A.FEATURE_SLICES["mfcc"]][0] == "mfcc_0"
    assert A.FEATURE_NAMES[A.FEATURE_SLICES["beats"]] == ("beat",)


def test_features_equal_edge_recipe_computed_with_librosa():
    """Parity with EDGE's baseline recipe written directly in librosa (short clip: the tuning is
    estimated on the whole signal, as chroma_cens does)."""
    import librosa
    rng = np.random.default_rng(0)
    y = A.click_track(100, 6.0, SR) + 0.3 * tone(261.63, 6.0) + 0.01 * rng.standard_normal(6 * SR)
    y = y.astype(np.float32)
    ours = A.music_features(y, SR)
    T = ours.shape[0]
    env = librosa.onset.onset_strength(y=y, sr=SR, hop_length=512)
    mfcc = librosa.feature.mfcc(y=y, sr=SR, n_mfcc=20, hop_length=512)
    chroma = librosa.feature.chroma_cens(y=y, sr=SR, hop_length=512, n_chroma=12)
    peaks = librosa.onset.onset_detect(onset_envelope=env[:T], sr=SR, hop_length=512)
    _, beats = librosa.beat.beat_track(onset_envelope=env[:T], sr=SR, hop_length=512,
                                       start_bpm=120, tightness=100)
    np.testing.assert_allclose(ours[:, 0], env[:T], rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(ours[:, 1:21], mfcc[:, :T].T, rtol=1e-4, atol=1e-3)
    np.testing.assert_allclose(ours[:, 21:33], chroma[:, :T].T, rtol=1e-4, atol=1e-5)
    np.testing.assert_array_equal(np.flatnonzero(ours[:, 33]), peaks[peaks < T])
    np.testing.assert_array_equal(np.flatnonzero(ours[:, 34]), beats[beats < T])


def test_long_song_tuning_from_excerpts_matches_whole_signal():
    # A tone 0.2 of a CQT bin sharp (36 bins/octave), long enough to take the excerpt path.
    y = tone(440.0 * 2 ** (0.2 / 36), 70.0)
    assert y.size > A.TUNING_EXCERPT_S * A.TUNING_EXCERPTS * SR
    assert A._estimate_tuning(y) == pytest.approx(0.2, abs=0.03)


# ---------------------------------------------------------------- beats

@pytest.mark.parametrize("bpm", [90.0, 120.0, 133.0])
def test_beat_track_recovers_click_track_tempo_and_beats(bpm):
    first, dur = 0.3, 20.0
    truth = np.arange(first, dur, 60.0 / bpm)
    beats, tempo = A.beat_track(A.click_track(bpm, dur, 44100, first_beat_s=first), 44100)
    # 133 BPM sits between tempogram lags (128.6 / 138.5 BPM at 30 fps): the tempo from the
    # beats themselves must still be within 2 BPM.
    assert abs(tempo - bpm) < 2.0
    # librosa's tracker may misplace the first/last beat (edge effects of the DP): judge the
    # interior, both ways (every tracked beat near a click, every click near a tracked beat).
    inner = beats[1:-1]
    assert np.abs(inner[:, None] - truth[None]).min(axis=1).max() < 0.05
    clicks = truth[(truth > beats[0]) & (truth < beats[-1])]
    assert np.abs(clicks[:, None] - beats[None]).min(axis=1).max() < 0.05
    assert len(clicks) >= len(truth) - 3


def test_feature_columns_agree_with_beat_track_and_beat_features():
    y = A.click_track(110, 8.0, 22050, first_beat_s=0.2)
    feats = A.music_features(y, 22050)
    beats, _ = A.beat_track(y, 22050)
    bf = A.beat_features(beats, feats.shape[0])
    np.testing.assert_array_equal(feats[:, A.FEATURE_SLICES["beats"]][:, 0], bf[:, 0])
    np.testing.assert_allclose(feats[:, 0], A.onset_envelope(y, 22050), rtol=1e-6)


def test_tempo_from_beats_handles_a_skipped_beat():
    beats = np.arange(0.0, 10.0, 0.5)
    beats = np.delete(beats, 7)  # one missed beat: a double interval
    assert A.tempo_from_beats(beats, fallback_bpm=0.0) == pytest.approx(120.0)
    assert A.tempo_from_beats(beats[:3], fallback_bpm=99.0) == 99.0


def test_beat_features_golden_toy():
    # beats at 0.5, 1.0, 2.0 s; 10 fps, 25 frames (0.0 .. 2.4 s); worked by hand:
    # periods 0.5 s before 1.0 s, 1.0 s after; phase continues the first/last period outside.
    bf = A.beat_features([1.0, 0.5, 2.0], 25, fps=10)           # unsorted on purpose
    assert bf.shape == (25, 3) and bf.dtype == np.float32
    np.testing.assert_array_equal(np.flatnonzero(bf[:, 0]), [5, 10, 20])
    expect = {  # frame: (distance / half period, phase)
        0: (1.0, 0.0),     # 0.5 s before the first beat = 2 half periods -> clipped
        4: (0.4, 0.8),     # 0.1 s before 0.5, period 0.5
        5: (0.0, 0.0),
        7: (0.8, 0.4),     # 0.2 s after 0.5 of a 0.5 s period
        12: (0.4, 0.2),    # 0.2 s after 1.0 of a 1.0 s period
        15: (1.0, 0.5),    # half-way
        20: (0.0, 0.0),
        23: (0.6, 0.3),    # after the last beat: last period 1.0 s
    }
    for frame, (dist, phase) in expect.items():
        assert bf[frame, 1] == pytest.approx(dist, abs=1e-6), frame
        assert bf[frame, 2] == pytest.approx(phase, abs=1e-6), frame


def test_beat_features_degenerate_inputs():
    none = A.beat_features([], 5)
    np.testing.assert_array_equal(none, np.tile([0.0, 1.0, 0.0], (5, 1)))
    one = A.beat_features([0.5], 30, fps=30, default_period_s=0.5)
    assert one[15, 0] == 1 and one[15, 1] == 0
    assert one[15 + 6, 1] == pytest.approx(6 / 30 / 0.25)      # 0.2 s / half of 0.5 s
    outside = A.beat_features([-1.0, 5.0], 30)                   # no beat inside the clip
    assert outside[:, 0].sum() == 0
    assert A.beat_features([0.5], 0).shape == (0, 3)
    with pytest.raises(MrdError, match="finite"):
        A.beat_features([np.nan], 5)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(0.0, 10.0), min_size=0, max_size=25), st.integers(1, 400))
def test_beat_features_ranges(beats, n_frames):
    bf = A.beat_features(beats, n_frames, fps=30)
    assert bf.shape == (n_frames, 3)
    assert ((bf[:, 0] == 0) | (bf[:, 0] == 1)).all()
    assert (bf[:, 1] >= 0).all() and (bf[:, 1] <= 1).all()
    assert (bf[:, 2] >= 0).all() and (bf[:, 2] < 1).all()
    on = np.flatnonzero(bf[:, 0])
    inside = {int(round(b * 30)) for b in beats if round(b * 30) < n_frames}
    assert set(on.tolist()) == inside


def test_beats_closer_than_a_frame_are_merged_for_distance_and_phase():
    """The case hypothesis found now and then (two beats 5e-324 s apart gave NaN), fixed: such
    beats count as one for the distance and the phase, and both still mark the one-hot."""
    bf = A.beat_features([0.0, 5e-324], 1, fps=30)
    assert np.isfinite(bf).all() and bf.tolist() == [[1.0, 0.0, 0.0]]
    near = A.beat_features([1.0, 1.01, 2.0], 90, fps=30)
    far = A.beat_features([1.0, 2.0], 90, fps=30)
    np.testing.assert_array_equal(near[:, 1:], far[:, 1:])
    np.testing.assert_array_equal(near[:, 0], far[:, 0])       # 1.01 s rounds to frame 30 too
    assert A.beat_features([1.0, 1.04, 2.0], 90, fps=30)[:, 1:].tolist() != far[:, 1:].tolist()


# ---------------------------------------------------------------- loading

def test_stereo_44k_file_downmixed_and_resampled(tmp_path):
    sr = 44100
    s = tone(440.0, 2.0, sr)
    path = tmp_path / "stereo.wav"
    sf.write(path, np.stack([s, 0.5 * s], axis=1), sr, subtype="FLOAT")
    native = A.load_audio(path, sr)
    np.testing.assert_allclose(native, 0.75 * s, atol=1e-6)
    y = A.load_audio(path, SR)
    assert y.dtype == np.float32 and y.ndim == 1
    assert abs(y.size - 2.0 * SR) <= 1
    spectrum = np.abs(np.fft.rfft(y))
    assert np.fft.rfftfreq(y.size, 1 / SR)[spectrum.argmax()] == pytest.approx(440.0, abs=1.0)


def test_array_inputs_both_channel_layouts_and_int_pcm():
    s = tone(330.0, 1.0, 22050)
    nc = np.stack([s, -s * 0.0 + s], axis=1)
    np.testing.assert_allclose(A.load_audio(nc, 22050), A.load_audio(nc.T, 22050))
    pcm = (s * 32767).astype(np.int16)
    np.testing.assert_allclose(A.load_audio(pcm, 22050), s, atol=1e-4)
    assert A.load_audio(s, SR, source_sr=22050).size == pytest.approx(SR, abs=1)


@pytest.mark.parametrize("fmt,ext,tol", [("FLAC", "flac", 1e-4), ("OGG", "ogg", 0.05)])
def test_flac_and_ogg(tmp_path, fmt, ext, tol):
    s = tone(440.0, 1.0, 22050)
    path = tmp_path / f"a.{ext}"
    sf.write(path, s, 22050, format=fmt)
    y = A.load_audio(path, 22050)
    assert abs(y.size - s.size) < 2048
    n = min(y.size, s.size)
    assert np.abs(y[:n] - s[:n]).max() < tol


def _mp3(tmp_path, s, sr):
    import imageio_ffmpeg
    wav, mp3 = tmp_path / "src.wav", tmp_path / "song.mp3"
    sf.write(wav, np.stack([s, s], axis=1), sr)
    subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-v", "error", "-y", "-i", str(wav),
                    "-codec:a", "libmp3lame", "-b:a", "128k", str(mp3)], check=True)
    return mp3


def _best_correlation(a, b, max_lag=3000):
    n = min(a.size, b.size) - max_lag
    return max(np.corrcoef(a[lag:lag + n], b[:n])[0, 1] for lag in range(0, max_lag, 1))


def test_mp3_decodes(tmp_path):
    sr = 44100
    s = A.click_track(120, 2.0, sr) + tone(440.0, 2.0, sr, amp=0.2)
    mp3 = _mp3(tmp_path, s, sr)
    y = A.load_audio(mp3, sr)
    assert abs(y.size - s.size) < 0.1 * sr             # mp3 adds encoder delay/padding
    assert _best_correlation(y, s) > 0.95
    # The ffmpeg fallback (used when libsndfile lacks mp3) decodes the same audio.
    y_ff, rate = A._decode_with_ffmpeg(str(mp3))
    assert rate == sr and _best_correlation(y_ff, s) > 0.95
    assert A.music_features(mp3, sr).shape[0] == y.size * 30 // sr


def test_missing_file(tmp_path):
    path = tmp_path / "nope.wav"
    with pytest.raises(AudioError, match="nope.wav.*not found"):
        A.load_audio(path, SR)


def test_empty_file(tmp_path):
    path = tmp_path / "empty.wav"
    path.write_bytes(b"")
    with pytest.raises(AudioError, match="empty.wav.*empty"):
        A.load_audio(path, SR)


def test_wav_without_samples(tmp_path):
    path = tmp_path / "nosamples.wav"
    sf.write(path, np.zeros(0, dtype=np.float32), SR)
    with pytest.raises(AudioError, match="nosamples.wav.*no samples"):
        A.load_audio(path, SR)


def test_corrupt_bytes(tmp_path):
    path = tmp_path / "corrupt.wav"
    path.write_bytes(np.random.default_rng(0).bytes(4000))
    with pytest.raises(AudioError, match="corrupt.wav.*could not decode"):
        A.load_audio(path, SR)


def test_silent_file(tmp_path):
    path = tmp_path / "silent.wav"
    sf.write(path, np.zeros(SR, dtype=np.float32), SR)
    with pytest.raises(AudioError, match="silent.wav.*silent"):
        A.load_audio(path, SR)


def test_too_short_file(tmp_path):
    path = tmp_path / "short.wav"
    sf.write(path, tone(duration_s=0.2), SR)
    with pytest.raises(AudioError, match=r"short.wav.*too short.*0.5 s.*0.200 s"):
        A.load_audio(path, SR)
    assert A.load_audio(path, SR, min_duration_s=0.1).size == int(0.2 * SR)


def test_bad_arrays():
    with pytest.raises(AudioError, match="audio array.*NaN"):
        A.load_audio(np.full(SR, np.nan, dtype=np.float32), SR)
    with pytest.raises(AudioError, match="shape"):
        A.load_audio(np.zeros((2, 2, SR)), SR)
    with pytest.raises(AudioError, match="silent"):
        A.music_features(np.zeros(SR), SR)


# ---------------------------------------------------------------- extractors

def test_default_extractor_is_the_35d_baseline():
    ext = A.get_extractor()
    assert isinstance(ext, A.LibrosaFeatures) and isinstance(ext, A.FeatureExtractor)
    y = A.click_track(120, 1.5, SR)
    out = ext(y, SR)
    assert out.shape == (45, ext.dim) and ext.fps == A.FEATURE_FPS
    np.testing.assert_array_equal(out, A.music_features(y, SR))


def test_jukebox_and_unknown_extractors_explain_themselves():
    with pytest.raises(MrdError, match="(?s)Jukebox.*not shipped.*register_extractor"):
        A.get_extractor("jukebox")
    with pytest.raises(MrdError, match="unknown extractor 'mel'.*librosa"):
        A.get_extractor("mel")


def test_register_extractor(monkeypatch):
    class Energy:
        name, dim, fps = "energy", 1, 30

        def __call__(self, audio, sr):
            return np.ones((A.n_feature_frames(len(audio), sr), 1), np.float32)

    monkeypatch.setitem(A._EXTRACTORS, "energy", Energy)
    ext = A.get_extractor("energy")
    assert isinstance(ext, A.FeatureExtractor)
    assert ext(np.ones(SR), SR).shape == (30, 1)


def test_warmup_returns_seconds():
    assert A.warmup() >= 0.0
