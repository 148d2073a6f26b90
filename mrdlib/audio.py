"""Audio loading, music features and beats: the music side of every model in the course.

The paper (MotionRAG-Diff, Sec. 3.3) conditions its diffusion model on music features and music
beats; like EDGE, its baseline features are 35 numbers per frame at the motion's 30 fps:

    [ onset envelope (1) | MFCC (20) | chroma CENS (12) | onset peaks (1) | beats (1) ]

(the last two one-hot), computed with librosa at ``FEATURE_SR = 30 * 512 = 15360`` Hz and hop 512
so that one STFT hop is exactly one motion frame (the settings of EDGE's ``baseline_features.py``;
the code here is our own). Beats come from the dynamic-programming beat tracker (Ellis 2007) of
``mrdlib.beats``, run on the onset envelope with tightness 100: librosa's ``beat_track``, frame
for frame, with one tempo per song; ``beat_track(..., tracker="dynamic")`` follows tempo changes.

Glossary: ``N`` audio samples, ``T`` frames at 30 fps, ``B`` beats. Times are in seconds.

Jukebox features (4800-D, used by EDGE) need a 5 GB model and are not shipped; the extractor is
pluggable (``FeatureExtractor``, ``register_extractor``) so they can be added without touching the
models.
"""
from __future__ import annotations

import contextlib
import numbers
import os
import re
import shutil
import stat
import subprocess
import tempfile
import warnings
from dataclasses import dataclass
from typing import Callable, Protocol, runtime_checkable

import numpy as np

from . import beats as beat_tracking
from .beats import START_BPM  # noqa: F401 (the tracker's tempo prior, re-exported)
from .beats import TIGHTNESS as BEAT_TIGHTNESS
from .errors import AudioError, MrdError, TruncatedAudioWarning, describe
from .io_utils import file_kind

FEATURE_FPS = 30                      #: frames per second of every music feature (= motion fps)
HOP = 512                             #: STFT hop in samples at FEATURE_SR: one hop = one frame
FEATURE_SR = FEATURE_FPS * HOP        #: 15360 Hz, EDGE's analysis rate
N_MUSIC_FEATURES = 35                 #: width of the baseline features
N_MFCC = 20
N_CHROMA = 12
CENS_BINS = 3 * N_CHROMA              #: CQT bins per octave under chroma_cens (librosa default)
TUNING_EXCERPT_S, TUNING_EXCERPTS = 10.0, 6   #: tuning of long songs from 6 excerpts of 10 s
MIN_DURATION_S = 0.5                  #: shorter audio cannot hold a beat; refused by load_audio
SILENCE_PEAK = 1e-4                   #: peak |amplitude| below this (-80 dBFS) counts as silent
MAX_PEAK = 1e6                        #: peak |amplitude| above this is not audio (float PCM is +-1)
MIN_FILE_SR, MAX_FILE_SR = 1000, 384000   #: sample rates a file's header may declare
MAX_DURATION_S = 30 * 60              #: longest audio a file may declare (checked before decoding)
#: Most memory the mono float32 samples of one song may take (4 bytes x rate x seconds, checked
#: before decoding): 30 minutes up to 298 kHz, 23 minutes at 384 kHz. Channels are decoded and
#: mixed a block at a time, so they do not count.
MAX_DECODE_BYTES = 2 << 30
DECODE_BLOCK_FRAMES = 1 << 16         #: frames decoded (and mixed to mono) at a time
UNKNOWN_FRAMES = 1 << 62              #: libsndfile's frame count for "unknown" (a FLAC's 0)

#: Which columns of ``music_features`` hold which feature, for plotting parts.
FEATURE_SLICES: dict[str, slice] = {
    "onset_env": slice(0, 1),
    "mfcc": slice(1, 1 + N_MFCC),
    "chroma": slice(1 + N_MFCC, 1 + N_MFCC + N_CHROMA),
    "onset_peaks": slice(33, 34),
    "beats": slice(34, 35),
}
BEAT_COLUMN = FEATURE_SLICES["beats"].start   #: the one-hot beat column (34) of ``music_features``
SPECTROGRAM_SR = 16000                #: audio rate of the spectrogram music encoder (Wav2CLIP)
_PITCH_CLASSES = ("C", "C#", "D", "D#", "E", "F", "F#", "G", "G#", "A", "A#", "B")
#: One name per column of ``music_features``.
FEATURE_NAMES: tuple[str, ...] = (
    ("onset_env",)
    + tuple(f"mfcc_{i}" for i in range(N_MFCC))
    + tuple(f"chroma_{p}" for p in _PITCH_CLASSES)
    + ("onset_peak", "beat")
)
assert len(FEATURE_NAMES) == N_MUSIC_FEATURES


# --------------------------------------------------------------------------------------------
# Loading
# --------------------------------------------------------------------------------------------

def load_audio(path_or_array, sr: int, *, source_sr: int | None = None,
               min_duration_s: float = MIN_DURATION_S) -> np.ndarray:
    """Load audio as mono float32 at ``sr`` Hz, shape ``(N,)``.

    ``path_or_array`` is a regular file (wav, flac, ogg, mp3, or another audio format ffmpeg
    decodes; not a playlist, stream or device) or an array: ``(N,)`` mono, or 2-D
    stereo/multichannel with channels on the shorter axis (``(N, C)`` as soundfile returns or
    ``(C, N)`` as librosa does). ``source_sr`` is the array's rate (default: ``sr``); for files
    the file's own rate is used. Channels are averaged; resampling uses soxr (librosa's
    ``soxr_hq``).

    Raises ``AudioError`` naming the file for missing, empty, non-regular, corrupt, non-finite,
    silent (peak below ``SILENCE_PEAK``), too loud to be audio (peak above ``MAX_PEAK``) or too
    short (< ``min_duration_s``) input; for a sample rate (the file header's, ``sr`` or
    ``source_sr``) outside ``MIN_FILE_SR``..``MAX_FILE_SR``, more than ``MAX_DURATION_S``
    seconds, or more than ``MAX_DECODE_BYTES`` of samples (rate x duration x 4 bytes, at the
    higher of the two rates), all checked before decoding or resampling. A file holding fewer
    samples than its header declares gives a ``TruncatedAudioWarning`` and its readable part.
    """
    sr = check_sample_rate("load_audio sr", sr)
    if isinstance(path_or_array, (str, os.PathLike)):
        name = os.fspath(path_or_array)
        data, rate = _read_file(name)
    else:
        name = "audio array"
        data = np.asarray(path_or_array)
        rate = sr if source_sr is None else check_sample_rate("load_audio source_sr", source_sr)
        if data.dtype.kind not in "fiu":
            raise AudioError(f"{name}: expected a numeric array of samples, "
                             f"found dtype {data.dtype}")
        _check_array_size(data, rate, name)
    _check_decode_memory(name, sr, _n_samples(data) / rate, what="resampled to")
    y = _to_mono(data, name)
    _check_signal(y, rate, name, min_duration_s)
    y = y.astype(np.float32, copy=False)       # after the checks: huge float64 would become inf
    if rate != sr:
        import librosa
        y = librosa.resample(y, orig_sr=rate, target_sr=sr, res_type="soxr_hq")
    return np.ascontiguousarray(y, dtype=np.float32)


def read_audio(path, *, min_duration_s: float = MIN_DURATION_S) -> tuple[np.ndarray, int]:
    """Decode a file once at its own rate: ``(y (N,) mono float32, rate)``, with every check of
    ``load_audio`` (header, damage, silence, loudness, length, memory) and the file named in
    errors."""
    name = os.fspath(path)
    data, rate = _read_file(name)
    y = _to_mono(data, name)
    _check_signal(y, rate, name, min_duration_s)
    return np.ascontiguousarray(y, dtype=np.float32), int(rate)


def check_sample_rate(name: str, value):
    """``value`` if it is a real number (not bool) from ``MIN_FILE_SR`` to ``MAX_FILE_SR`` Hz,
    else ``AudioError`` naming ``name`` (a rate of 1 Hz or ``True`` would make resampling
    allocate gigabytes; a string would fail deep inside)."""
    real = isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))
    if not real or not MIN_FILE_SR <= value <= MAX_FILE_SR:
        found = describe(value) if not real else f"{value!r} Hz"
        raise AudioError(f"{name}: expected a sample rate from {MIN_FILE_SR} to {MAX_FILE_SR} "
                         f"Hz, found {found}")
    return value


def _n_samples(data: np.ndarray) -> int:
    """Samples per channel of ``(N,)``, ``(N, C)`` or ``(C, N)`` (channels on the shorter axis)."""
    return int(max(data.shape)) if data.ndim == 2 else int(data.shape[0]) if data.ndim else 0


def _check_array_size(data: np.ndarray, rate, name: str) -> None:
    """The limits of a file's header, for an array: at most ``MAX_DURATION_S`` seconds and
    ``MAX_DECODE_BYTES`` of mono samples at ``rate``."""
    n = _n_samples(data)
    if n / rate > MAX_DURATION_S:
        raise AudioError(f"{name}: expected at most {MAX_DURATION_S:g} s of audio, found "
                         f"{n / rate:.1f} s ({n} samples at {rate:g} Hz)")
    _check_decode_memory(name, rate, n / rate)


def _check_decode_memory(name: str, rate, seconds: float, what: str = "at") -> None:
    """Refuse, before allocating, audio whose mono float32 samples at ``rate`` would take more
    than ``MAX_DECODE_BYTES`` (a file's channels are mixed a block at a time, so they do not
    count)."""
    need = 4.0 * rate * seconds
    if need > MAX_DECODE_BYTES:
        raise AudioError(f"{name}: expected at most {MAX_DECODE_BYTES / 2**30:.3g} GiB of samples "
                         f"(4 bytes x rate x duration: {MAX_DECODE_BYTES / 4 / rate:.1f} s at "
                         f"{rate:g} Hz), found {seconds:.1f} s {what} {rate:g} Hz "
                         f"({need / 2**30:.2f} GiB); resample it to a lower rate or cut it first")


def _read_file(path: str) -> tuple[np.ndarray, int]:
    """Decode ``path`` to ``(mono samples (N,), rate)``: soundfile first, then ffmpeg.

    Only a regular file is read (``_regular_file``: no device, FIFO, playlist or stdin; a name
    starting with ``-`` is a file). The header (soundfile's, else ffmpeg's; a wav's own, read by
    ``_wav_header``) is checked before decoding (``_check_rate``, ``_check_declared_duration``,
    ``_check_decode_memory``); the samples read are compared with the length it declares
    (``_warn_if_truncated``). Samples are decoded and mixed to mono a block at a time.
    """
    real = _regular_file(path)
    wav = _wav_header(path, real)
    import soundfile as sf
    with contextlib.ExitStack() as stack:
        source = real
        if wav is not None and wav.patch is not None:    # data size 0: libsndfile reads nothing
            source = stack.enter_context(_PatchedFile(real, *wav.patch))
        try:
            info = sf.info(source)
        except Exception as sf_error:  # libsndfile's error types vary by version; ffmpeg gets a go
            return _read_with_ffmpeg(path, real, sf_error, wav and wav.seconds)
        _check_rate(path, info.samplerate)
        if info.frames >= UNKNOWN_FRAMES:    # a FLAC with total_samples 0 (unknown): ffmpeg
            return _read_with_ffmpeg(path, real, "the header does not give the length", None)
        declared_s = max(info.frames / info.samplerate, (wav and wav.seconds) or 0.0)
        _check_declared_duration(path, declared_s)
        _check_decode_memory(path, info.samplerate, declared_s)
        try:
            y = _decode_with_soundfile(source)
        except Exception as sf_error:  # e.g. "flac decoder lost sync" in a cut-off file
            return _read_with_ffmpeg(path, real, sf_error, declared_s)
    _warn_if_truncated(path, len(y), info.samplerate, declared_s)
    return y, int(info.samplerate)


def _regular_file(path: str) -> str:
    """``path`` made absolute (so that ``-`` or ``-x`` is a file to both decoders, never stdin or
    an option), after refusing a missing, unreadable, empty or non-regular file (a device such as
    ``/dev/zero``, a FIFO, a socket: they never end, or block) and a playlist."""
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise AudioError(f"{path}: audio file not found") from None
    except OSError as e:
        raise AudioError(f"{path}: could not read the audio file: {e.strerror or e}") from None
    if stat.S_ISDIR(st.st_mode):
        raise AudioError(f"{path}: expected an audio file, found a directory")
    if not stat.S_ISREG(st.st_mode):
        raise AudioError(f"{path}: expected an audio file, found {file_kind(st.st_mode)}, "
                         f"not a regular file")
    if st.st_size == 0:
        raise AudioError(f"{path}: audio file is empty (0 bytes)")
    real = os.path.abspath(path)
    try:
        with open(real, "rb") as f:
            head = f.read(16)
    except OSError as e:
        raise AudioError(f"{path}: could not read the audio file: {e.strerror or e}") from None
    if head.lstrip(b"\xef\xbb\xbf").startswith(b"#EXTM3U"):
        raise AudioError(f"{path}: expected an audio file, found a playlist (#EXTM3U); "
                         f"playlists and streams are not read: give the audio file itself")
    return real


def _decode_with_soundfile(source) -> np.ndarray:
    """All frames of ``source`` (a path or ``_PatchedFile``), mono float32, decoded and mixed a
    block of ``DECODE_BLOCK_FRAMES`` at a time: the channels never take memory of their own."""
    import soundfile as sf
    with sf.SoundFile(source) as f:
        total, block = f.frames, min(DECODE_BLOCK_FRAMES, max(1, f.frames))
        y = np.empty(total, np.float32)
        buf = np.empty((block, f.channels), np.float32)
        n = 0
        while n < total:
            got = f.read(min(block, total - n), dtype="float32", always_2d=True,
                         out=buf[:min(block, total - n)])
            if len(got) == 0:
                break
            y[n:n + len(got)] = got.mean(axis=1, dtype=np.float64)
            n += len(got)
    if n < total:
        y.resize(n, refcheck=False)
    return y


def _read_with_ffmpeg(path: str, real: str, sf_error,
                      declared_s: float | None = None) -> tuple[np.ndarray, int]:
    """The ffmpeg fallback of ``_read_file``: probe, check the header, decode, compare lengths."""
    def undecodable(ff_error):
        return AudioError(f"{path}: could not decode the audio (corrupt or unsupported format); "
                          f"soundfile said: {sf_error}; ffmpeg said: {ff_error}")
    try:
        rate, probed_s = _ffmpeg_probe(path, real)
    except AudioError as ff_error:
        raise undecodable(ff_error) from None
    _check_rate(path, rate)
    declared_s = max(declared_s or 0.0, probed_s or 0.0) or None
    if declared_s is not None:
        _check_declared_duration(path, declared_s)
        _check_decode_memory(path, rate, declared_s)
    try:
        y, rate = _decode_with_ffmpeg(path, (rate, declared_s), real)
    except _TooMuchAudio:
        raise
    except AudioError as ff_error:
        raise undecodable(ff_error) from None
    _warn_if_truncated(path, y.size, rate, declared_s)
    return y, rate


def _check_rate(path: str, rate) -> None:
    """Refuse, before decoding, a header's sample rate outside MIN_FILE_SR..MAX_FILE_SR."""
    if not MIN_FILE_SR <= rate <= MAX_FILE_SR:
        raise AudioError(f"{path}: expected a sample rate between {MIN_FILE_SR} and "
                         f"{MAX_FILE_SR} Hz in the file's header, found {rate} Hz")


def _check_declared_duration(path: str, declared_s: float) -> None:
    """Refuse, before decoding, a header declaring more than MAX_DURATION_S seconds."""
    if declared_s > MAX_DURATION_S:
        raise AudioError(f"{path}: expected at most {MAX_DURATION_S:g} s of audio, found a "
                         f"header declaring {declared_s:.1f} s")


#: Data sizes that wav writers leave when they cannot seek back (a pipe): "unknown, to the end".
WAV_PLACEHOLDER_SIZES = (0, 0x7FFFFFFF, 0xFFFFFFFF)
_PCM_TAGS = (1, 3, 0xFFFE)          # integer PCM, IEEE float, WAVE_FORMAT_EXTENSIBLE


@dataclass(frozen=True)
class _WavHeader:
    seconds: float | None           # what the data chunk holds (None: no data chunk found)
    patch: tuple | None             # (offset, bytes) that make libsndfile read a 0-size chunk


def _wav_header(path: str, real: str) -> _WavHeader | None:
    """A RIFF/WAVE file's own header, read before decoding (None for other formats).

    libsndfile reports the frames actually present, so a cut-off wav needs its own header read
    (``seconds``: the data chunk's size / block align / rate). A placeholder data size
    (``WAV_PLACEHOLDER_SIZES``, as piped writers leave it) larger than the file, or 0 with
    samples after it, means "to the end of the file": ``seconds`` is taken from the file's size,
    and a 0 is patched for libsndfile (which would read no samples). Refuses a PCM or float
    header whose block size disagrees with its channels and bits per sample (7 bits in 2-byte
    blocks would decode as 8-bit noise of twice the length).
    """
    import struct
    size_of_file = os.path.getsize(real)
    with open(real, "rb") as f:
        head = f.read(12)
        if len(head) < 12 or head[:4] != b"RIFF" or head[8:12] != b"WAVE":
            return None
        fmt = None
        for _ in range(64):                         # chunks before the data chunk
            chunk = f.read(8)
            if len(chunk) < 8:
                return _WavHeader(None, None)
            chunk_id, size = chunk[:4], struct.unpack("<I", chunk[4:])[0]
            if chunk_id == b"fmt ":
                body = f.read(min(size, 40))
                if len(body) >= 16:
                    fmt = struct.unpack("<HHIIHH", body[:16])
                    _check_wav_block(path, *fmt)
                f.seek(size + size % 2 - len(body), os.SEEK_CUR)
            elif chunk_id == b"data":
                if fmt is None or not fmt[4]:
                    return _WavHeader(None, None)
                rate, block_align = fmt[2], fmt[4]
                offset, rest = f.tell(), size_of_file - f.tell()
                patch = None
                if size in WAV_PLACEHOLDER_SIZES and (size > rest or (size == 0 and rest > 0)):
                    if size == 0:
                        patch = (offset - 4, struct.pack("<I", min(rest, 0xFFFFFFFF)))
                    size = rest
                return _WavHeader(size // block_align / rate if rate else None, patch)
            else:
                f.seek(size + size % 2, os.SEEK_CUR)
    return _WavHeader(None, None)


def _check_wav_block(path: str, tag: int, channels: int, rate: int, byte_rate: int,
                     block_align: int, bits: int) -> None:
    """A PCM/float wav's block (one sample of every channel) is ``channels x ceil(bits / 8)``
    bytes; a header that says otherwise is corrupt (its samples would be misread)."""
    if tag not in _PCM_TAGS or not channels:
        return
    expected = channels * ((bits + 7) // 8)
    if bits == 0 or block_align != expected:
        raise AudioError(f"{path}: corrupt wav header: expected {expected} bytes per sample frame "
                         f"({channels} channel(s) of {bits} bits), found a block size of "
                         f"{block_align} bytes")


class _PatchedFile:
    """A file read through soundfile's virtual I/O whose bytes at ``offset`` read as ``patch``
    (a wav's placeholder data size replaced by the real one); everything else as on disk."""

    def __init__(self, path: str, offset: int, patch: bytes):
        self._f, self._offset, self._patch = open(path, "rb"), offset, patch

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self._f.close()

    def seek(self, pos: int, whence: int = 0) -> int:
        return self._f.seek(pos, whence)

    def tell(self) -> int:
        return self._f.tell()

    def read(self, n: int = -1) -> bytes:
        start = self._f.tell()
        data = self._f.read(n)
        a = max(start, self._offset)
        b = min(start + len(data), self._offset + len(self._patch))
        if a >= b:
            return data
        data = bytearray(data)
        data[a - start:b - start] = self._patch[a - self._offset:b - self._offset]
        return bytes(data)


def _warn_if_truncated(path: str, n_read: int, rate: float, declared_s: float | None) -> None:
    """``TruncatedAudioWarning`` when more than 1 % (and 0.1 s) of the declared audio is missing."""
    read_s = n_read / rate
    if declared_s and declared_s - read_s > max(0.1, 0.01 * declared_s):
        warnings.warn(f"{path}: truncated audio: the header declares {declared_s:.3f} s, only "
                      f"{read_s:.3f} s could be read; using the readable {read_s:.3f} s",
                      TruncatedAudioWarning, stacklevel=4)


#: The ffmpeg demuxers music may be read with: audio (and audio-video) files. Playlists (hls),
#: stream descriptions (sdp, rtsp), concat lists, devices and image or subtitle formats are
#: not on it: they read other files or the network, or wait for more data forever.
FFMPEG_AUDIO_DEMUXERS = (
    "wav,w64,aiff,caf,au,voc,flac,mp3,ogg,aac,ac3,eac3,dts,dtshd,truehd,mlp,loas,amr,ape,wv,"
    "tta,tak,mpc,mpc8,shn,dsf,wsaud,xwma,oma,asf,mov,mp4,m4a,3gp,matroska,webm,avi,flv,mpegts,"
    "mpeg,nut,iff,ircam,nistsphere,sox,gsm")
_FFMPEG_INPUT = ("-nostdin", "-protocol_whitelist", "file",
                 "-format_whitelist", FFMPEG_AUDIO_DEMUXERS)
FFMPEG_PROBE_TIMEOUT_S = 120.0


def _ffmpeg_input(real: str) -> list[str]:
    """ffmpeg's options and input for the regular file ``real`` (absolute): the ``file:``
    protocol only (no network, stdin or ``concat:``), an audio demuxer only."""
    return [*_FFMPEG_INPUT, "-i", "file:" + real]


_NOT_ON_WHITELIST = "not on whitelist"            # ffmpeg's words for a refused demuxer
_NOT_AUDIO = ("not an audio file format (playlists, stream descriptions and image or subtitle "
              "formats are not read)")


class _TooMuchAudio(AudioError):
    """More decoded samples than ``MAX_DECODE_BYTES`` (a header without a length)."""


def _ffmpeg_probe(path: str, real: str | None = None) -> tuple[int, float | None]:
    """``(rate, duration_s or None)`` of the first audio stream, from ``ffmpeg -i``."""
    exe = _ffmpeg_exe()
    if exe is None:
        raise AudioError("no ffmpeg available (install imageio-ffmpeg)")
    real = real or os.path.abspath(path)
    # ffmpeg prints the stream info on stderr (and exits 1 without an output): read the rate.
    try:
        probe = subprocess.run([exe, "-hide_banner", *_ffmpeg_input(real)],
                               stdin=subprocess.DEVNULL, capture_output=True, text=True,
                               errors="replace", timeout=FFMPEG_PROBE_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        raise AudioError(f"no answer in {FFMPEG_PROBE_TIMEOUT_S:g} s") from None
    if _NOT_ON_WHITELIST in probe.stderr:
        raise AudioError(_NOT_AUDIO)
    rates = re.findall(r"Audio:.*?(\d+) Hz", probe.stderr)
    if not rates:
        lines = probe.stderr.strip().splitlines()
        raise AudioError(lines[-1] if lines else "no audio stream found")
    hms = re.search(r"Duration: (\d+):(\d\d):(\d\d(?:\.\d+)?)", probe.stderr)
    seconds = int(hms[1]) * 3600 + int(hms[2]) * 60 + float(hms[3]) if hms else None
    return int(rates[0]), seconds


def _decode_with_ffmpeg(path: str, probe: tuple | None = None,
                        real: str | None = None) -> tuple[np.ndarray, int]:
    """Decode with imageio-ffmpeg's bundled ffmpeg to mono float32 at the file's own rate.

    Returns ``(samples (N,), rate)``, at most ``MAX_DURATION_S`` seconds, read from ffmpeg's
    output into one growing buffer (no copy of the song) that may not pass ``MAX_DECODE_BYTES``
    (``_TooMuchAudio``, for files whose header gives no length); raises ``AudioError`` when
    ffmpeg is missing or fails. ``probe``: ``_ffmpeg_probe``'s answer, if already known.
    """
    real = real or os.path.abspath(path)
    rate, expected_s = probe or _ffmpeg_probe(path, real)
    # -ac 1 downmixes stereo as the mean of the channels, as _to_mono does.
    cmd = [_ffmpeg_exe(), "-v", "error", *_ffmpeg_input(real), "-vn", "-t", str(MAX_DURATION_S),
           "-f", "f32le", "-acodec", "pcm_f32le", "-ac", "1", "-ar", str(rate), "pipe:1"]
    cap = int(MAX_DECODE_BYTES // 4)
    guess = int(rate * (expected_s * 1.01 + 1.0)) if expected_s else rate * 60
    with tempfile.TemporaryFile() as err:
        proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                stderr=err)
        complete = False
        try:
            y, complete = _read_samples(proc.stdout, min(guess, cap), cap)
        finally:
            if not complete and proc.poll() is None:     # too much, or interrupted: stop it
                proc.kill()
            proc.stdout.close()
            rc = proc.wait()
        if not complete:
            raise _TooMuchAudio(f"{path}: expected at most {MAX_DECODE_BYTES / 2**30:.3g} GiB of "
                                f"samples ({cap / rate:.1f} s at {rate} Hz), found more (the "
                                f"header gives no length); resample it to a lower rate or cut "
                                f"it first")
        if rc != 0:
            err.seek(0)
            said = err.read().decode(errors="replace").strip()
            raise AudioError(_NOT_AUDIO if _NOT_ON_WHITELIST in said
                             else said[-300:] or "ffmpeg failed")
    return y, rate


def _read_samples(stream, n: int, cap: int) -> tuple[np.ndarray, bool]:
    """Little-endian float32 samples from ``stream`` until its end, into a buffer of ``n``
    samples grown in place (at most ``cap``): ``(samples, True)``, or ``(partial, False)`` when
    there were more than ``cap``."""
    buf = np.empty(max(n, 1), "<f4")
    got = 0                                             # bytes
    while True:
        if got == buf.nbytes:
            if buf.size >= cap:
                return buf, False
            buf.resize(min(cap, 2 * buf.size), refcheck=False)
        with memoryview(buf).cast("B") as view, view[got:] as rest:
            k = stream.readinto(rest)
        if not k:
            break
        got += k
    buf.resize(got // 4, refcheck=False)
    return buf.astype(np.float32, copy=False), True


def _ffmpeg_exe() -> str | None:
    try:
        import imageio_ffmpeg
        return imageio_ffmpeg.get_ffmpeg_exe()
    except Exception:  # not installed, or its binary is missing: fall back to the PATH
        return shutil.which("ffmpeg")


def _to_mono(data: np.ndarray, name: str) -> np.ndarray:
    """``(N,)``, ``(N, C)`` or ``(C, N)`` -> mono ``(N,)`` (mean of channels): float64 for
    float64 or integer input (cast to float32 once checked), else float32. Converted a block of
    ``DECODE_BLOCK_FRAMES`` samples at a time (no float64 copy of every channel)."""
    if data.size == 0:
        raise AudioError(f"{name}: audio holds no samples")
    if data.ndim not in (1, 2):
        raise AudioError(f"{name}: expected samples of shape (N,), (N, C) or (C, N), "
                         f"found shape {data.shape}")
    integer = data.dtype.kind in "iu"                   # integer PCM -> [-1, 1]
    keep = np.float64 if integer or data.dtype == np.float64 else np.float32
    if data.ndim == 1 and not integer:
        return data.astype(keep, copy=False)
    time_axis = 0 if data.ndim == 1 or data.shape[1] <= data.shape[0] else 1
    n = data.shape[time_axis]
    out = np.empty(n, keep)
    scale = float(np.iinfo(data.dtype).max) if integer else 1.0
    for a in range(0, n, DECODE_BLOCK_FRAMES):
        block = data[a:a + DECODE_BLOCK_FRAMES] if time_axis == 0 else \
            data[:, a:a + DECODE_BLOCK_FRAMES]
        if integer:
            block = block.astype(np.float64) / scale
        out[a:a + DECODE_BLOCK_FRAMES] = block if data.ndim == 1 else \
            block.mean(axis=1 - time_axis, dtype=np.float64)
    return out


def _check_signal(y: np.ndarray, rate: float, name: str, min_duration_s: float) -> None:
    bad, peak = 0, 0.0
    for a in range(0, y.size, DECODE_BLOCK_FRAMES):     # no (N,) temporaries
        block = y[a:a + DECODE_BLOCK_FRAMES]
        finite = np.isfinite(block)
        bad += block.size - int(np.count_nonzero(finite))
        if not bad:
            peak = max(peak, float(np.abs(block).max()))
    if bad:
        raise AudioError(f"{name}: expected finite samples, found {bad} NaN/inf of {y.size}")
    duration = y.size / rate
    if duration < min_duration_s:
        raise AudioError(f"{name}: audio too short to analyse: expected at least "
                         f"{min_duration_s:g} s, found {duration:.3f} s "
                         f"({y.size} samples at {rate:g} Hz)")
    if peak < SILENCE_PEAK:
        raise AudioError(f"{name}: audio is silent: peak amplitude {peak:.2e} is below "
                         f"{SILENCE_PEAK:.0e} (-80 dBFS)")
    if peak > MAX_PEAK:
        raise AudioError(f"{name}: expected samples in [-1, 1] (float PCM), found peak "
                         f"amplitude {peak:.3g}, above {MAX_PEAK:.0e}: not audio")


# --------------------------------------------------------------------------------------------
# Frames, onsets and beats
# --------------------------------------------------------------------------------------------

def n_feature_frames(n_samples: int, sr: float, fps: float = FEATURE_FPS) -> int:
    """Frames covering ``n_samples`` at ``sr``: ``T = floor(N / sr * fps)`` (exact for integers)."""
    if float(sr).is_integer() and float(fps).is_integer():
        return (int(n_samples) * int(fps)) // int(sr)
    return int(np.floor(n_samples / sr * fps))


def _fit_frames(x: np.ndarray, n_frames: int) -> np.ndarray:
    """Crop (librosa's centred frames count ``1 + N // HOP``) or edge-pad (resampling may round
    a sample away) the last axis of ``x`` (..., T') to ``n_frames``."""
    have = x.shape[-1]
    if have >= n_frames:
        return x[..., :n_frames]
    widths = [(0, 0)] * (x.ndim - 1) + [(0, n_frames - have)]
    return np.pad(x, widths, mode="edge" if have else "constant")


def _prepare(audio, sr) -> tuple[np.ndarray, int]:
    """Validate, downmix, resample to ``FEATURE_SR``: ``(y (N',), T)``, T from the input length."""
    y_src = load_audio(audio, sr)                                  # mono float32 at sr, checked
    return load_audio(y_src, FEATURE_SR, source_sr=sr), n_feature_frames(y_src.size, sr)


def onset_envelope(audio, sr: int) -> np.ndarray:
    """Onset strength (spectral flux of the log-mel spectrogram), ``(T,)`` float32 at 30 fps.

    ``audio`` is a mono/stereo array at ``sr`` Hz (or a file path, then decoded at ``sr``).
    """
    y, n_frames = _prepare(audio, sr)
    return _onset_envelope(y, n_frames)


def _onset_envelope(y: np.ndarray, n_frames: int) -> np.ndarray:
    import librosa
    env = librosa.onset.onset_strength(y=y, sr=FEATURE_SR, hop_length=HOP)
    return _fit_frames(env, n_frames).astype(np.float32)


def _estimate_tuning(y: np.ndarray) -> float:
    """Tuning offset in fractions of a CQT bin, as ``chroma_cens`` would estimate it.

    librosa estimates it with a pitch tracker over the whole signal, 70 % of the feature time on
    a 10-minute song. Songs up to ``TUNING_EXCERPT_S * TUNING_EXCERPTS`` seconds are measured
    whole (identical to librosa); longer ones on that many evenly spaced excerpts.
    """
    import librosa
    n_ex = int(TUNING_EXCERPT_S * FEATURE_SR)
    if y.size > n_ex * TUNING_EXCERPTS:
        starts = np.linspace(0, y.size - n_ex, TUNING_EXCERPTS).astype(np.int64)
        y = np.concatenate([y[i:i + n_ex] for i in starts])
    return float(librosa.estimate_tuning(y=y, sr=FEATURE_SR, bins_per_octave=CENS_BINS))


def _beat_frames(env: np.ndarray, *, start_bpm: float, tightness: float,
                 tracker: str = "fixed") -> tuple[np.ndarray, np.ndarray]:
    """Dynamic-programming beat tracking (Ellis 2007) on the 30 fps envelope ->
    ``(frames (B,), tempo (1,) or (T,) BPM)``."""
    return beat_tracking.beat_frames(env, FEATURE_FPS, start_bpm=start_bpm, tightness=tightness,
                                     tracker=tracker)


def beat_track(audio, sr: int, *, start_bpm: float = START_BPM,
               tightness: float = BEAT_TIGHTNESS, tracker: str = "fixed"
               ) -> tuple[np.ndarray, float]:
    """Musical beats: ``(beat_times_s (B,) float64, tempo_bpm float)``.

    The beat tracker on the 30 fps onset envelope (the same envelope and settings as the
    ``beats`` column of ``music_features``), so beat times lie on the 30 fps frame grid.
    ``tracker``: ``"fixed"`` (one tempo per song, librosa's ``beat_track``) or ``"dynamic"``
    (a local tempo per frame; see ``mrdlib.beats``). The tempo returned is the beats' own
    least-squares period (``tempo_from_beats``).
    """
    y, n_frames = _prepare(audio, sr)
    frames, tempo = _beat_frames(_onset_envelope(y, n_frames), start_bpm=start_bpm,
                                 tightness=tightness, tracker=tracker)
    times = frames.astype(np.float64) / FEATURE_FPS
    return times, tempo_from_beats(times, fallback_bpm=float(np.median(tempo)))


def tempo_from_beats(beat_times_s: np.ndarray, fallback_bpm: float) -> float:
    """Global tempo as 60 / (least-squares beat period) of the tracked beats, in BPM.

    Why not librosa's own estimate: it is the peak of a tempogram whose lags are whole frames,
    so at 30 fps it moves in steps of 60 * 30 / lag BPM (138.5 -> 128.6 near 135 BPM). The beats
    themselves average out that grid. A skipped beat counts as several periods (intervals are
    rounded to multiples of the median interval). Falls back to ``fallback_bpm`` with < 4 beats.
    """
    if beat_times_s.size < 4:
        return float(fallback_bpm)
    intervals = np.diff(beat_times_s)
    steps = np.maximum(1, np.rint(intervals / np.median(intervals)))
    index = np.concatenate([[0.0], np.cumsum(steps)])
    period = np.polyfit(index, beat_times_s, 1)[0]
    return float(60.0 / period)


def beat_features(beat_times_s, n_frames: int, fps: float = FEATURE_FPS,
                  *, default_period_s: float = 60.0 / START_BPM) -> np.ndarray:
    """Beat conditioning for the denoiser, ``(T, 3)`` float32 with frame ``t`` at time ``t / fps``:

    - ``[:, 0]`` one-hot: 1 at the frame nearest to each beat inside the clip;
    - ``[:, 1]`` distance to the nearest beat divided by half the local beat period, clipped to
      [0, 1] (0 on a beat, 1 half-way between two beats);
    - ``[:, 2]`` beat phase in [0, 1): ``(t - b_k) / (b_{k+1} - b_k)`` for ``b_k <= t < b_{k+1}``,
      continued with the first/last beat period before the first and after the last beat.

    The local period is the interval of the two beats around ``t`` (the first/last interval
    outside them); with a single beat it is ``default_period_s``. With no beats the distance is
    1 and the phase 0 everywhere. Every beat marks its frame in the one-hot; for the distance
    and the phase, a beat closer than one frame to the previous one is merged into it (two beats
    a subnormal interval apart would otherwise divide 0 by 0).
    """
    b = np.sort(np.asarray(beat_times_s, dtype=np.float64).ravel())
    if not np.isfinite(b).all():
        raise MrdError(f"beat_features: expected finite beat times, found {b}")
    n_frames = int(n_frames)
    if n_frames < 0 or not fps > 0:
        raise MrdError(f"beat_features: expected n_frames >= 0 and fps > 0, "
                       f"found {n_frames} and {fps}")
    out = np.zeros((n_frames, 3), dtype=np.float32)
    out[:, 1] = 1.0
    if b.size == 0 or n_frames == 0:
        return out
    t = np.arange(n_frames) / fps
    idx = np.rint(b * fps).astype(np.int64)
    out[idx[(idx >= 0) & (idx < n_frames)], 0] = 1.0
    b = b[np.concatenate([[True], np.diff(b) >= 1.0 / fps])]

    # k = index of the last beat at or before t (-1 before the first beat).
    k = np.searchsorted(b, t, side="right") - 1
    if b.size == 1:
        period = np.full(n_frames, default_period_s)
        anchor = np.full(n_frames, b[0])
    else:
        intervals = np.diff(b)                                # (B-1,)
        seg = np.clip(k, 0, b.size - 2)                       # interval used for each frame
        period = intervals[seg]
        anchor = np.where(k < 0, b[0], b[np.clip(k, 0, b.size - 1)])
    nearest = np.abs(t - b[0]) if b.size == 1 else _nearest_dist(t, b)
    with np.errstate(divide="ignore", invalid="ignore"):
        dist = np.where(period > 0, nearest / (period / 2.0), 0.0)
        phase = np.where(period > 0, ((t - anchor) / period) % 1.0, 0.0)
    out[:, 1] = np.clip(dist, 0.0, 1.0)
    out[:, 2] = np.minimum(phase, np.nextafter(np.float32(1.0), np.float32(0.0)))
    return out


def _nearest_dist(t: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance from each time ``t`` (T,) to the nearest of the sorted beats ``b`` (B,)."""
    j = np.clip(np.searchsorted(b, t), 1, b.size - 1)
    return np.minimum(np.abs(t - b[j - 1]), np.abs(b[j] - t))


# --------------------------------------------------------------------------------------------
# The 35-D baseline features
# --------------------------------------------------------------------------------------------

def music_features(audio, sr: int, *, start_bpm: float = START_BPM,
                   tightness: float = BEAT_TIGHTNESS) -> np.ndarray:
    """EDGE's 35-D baseline music features, ``(T, 35)`` float32 at exactly 30 fps.

    ``audio``: mono ``(N,)`` or stereo array at ``sr`` Hz (or a file path, decoded at ``sr``).
    ``T = floor(N / sr * 30)``: frame ``t`` is centred at ``t / 30`` s; librosa's centred frames
    are cropped (or edge-padded after resampling rounding) to exactly T. Columns: see
    ``FEATURE_SLICES`` / ``FEATURE_NAMES``.
    """
    import librosa
    y, n_frames = _prepare(audio, sr)
    # One log-mel spectrogram serves both the onset envelope and the MFCCs: librosa's
    # onset_strength and mfcc build this same one (128 mels, n_fft 2048, power_to_db ref 1).
    mel, chroma = _mel_and_chroma(y, _estimate_tuning(y))           # (128, T'), (12, T')
    log_mel = librosa.power_to_db(mel)
    env = librosa.onset.onset_strength(S=log_mel, sr=FEATURE_SR, hop_length=HOP)
    env = _fit_frames(env, n_frames)                                                  # (T,)
    mfcc = librosa.feature.mfcc(S=log_mel, n_mfcc=N_MFCC)                             # (20, T')
    peaks = librosa.onset.onset_detect(onset_envelope=env, sr=FEATURE_SR, hop_length=HOP)
    beats, _ = _beat_frames(env, start_bpm=start_bpm, tightness=tightness)
    feats = np.zeros((n_frames, N_MUSIC_FEATURES), dtype=np.float32)                  # (T, 35)
    feats[:, FEATURE_SLICES["onset_env"]] = env[:, None]
    feats[:, FEATURE_SLICES["mfcc"]] = _fit_frames(mfcc, n_frames).T
    feats[:, FEATURE_SLICES["chroma"]] = _fit_frames(chroma, n_frames).T
    feats[peaks[peaks < n_frames], FEATURE_SLICES["onset_peaks"]] = 1.0
    feats[beats[beats < n_frames], FEATURE_SLICES["beats"]] = 1.0
    return feats


#: Songs longer than this many frames get their spectrograms a block of frames at a time (the
#: STFT of a 30-minute song alone would take about 0.5 GB); each block reads
#: ``FEATURE_MARGIN_FRAMES`` of audio context on either side and keeps its middle.
FEATURE_BLOCK_FRAMES = 3600
FEATURE_MARGIN_FRAMES = 150


def _mel_spectrogram(y: np.ndarray) -> np.ndarray:
    import librosa
    return librosa.feature.melspectrogram(y=y, sr=FEATURE_SR, hop_length=HOP)


def _chroma_cens(y: np.ndarray, tuning: float) -> np.ndarray:
    import librosa
    with warnings.catch_warnings():
        # On short clips the CQT's low octaves (downsampled audio) are shorter than their FFT;
        # librosa zero-pads them and warns. The values are still defined: keep notebooks quiet.
        warnings.filterwarnings("ignore", message=r"n_fft=\d+ is too large", category=UserWarning)
        return librosa.feature.chroma_cens(y=y, sr=FEATURE_SR, hop_length=HOP, n_chroma=N_CHROMA,
                                           bins_per_octave=CENS_BINS, tuning=tuning)


def _mel_and_chroma(y: np.ndarray, tuning: float) -> tuple[np.ndarray, np.ndarray]:
    """(128, T') mel power and (12, T') chroma CENS of ``y`` at FEATURE_SR, T' = 1 + N // HOP.

    Up to ``FEATURE_BLOCK_FRAMES`` frames: one call each. Longer: a block of frames at a time,
    each block computed on its audio plus ``FEATURE_MARGIN_FRAMES`` on either side. A mel frame
    reads one FFT window (2048 samples, 4 frames), so the blocks give librosa's values; the
    chroma's constant-Q filters and CENS smoothing reach further, and its blocks agree with one
    call to within float rounding (``tests/test_memory_blocks.py`` measures it)."""
    n = 1 + len(y) // HOP
    if n <= FEATURE_BLOCK_FRAMES:
        return _mel_spectrogram(y), _chroma_cens(y, tuning)
    mel = np.empty((128, n), np.float32)
    chroma = np.empty((N_CHROMA, n), np.float32)
    for a in range(0, n, FEATURE_BLOCK_FRAMES):
        b = min(n, a + FEATURE_BLOCK_FRAMES)
        lo = max(0, a - FEATURE_MARGIN_FRAMES)
        hi = min(len(y), (b + FEATURE_MARGIN_FRAMES) * HOP)
        seg = y[lo * HOP:hi]
        mel[:, a:b] = _mel_spectrogram(seg)[:, a - lo:b - lo]
        chroma[:, a:b] = _chroma_cens(seg, tuning)[:, a - lo:b - lo]
    return mel, chroma


# --------------------------------------------------------------------------------------------
# Pluggable extractors
# --------------------------------------------------------------------------------------------

@runtime_checkable
class FeatureExtractor(Protocol):
    """What the models need from a music feature extractor: ``(T, dim)`` at ``fps`` frames/s."""

    name: str
    dim: int
    fps: float

    def __call__(self, audio: np.ndarray, sr: int) -> np.ndarray:  # (T, dim) float32
        ...


@dataclass(frozen=True)
class LibrosaFeatures:
    """The default extractor: EDGE's 35-D baseline features (``music_features``)."""

    start_bpm: float = START_BPM
    tightness: float = BEAT_TIGHTNESS
    name: str = "librosa"
    dim: int = N_MUSIC_FEATURES
    fps: float = FEATURE_FPS

    def __call__(self, audio, sr: int) -> np.ndarray:
        return music_features(audio, sr, start_bpm=self.start_bpm, tightness=self.tightness)


_EXTRACTORS: dict[str, Callable[[], FeatureExtractor]] = {"librosa": LibrosaFeatures}

_NOT_SHIPPED = {
    "jukebox": ("Jukebox features (4800-D, as in EDGE) are not shipped: they need the ~5 GB "
                "OpenAI Jukebox model, which this course cannot download. To add them, write a "
                "class with name='jukebox', dim=4800, fps=30 and __call__(audio, sr) -> (T, 4800) "
                "float32 at 30 fps (e.g. with the jukemirlib package, as EDGE does), then call "
                "mrdlib.audio.register_extractor('jukebox', YourClass)."),
}


def register_extractor(name: str, factory: Callable[[], FeatureExtractor]) -> None:
    """Make ``get_extractor(name)`` return ``factory()``; replaces an earlier registration."""
    _EXTRACTORS[name] = factory


def get_extractor(name: str = "librosa") -> FeatureExtractor:
    """A registered extractor by name (``"librosa"`` is the default)."""
    if name in _EXTRACTORS:
        return _EXTRACTORS[name]()
    if name in _NOT_SHIPPED:
        raise MrdError(_NOT_SHIPPED[name])
    raise MrdError(f"get_extractor: unknown extractor {name!r}; expected one of "
                   f"{sorted(_EXTRACTORS)} (register more with register_extractor)")


# --------------------------------------------------------------------------------------------
# Warm-up
# --------------------------------------------------------------------------------------------

def click_track(bpm: float, duration_s: float, sr: int = FEATURE_SR, *,
                first_beat_s: float = 0.0, click_hz: float = 1000.0) -> np.ndarray:
    """A metronome: 20 ms decaying sine clicks at ``bpm`` from ``first_beat_s``, ``(N,)`` float32.

    Used to warm up numba and as a known-tempo test signal.
    """
    n = int(round(duration_s * sr))
    y = np.zeros(n, dtype=np.float64)
    length = int(0.02 * sr)
    tt = np.arange(length) / sr
    click = np.sin(2 * np.pi * click_hz * tt) * np.exp(-tt / 0.004)
    for start in np.arange(first_beat_s, duration_s, 60.0 / bpm):
        i = int(round(start * sr))
        seg = click[: max(0, min(length, n - i))]
        y[i:i + seg.size] += seg
    return (0.5 * y).astype(np.float32)


def warmup() -> float:
    """Compile librosa's numba code (beat tracking, onset peaks) once; returns the seconds taken.

    The first beat tracking in a fresh environment costs tens of seconds; numba caches the
    compiled code on disk, so later processes start fast. CI calls this once
    (``python tools/warmup_librosa.py``) before the notebooks.
    """
    import time
    start = time.perf_counter()
    music_features(click_track(120.0, 2.0), FEATURE_SR)
    return time.perf_counter() - start


__all__ = [
    "FEATURE_FPS", "HOP", "FEATURE_SR", "N_MUSIC_FEATURES", "FEATURE_SLICES", "FEATURE_NAMES",
    "MIN_DURATION_S", "SILENCE_PEAK", "BEAT_TIGHTNESS", "START_BPM",
    "load_audio", "music_features", "onset_envelope", "beat_track", "beat_features",
    "n_feature_frames", "click_track", "FeatureExtractor", "LibrosaFeatures", "get_extractor",
    "register_extractor", "warmup",
]
