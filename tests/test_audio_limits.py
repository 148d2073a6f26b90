"""Music inputs an adversary tried (issue 29): memory bounded by rate x duration, only regular
files read (no playlist, device, FIFO or stdin), valid wavs and FLACs with placeholder lengths
read, corrupt block sizes refused, array rates checked, soundtrack write failures explained.

Crafted files are built here: big ones as sparse files (a header and a hole), so the tests stay
fast and use no disk."""
from __future__ import annotations

import os
import struct
import subprocess
import sys
import textwrap
import tracemalloc
import warnings

import numpy as np
import pytest
import soundfile as sf

from mrdlib import audio as A
from mrdlib.errors import AudioError, DataError, MrdError, TruncatedAudioWarning
from mrdlib.music import Music

SR = 22050
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _tone(seconds=4.0, sr=SR, channels=1, amp=0.5):
    t = np.arange(int(round(seconds * sr))) / sr
    y = amp * np.sin(2 * np.pi * 440 * t)
    return (y if channels == 1 else np.stack([y * (1 - 0.1 * c) for c in range(channels)],
                                             axis=1)).astype(np.float32)


def _wav(path, y=None, sr=SR, subtype="PCM_16"):
    sf.write(path, _tone() if y is None else y, sr, subtype=subtype, format="WAV")
    return path


def _sparse_wav(path, rate, channels, seconds, bits=16):
    """A PCM wav whose header declares ``seconds`` of audio, followed by a hole of that size."""
    block = channels * bits // 8
    size = int(rate * seconds) * block
    header = (b"RIFF" + struct.pack("<I", 36 + size) + b"WAVE" + b"fmt " +
              struct.pack("<IHHIIHH", 16, 1, channels, rate, rate * block, block, bits) +
              b"data" + struct.pack("<I", size))
    with open(path, "wb") as f:
        f.write(header)
        f.truncate(len(header) + size)
    return path


class Decoded(BaseException):
    """Not an Exception: the soundfile path's fallback to ffmpeg does not catch it."""


def _no_decoding(monkeypatch):
    def refuse(*args, **kwargs):
        raise Decoded("decoded a file whose header should have been refused")
    monkeypatch.setattr(sf, "read", refuse)
    monkeypatch.setattr(A, "_decode_with_soundfile", refuse, raising=False)
    monkeypatch.setattr(A, "_decode_with_ffmpeg", refuse)


def _force_ffmpeg(monkeypatch):
    def unreadable(*args, **kwargs):
        raise RuntimeError("pretend libsndfile cannot read it")
    monkeypatch.setattr(sf, "info", unreadable)


def _run(code: str, timeout: float = 120, **kwargs) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=ROOT + os.pathsep + os.environ.get("PYTHONPATH", ""))
    env.update(kwargs.pop("env", {}))
    r = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True,
                       timeout=timeout, env=env, **kwargs)
    r.stdout, r.stderr = r.stdout.decode(errors="replace"), r.stderr.decode(errors="replace")
    return r


def _strict_load(path, sr=SR):
    with warnings.catch_warnings():
        warnings.simplefilter("error", TruncatedAudioWarning)
        return A.load_audio(path, sr)


# ------------------------------------------------------------------ memory: rate x duration

def test_hi_res_audio_beyond_the_memory_budget_is_refused_before_decoding(tmp_path, monkeypatch):
    # 384 kHz and 1799 s are each inside the limits; together 2.57 GiB of float32 samples.
    path = _sparse_wav(tmp_path / "hires.wav", 384_000, 1, 1799)
    _no_decoding(monkeypatch)
    with pytest.raises(AudioError) as e:
        A.load_audio(path, SR)
    assert str(e.value) == (
        f"{path}: expected at most 2 GiB of samples (4 bytes x rate x duration: 1398.1 s at "
        f"384000 Hz), found 1799.0 s at 384000 Hz (2.57 GiB); resample it to a lower rate or "
        f"cut it first")
    with pytest.raises(AudioError, match="hires.wav: expected at most 2 GiB of samples"):
        Music.load(path)


def test_a_30_minute_192_khz_stereo_master_passes_the_header_checks(tmp_path, monkeypatch):
    """Its channels are mixed a block at a time: 1.29 GiB of mono samples, under the budget."""
    path = _sparse_wav(tmp_path / "master.wav", 192_000, 2, 1799)

    class Reached(BaseException):          # not an Exception: no fallback to ffmpeg
        pass

    def stop(source):
        raise Reached(source)
    monkeypatch.setattr(A, "_decode_with_soundfile", stop)
    with pytest.raises(Reached):
        A.read_audio(path)


def test_memory_budget_is_rate_times_duration(tmp_path, monkeypatch):
    monkeypatch.setattr(A, "MAX_DECODE_BYTES", 4 * SR * 3)          # 3 s at 22050 Hz
    ok = _wav(tmp_path / "ok.wav", _tone(2.9))
    assert A.read_audio(ok)[0].size == int(round(2.9 * SR))
    long = _wav(tmp_path / "long.wav", _tone(3.1))
    _no_decoding(monkeypatch)
    with pytest.raises(AudioError) as e:
        A.read_audio(long)
    assert str(e.value) == (
        f"{long}: expected at most 0.000246 GiB of samples (4 bytes x rate x duration: 3.0 s at "
        f"22050 Hz), found 3.1 s at 22050 Hz (0.00 GiB); resample it to a lower rate or cut it "
        f"first")


def _traced_peak(fn):
    tracemalloc.start()
    try:
        out = fn()
        return out, tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


@pytest.mark.parametrize("decoder", ["soundfile", "ffmpeg"])
def test_decoding_allocates_about_one_mono_float32_copy(tmp_path, monkeypatch, decoder):
    """Before: (N, C) float32, then a float64 mean (soundfile), or ffmpeg's output bytes and a
    copy of them: 5 and 2 mono copies of a stereo song. Now the mono float32 samples, plus a
    block (soundfile) or 1 % and a second of slack (ffmpeg)."""
    rate, seconds = 48000, 20.0
    path = _wav(tmp_path / "stereo.wav", _tone(seconds, rate, channels=2), rate, "FLOAT")
    want = sf.read(path, dtype="float32")[0].mean(axis=1, dtype=np.float64).astype(np.float32)
    if decoder == "ffmpeg":
        _force_ffmpeg(monkeypatch)
    (y, r), peak = _traced_peak(lambda: A.read_audio(path))
    mono = 4 * int(rate * seconds)
    assert r == rate and y.nbytes == mono
    assert peak < mono * 1.02 + 4 * rate + (2 << 20)
    if decoder == "soundfile":
        assert y.tobytes() == want.tobytes()                   # the same numbers as before


def test_integer_arrays_are_mixed_a_block_at_a_time():
    """Before: every channel as float64, twice (cast, then divided). Now the float64 mono
    samples, their float32 copy and a block."""
    n = 20 * SR
    pcm = (_tone(20.0, channels=2) * 30000).astype(np.int16)
    y, peak = _traced_peak(lambda: A.load_audio(pcm, SR))
    assert y.size == n and peak < 12 * n + (4 << 20)


@pytest.mark.parametrize("channels", [2, 12])
def test_block_decoding_gives_the_samples_of_one_read(tmp_path, channels):
    """Blocks of DECODE_BLOCK_FRAMES, the last one a single frame: the same mono samples, to the
    bit, as reading the file at once and averaging (what the features were computed from)."""
    n = A.DECODE_BLOCK_FRAMES + 1
    rng = np.random.default_rng(channels)
    x = (0.3 * rng.standard_normal((n, channels))).astype(np.float32)
    path = _wav(tmp_path / "multi.wav", x, 16000, "FLOAT")
    whole = sf.read(path, dtype="float32", always_2d=True)[0]
    y, _ = A.read_audio(path)
    assert y.tobytes() == whole.mean(axis=1, dtype=np.float64).astype(np.float32).tobytes()
    pcm = (x * 20000).astype(np.int16)
    mono = A._to_mono(pcm, "pcm")
    assert mono.tobytes() == (pcm.astype(np.float64) / 32767.0).mean(axis=1).tobytes()


def test_a_flac_without_a_length_is_bounded_while_it_is_decoded(tmp_path, monkeypatch):
    path = _flac_without_length(tmp_path, _tone(4.0))
    monkeypatch.setattr(A, "MAX_DECODE_BYTES", 4 * SR * 3)
    with pytest.raises(AudioError) as e:
        A.read_audio(path)
    assert str(e.value) == (f"{path}: expected at most 0.000246 GiB of samples (3.0 s at 22050 "
                            f"Hz), found more (the header gives no length); resample it to a "
                            f"lower rate or cut it first")


# ------------------------------------------------------------------ only regular files

@pytest.mark.parametrize("device", ["/dev/zero", "/dev/urandom", "/dev/null"])
def test_devices_are_not_regular_files(device):
    if not os.path.exists(device):
        pytest.skip(f"no {device}")
    for load in (lambda: A.load_audio(device, SR), lambda: Music.load(device)):
        with pytest.raises(AudioError) as e:
            load()
        assert str(e.value) == (f"{device}: expected an audio file, found a character device, "
                                f"not a regular file")


def test_a_fifo_is_not_a_regular_file_and_is_never_opened(tmp_path):
    if not hasattr(os, "mkfifo"):
        pytest.skip("no FIFOs here")
    fifo = tmp_path / "song.wav"
    os.mkfifo(fifo)                          # opening it would block: nobody writes to it
    with pytest.raises(AudioError) as e:
        Music.load(fifo)
    assert str(e.value) == f"{fifo}: expected an audio file, found a FIFO (named pipe), not a " \
                           f"regular file"


def _live_playlist(tmp_path):
    """An HLS playlist with one local 4 s segment and no #EXT-X-ENDLIST: live, so ffmpeg waits
    for more segments forever."""
    import imageio_ffmpeg
    wav = _wav(tmp_path / "seg.wav")
    subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-v", "error", "-y", "-i", str(wav),
                    "-c:a", "aac", str(tmp_path / "seg0.ts")], check=True)
    path = tmp_path / "live.m3u8"
    path.write_text("#EXTM3U\n#EXT-X-VERSION:3\n#EXT-X-TARGETDURATION:4\n"
                    "#EXT-X-MEDIA-SEQUENCE:0\n#EXTINF:4.0,\nseg0.ts\n")
    return path


def test_a_live_playlist_is_refused_not_waited_on(tmp_path):
    path = _live_playlist(tmp_path)
    with pytest.raises(AudioError) as e:
        A.load_audio(path, SR)
    assert str(e.value) == (f"{path}: expected an audio file, found a playlist (#EXTM3U); "
                            f"playlists and streams are not read: give the audio file itself")
    # ffmpeg itself only reads audio demuxers: a playlist the check above missed is refused too
    # (run apart: without the whitelist ffmpeg would wait for the next segment forever).
    r = _run(f"""
        from mrdlib import audio as A
        from mrdlib.errors import AudioError
        try:
            A._decode_with_ffmpeg({str(path)!r}, (22050, 4.0))
        except AudioError as e:
            print("refused:", e)
        """, timeout=60)
    assert r.returncode == 0, r.stderr
    assert r.stdout == ("refused: not an audio file format (playlists, stream descriptions and "
                        "image or subtitle formats are not read)\n")
    with pytest.raises(AudioError) as e:
        A._ffmpeg_probe(str(path))
    assert str(e.value) == ("not an audio file format (playlists, stream descriptions and image "
                            "or subtitle formats are not read)")


def test_an_ffconcat_list_is_not_read_as_music(tmp_path):
    _wav(tmp_path / "other.wav")
    path = tmp_path / "list.wav"
    path.write_text("ffconcat version 1.0\nfile other.wav\n")
    with pytest.raises(AudioError) as e:
        A.load_audio(path, SR)
    assert str(e.value).startswith(f"{path}: could not decode the audio (corrupt or unsupported "
                                   f"format); soundfile said: ")
    assert str(e.value).endswith("; ffmpeg said: not an audio file format (playlists, stream "
                                 "descriptions and image or subtitle formats are not read)")


@pytest.mark.parametrize("name", ["-", "-i.wav"])
def test_a_file_named_like_stdin_or_an_option_is_read_as_a_file(tmp_path, name):
    """With stdin held open and empty, as a terminal's: a decoder reading stdin would wait."""
    _wav(tmp_path / name, _tone(2.0))
    code = f"""if True:
        import soundfile as sf
        from mrdlib import audio as A
        print(A.read_audio({name!r})[0].size)
        def unreadable(*a, **k):
            raise RuntimeError("pretend libsndfile cannot read it")
        sf.info = unreadable
        print(A.read_audio({name!r})[0].size)
        """
    env = dict(os.environ, PYTHONPATH=ROOT + os.pathsep + os.environ.get("PYTHONPATH", ""))
    with subprocess.Popen([sys.executable, "-c", code], cwd=tmp_path, env=env, text=True,
                          stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                          stderr=subprocess.PIPE) as proc:
        try:
            rc = proc.wait(timeout=60)                  # stdin stays open meanwhile
        except subprocess.TimeoutExpired:
            proc.kill()
            pytest.fail("reading a file named like stdin waited for stdin")
        out, err = proc.stdout.read(), proc.stderr.read()
    assert rc == 0, err
    assert out.split() == [str(2 * SR)] * 2


# ------------------------------------------------------------------ valid files read correctly

def _patched(tmp_path, name, edits):
    data = bytearray(_wav(tmp_path / "src.wav").read_bytes())
    assert data[36:40] == b"data"
    for at, value in edits.items():
        data[at:at + 4] = struct.pack("<I", value)
    path = tmp_path / name
    path.write_bytes(bytes(data))
    return path


@pytest.mark.parametrize("data_size, riff_size", [
    (0x7FFFFFFF, None), (0xFFFFFFFF, 0xFFFFFFFF), (0, None), (0, 0)])
def test_placeholder_wav_sizes_mean_to_the_end_of_the_file(tmp_path, monkeypatch, data_size,
                                                           riff_size):
    """As piped writers leave them: the 4 s of samples are read, with no warning."""
    edits = {40: data_size} if riff_size is None else {40: data_size, 4: riff_size}
    path = _patched(tmp_path, "piped.wav", edits)
    want = _strict_load(tmp_path / "src.wav")
    assert want.size == 4 * SR
    assert _strict_load(path).tobytes() == want.tobytes()
    m = Music.load(path)
    assert m.n_frames == 120 and m.sr == SR
    _force_ffmpeg(monkeypatch)
    assert _strict_load(path).size == 4 * SR


def test_a_cut_off_wav_with_an_honest_header_still_warns(tmp_path):
    src = _wav(tmp_path / "src.wav")
    cut = tmp_path / "cut.wav"
    cut.write_bytes(src.read_bytes()[:44 + 2 * 2 * SR])              # 2 of 4 s
    with pytest.warns(TruncatedAudioWarning, match="declares 4.000 s, only 2.000 s"):
        assert A.load_audio(cut, SR).size == 2 * SR


def _flac_without_length(tmp_path, y):
    """A FLAC whose STREAMINFO says total_samples 0 (allowed by the spec: unknown)."""
    full = tmp_path / "full.flac"
    sf.write(full, y, SR, format="FLAC")
    data = bytearray(full.read_bytes())
    assert data[:4] == b"fLaC" and data[4] & 0x7F == 0                  # STREAMINFO first
    info = int.from_bytes(data[18:26], "big")
    assert info & ((1 << 36) - 1) == len(y)
    data[18:26] = (info & ~((1 << 36) - 1)).to_bytes(8, "big")
    path = tmp_path / "unknown.flac"
    path.write_bytes(bytes(data))
    return path


def test_a_flac_with_total_samples_0_is_read_whole(tmp_path):
    path = _flac_without_length(tmp_path, _tone(4.0))
    want = _strict_load(tmp_path / "full.flac")
    y = _strict_load(path)
    assert y.size == want.size == 4 * SR
    assert y.tobytes() == want.tobytes()
    assert Music.load(path).n_frames == 120


# ------------------------------------------------------------------ corrupt headers

@pytest.mark.parametrize("bits, align, expected", [(7, 2, 1), (12, 4, 2), (0, 2, 0),
                                                   (24, 4, 3)])
def test_a_block_size_that_disagrees_with_the_bits_is_refused(tmp_path, monkeypatch, bits,
                                                                 align, expected):
    path = _patched(tmp_path, "odd.wav", {})
    data = bytearray(path.read_bytes())
    data[32:36] = struct.pack("<HH", align, bits)
    path.write_bytes(bytes(data))
    _no_decoding(monkeypatch)
    with pytest.raises(AudioError) as e:
        A.load_audio(path, SR)
    assert str(e.value) == (f"{path}: corrupt wav header: expected {expected} bytes per sample "
                            f"frame (1 channel(s) of {bits} bits), found a block size of {align} "
                            f"bytes")


# ------------------------------------------------------------------ arrays and features

@pytest.mark.parametrize("sr, found", [
    (True, "True (bool)"), (1, "1 Hz"), ("22050", "'22050' (str)"), (1e9, "1000000000.0 Hz"),
    (float("nan"), "nan Hz"), (-22050, "-22050 Hz"), (None, "None (NoneType)")])
def test_array_sample_rates_are_checked(sr, found):
    y = _tone(1.0)
    with pytest.raises(AudioError) as e:
        A.load_audio(y, sr)
    assert str(e.value) == f"load_audio sr: expected a sample rate from 1000 to 384000 Hz, " \
                           f"found {found}"
    if sr is not None:                                  # source_sr=None: the same as sr
        with pytest.raises(AudioError) as e:
            A.load_audio(y, SR, source_sr=sr)
        assert str(e.value) == f"load_audio source_sr: expected a sample rate from 1000 to " \
                               f"384000 Hz, found {found}"
        with pytest.raises(AudioError) as e:
            Music.load(y, sr=sr)
        assert str(e.value) == f"music sr: expected a sample rate from 1000 to 384000 Hz, " \
                               f"found {found}"


def test_music_sr_must_be_whole_hz():
    with pytest.raises(DataError) as e:
        Music.load(_tone(1.0), sr=22050.5)
    assert str(e.value) == "music sr: expected a whole number of Hz, found 22050.5"
    assert Music.load(_tone(1.0), sr=22050.0).sr == SR


def test_array_length_and_memory_limits_apply_before_any_copy():
    # Views of one repeated sample: as long as the limits want, no memory.
    long = np.broadcast_to(np.float32(0.5), (1801 * 1000,))
    with pytest.raises(AudioError) as e:
        A.load_audio(long, 1000)
    assert str(e.value) == ("audio array: expected at most 1800 s of audio, found 1801.0 s "
                            "(1801000 samples at 1000 Hz)")
    with pytest.raises(AudioError, match=r"^audio array: expected at most 1800 s of audio"):
        Music.load(long, sr=1000)
    hires = np.broadcast_to(np.int16(1000), (1500 * 384_000, 2))
    with pytest.raises(AudioError) as e:
        A.load_audio(hires, 384_000)
    assert str(e.value).startswith("audio array: expected at most 2 GiB of samples (4 bytes x "
                                   "rate x duration: 1398.1 s at 384000 Hz), found 1500.0 s at "
                                   "384000 Hz (2.15 GiB)")
    upsampled = np.broadcast_to(np.float32(0.5), (1700 * 1000,))
    with pytest.raises(AudioError) as e:
        A.load_audio(upsampled, 384_000, source_sr=1000)
    assert str(e.value).startswith("audio array: expected at most 2 GiB of samples (4 bytes x "
                                   "rate x duration: 1398.1 s at 384000 Hz), found 1700.0 s "
                                   "resampled to 384000 Hz (2.43 GiB)")


def test_features_with_nan_are_refused():
    f = np.zeros((30, 35), np.float32)
    f[3, 4] = np.nan
    with pytest.raises(DataError) as e:
        Music.from_features(f)
    assert str(e.value) == "features: expected finite values, found 1 NaN/inf entries of 1050"
    with pytest.raises(DataError, match=r"^song.npy: expected a numeric array, found 'x' \(str"):
        Music.from_features("x", source="song.npy")
    m = Music.load(_tone(1.0), sr=SR)
    extra = np.zeros((30, 4))
    extra[0, 0] = np.inf
    with pytest.raises(DataError) as e:
        Music.with_features(m, extra, source="jukebox.npy")
    assert str(e.value) == "jukebox.npy: expected finite values, found 1 NaN/inf entries of 120"


# ------------------------------------------------------------------ the soundtrack

def test_a_full_tmpdir_while_the_soundtrack_is_written_is_one_line_and_leaves_nothing(tmp_path):
    """RLIMIT_FSIZE (``ulimit -f``) stands in for a full disk: the 960 kB soundtrack cannot be
    written, the few kB of video can."""
    tmpdir = tmp_path / "tmp"
    tmpdir.mkdir()
    out = tmp_path / "dance.mp4"
    r = _run(f"""
        import resource
        import numpy as np
        from mrdlib.render.video import write_video
        resource.setrlimit(resource.RLIMIT_FSIZE, (200_000, 200_000))
        frames = np.zeros((30, 16, 16, 3), np.uint8)
        audio = (0.1 * np.sin(np.arange(480_000) / 5)).astype(np.float32)
        try:
            write_video(frames, {str(out)!r}, 3, audio, 48000)
        except OSError as e:              # the CLI's one line: "cannot write the output (...)"
            print(e.filename, "|", e.strerror)
        """, env={"TMPDIR": str(tmpdir)})
    assert r.returncode == 0, r.stderr
    assert r.stdout == (f"{out} | could not write the soundtrack (libsndfile: System error.)\n")
    assert not out.exists() and os.listdir(tmp_path) == ["tmp"] and os.listdir(tmpdir) == []


def test_only_our_errors_escape_for_every_case_here(tmp_path):
    """The cases above raise MrdError subclasses (the CLI's one-line exit 2), never a bare
    ValueError, TypeError or MemoryError."""
    for call in (lambda: A.load_audio(_tone(1.0), "x"), lambda: Music.load(_tone(1.0), sr=True),
                 lambda: A.load_audio("/dev/zero", SR)):
        with pytest.raises(MrdError):
            call()
