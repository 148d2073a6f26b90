"""Video and GIF: frames -> MP4 (H.264 with the music muxed in) or GIF.

Frames are an (N, H, W, 3) uint8 array or any iterable of (H, W, 3) uint8 frames, such as the
``FrameStream`` of ``iter_frames`` / ``iter_panels``: they are piped into ffmpeg one at a time, so
a stream is rendered and encoded in the memory of a few frames, whatever the length of the song.

The encoder is imageio-ffmpeg's bundled ffmpeg (else one on the PATH); files are written to a
temporary name beside the target and renamed, so a failed encode (or a stream of frames that
raises) leaves nothing behind.

Same input, same bytes: x264 runs with a fixed thread count (its output depends on the number of
threads, which ``auto`` takes from the machine), and ffmpeg writes no version strings or copied
metadata (``bitexact``, ``-map_metadata -1``).
"""
from __future__ import annotations

import contextlib
import errno
import os
import shutil
import subprocess
import tempfile

import numpy as np

from ..errors import DataError, MrdError, check_finite, check_positive, real_array
from ..io_utils import atomic_path
from ..progress import track
from .frames import PROGRESS_MIN_FRAMES, FrameStream

#: x264 threads: a fixed number, so the bytes do not depend on the machine's core count (x264's
#: ``auto`` is 1.5 x cores). One is enough: encoding runs beside rendering, ~10x faster than it.
X264_THREADS = 1
#: The highest sample rate of an audio array (libsndfile's and AAC's limit is lower still).
MAX_SR = 768_000
#: ffmpeg options that keep version strings, dates and input metadata out of the file.
BITEXACT = ["-map_metadata", "-1", "-fflags", "+bitexact", "-flags:v", "+bitexact",
            "-flags:a", "+bitexact"]


def _check_frames(frames) -> np.ndarray:
    f = np.asarray(frames)
    if f.ndim != 4 or f.shape[-1] != 3 or len(f) == 0:
        raise DataError(f"frames: expected (N, H, W, 3) uint8 with N >= 1, found shape {f.shape}")
    if f.dtype != np.uint8:
        raise DataError(f"frames: expected dtype uint8 (from render_frames), found {f.dtype}")
    return f


def _check_frame(frame, shape: tuple | None, index: int) -> np.ndarray:
    """One frame of a stream: (H, W, 3) uint8, the shape of the first one."""
    f = np.asarray(frame)
    if f.ndim != 3 or f.shape[-1] != 3 or (shape is not None and f.shape != shape):
        want = f"{shape}" if shape is not None else "(H, W, 3)"
        raise DataError(f"frames[{index}]: expected an {want} uint8 frame, found shape {f.shape}")
    if f.dtype != np.uint8:
        raise DataError(f"frames[{index}]: expected dtype uint8 (from render_frames), "
                        f"found {f.dtype}")
    return f


def _frame_source(frames, n_frames: int | None) -> tuple:
    """(iterator over checked (H, W, 3) frames, the first frame, the count if known)."""
    if isinstance(frames, np.ndarray):
        f = _check_frames(frames)
        known = len(f)
        it = iter(f)
    else:
        if isinstance(frames, (str, bytes, os.PathLike)) or not hasattr(frames, "__iter__"):
            raise DataError(f"frames: expected an (N, H, W, 3) uint8 array or an iterable of "
                            f"(H, W, 3) frames, found {type(frames).__name__}")
        known = len(frames) if hasattr(frames, "__len__") else None
        it = iter(frames)
    if n_frames is not None:
        if known is not None and known != n_frames:
            raise DataError(f"write_video n_frames: expected the {known} frames given, "
                            f"found n_frames={n_frames}")
        known = int(n_frames)
    first = next(it, None)
    if first is None:
        raise DataError("frames: expected at least one frame, found none")
    first = _check_frame(first, None, 0)
    shape = first.shape

    def checked():
        yield first
        for k, frame in enumerate(it, start=1):
            yield _check_frame(frame, shape, k)

    return checked(), first, known


def ffmpeg_exe() -> str:
    """imageio-ffmpeg's bundled ffmpeg binary (else one on the PATH)."""
    try:
        import imageio_ffmpeg
        return imageio_ffmpeg.get_ffmpeg_exe()
    except Exception:  # not installed or binary missing: a system ffmpeg will do
        exe = shutil.which("ffmpeg")
        if exe is None:
            raise MrdError("ffmpeg: expected imageio-ffmpeg or an ffmpeg on the PATH, "
                           "found neither") from None
        return exe


def write_video(frames, path, fps: float, audio=None, sr: int | None = None, *,
                progress: bool | None = None, crf: int = 23, n_frames: int | None = None) -> str:
    """Write frames as MP4 (H.264, yuv420p) with the music muxed in, or as a GIF (by extension).

    frames: an (N, H, W, 3) uint8 array, or an iterable of (H, W, 3) uint8 frames (a generator,
    or the ``FrameStream`` of ``iter_frames`` / ``iter_panels``), encoded as they come: a stream
    is never held in memory (a GIF keeps its palettised frames until written). ``n_frames``: the
    count, if known and not ``len(frames)`` (checked; it sizes the progress bar).
    audio: None, a mono/stereo array (with ``sr`` Hz; float in [-1, 1] or int16 samples as
    ``Music.pcm`` keeps them) or an audio file; it is trimmed to the
    video's N / fps seconds (AAC in the MP4; ignored for GIFs). Odd sizes are padded to even
    (H.264 needs even). The same frames and audio give the same bytes. Written atomically (an
    error, also one raised by the frames' iterable, leaves no file); returns ``path``.
    """
    path = os.fspath(path)
    if not fps > 0:
        raise DataError(f"write_video fps: expected a positive frame rate, found {fps!r}")
    ext = os.path.splitext(path)[1].lower()
    if ext not in (".mp4", ".m4v", ".mov", ".gif"):
        raise DataError(f"{path}: expected a .mp4 or .gif file name, found {ext or 'no extension'}")
    if ext != ".gif" and audio is not None:
        _check_audio(audio, sr)
    it, first, known = _frame_source(frames, n_frames)
    if ext == ".gif":
        with atomic_path(path, suffix=".gif") as tmp:
            with open(tmp, "wb") as fh:
                fh.write(_gif(it, fps))
        return path
    # a FrameStream shows its own (render) bar, advancing with the encoding: no second one
    if isinstance(frames, FrameStream):
        show = False
    elif progress is not None:
        show = progress
    else:
        show = None if known is not None and known > PROGRESS_MIN_FRAMES else False
    with _work_folder(path) as work:
        with atomic_path(path, suffix=ext) as tmp:
            video = tmp if audio is None else os.path.join(work, "video" + ext)
            n = _encode(track(it, show, desc="encode", unit="frame", total=known), first.shape,
                        fps, crf, video, work, path)
            if known is not None and n != known:
                raise DataError(f"write_video frames: expected {known} frames, found {n}")
            if audio is not None:
                _mux(video, _audio_file(audio, sr, n / fps, work, path), n / fps, tmp, work,
                     path)
    return path


#: The prefix of the work folders of earlier versions, in ``$TMPDIR`` (a killed run left them).
OLD_WORK_PREFIX = "mrd-video-"


@contextlib.contextmanager
def _work_folder(path: str):
    """A locked work folder ``.NAME.tmp-XXXXXXXX`` beside ``path`` (the encoder's logs, the
    silent video and the soundtrack before they are muxed), removed at the end. The ones a killed
    run left for the same ``path`` are removed by ``atomic_path`` (its ``clean_stale`` takes
    both), the ``$TMPDIR/mrd-video-*`` of earlier versions here (when no live run holds them)."""
    from ..io_utils import _lock, _remove, _stale_name, _unlock
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    _clean_old_work_folders()
    work = tempfile.mkdtemp(prefix=f".{_stale_name(path)}.tmp-", dir=folder)
    lock = _lock(work)
    try:
        yield work
    finally:
        _remove(work)
        _unlock(lock)


def _clean_old_work_folders() -> list:
    """Remove ``$TMPDIR/mrd-video-XXXXXXXX`` folders of this user that no live run locks."""
    import re

    from ..io_utils import _lock, _remove, _unlock
    root = tempfile.gettempdir()
    pattern = re.compile(re.escape(OLD_WORK_PREFIX) + r"[A-Za-z0-9_]{8}\Z")
    removed = []
    try:
        entries = os.listdir(root)
    except OSError:
        return removed
    for entry in entries:
        p = os.path.join(root, entry)
        if not pattern.match(entry) or os.path.islink(p) or not os.path.isdir(p):
            continue
        try:
            if os.stat(p).st_uid != os.getuid():
                continue
        except OSError:
            continue
        fd = _lock(p)
        if fd is None:
            continue
        try:
            _remove(p)
            removed.append(p)
        finally:
            _unlock(fd)
    return removed


def _encode(frames, shape: tuple, fps: float, crf: int, out: str, work: str, path: str) -> int:
    """Pipe (H, W, 3) uint8 frames into ffmpeg's H.264 encoder, writing ``out`` (video only).
    Returns the number of frames. If the frames raise, ffmpeg is stopped and the error goes on."""
    h, w = shape[0], shape[1]
    pad_h, pad_w = h % 2, w % 2
    cmd = [ffmpeg_exe(), "-y", "-v", "error", "-f", "rawvideo", "-pix_fmt", "rgb24",
           "-s", f"{w + pad_w}x{h + pad_h}", "-r", f"{fps}", "-i", "-", "-map", "0:v:0",
           *BITEXACT, "-c:v", "libx264", "-pix_fmt", "yuv420p", "-crf", str(crf),
           "-preset", "veryfast", "-threads", str(X264_THREADS), "-movflags", "+faststart", out]
    n = 0
    with open(os.path.join(work, "encode.log"), "wb") as log:
        proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.DEVNULL,
                                stderr=log)
        try:
            for frame in frames:
                if pad_h or pad_w:
                    frame = np.pad(frame, ((0, pad_h), (0, pad_w), (0, 0)), mode="edge")
                proc.stdin.write(memoryview(np.ascontiguousarray(frame)).cast("B"))
                n += 1
            proc.stdin.close()
        except BrokenPipeError:           # ffmpeg stopped: its log says why (below)
            pass
        except BaseException:             # the frames raised (or Ctrl-C): stop ffmpeg, no file
            proc.kill()
            proc.wait()
            raise
        rc = proc.wait()
    if rc != 0:
        raise MrdError(f"{path}: ffmpeg failed to encode the video: {_log(work, 'encode.log')}")
    return n


def _mux(video: str, audio: str, duration: float, out: str, work: str, path: str) -> None:
    """Copy the H.264 stream of ``video`` and the AAC-encoded ``audio``, trimmed to ``duration``
    seconds, into ``out``."""
    cmd = [ffmpeg_exe(), "-y", "-v", "error", "-i", video, "-t", f"{duration:.6f}", "-i", audio,
           "-map", "0:v:0", "-map", "1:a:0", *BITEXACT, "-c:v", "copy", "-c:a", "aac",
           "-b:a", "160k", "-t", f"{duration:.6f}", "-movflags", "+faststart", out]
    with open(os.path.join(work, "mux.log"), "wb") as log:
        rc = subprocess.run(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                            stderr=log).returncode
    if rc != 0:
        raise MrdError(f"{path}: ffmpeg failed to add the music to the video: "
                       f"{_log(work, 'mux.log')}")


def _log(work: str, name: str) -> str:
    with open(os.path.join(work, name), "rb") as f:
        return f.read().decode(errors="replace").strip()[-500:]


def _check_audio(audio, sr) -> None:
    """Refuse a missing audio file, an array without ``sr`` or of a wrong shape (before any
    frame is rendered)."""
    if isinstance(audio, (str, os.PathLike)):
        p = os.fspath(audio)
        if not os.path.isfile(p):
            raise DataError(f"{p}: audio file not found")
        return
    if sr is None:
        raise DataError("write_video sr: expected the sample rate of the audio array, found none")
    check_positive("write_video sr", sr, "a positive, finite sample rate in Hz")
    if int(sr) != sr or sr > MAX_SR:
        raise DataError(f"write_video sr: expected a whole number of Hz up to {MAX_SR}, "
                        f"found {sr!r}")
    a = audio if isinstance(audio, np.ndarray) else real_array("write_video audio", audio)
    if a.dtype.kind not in "iuf":
        raise DataError(f"write_video audio: expected real samples (int or float), found dtype "
                        f"{a.dtype}")
    if a.ndim not in (1, 2) or a.size == 0:
        raise DataError(f"write_video audio: expected (N,) or (N, C) samples, "
                        f"found shape {a.shape}")
    check_finite("write_video audio", a)


def _audio_file(audio, sr, duration: float, work: str, path: str = "video") -> str:
    """A file ffmpeg can read for ``audio`` (a path as is; an array written as 16-bit wav,
    trimmed to ``duration`` seconds, a block at a time: no copy of the whole song). A write that
    fails (full disk, ``ulimit -f``) is an OSError naming the video ``path``."""
    if isinstance(audio, (str, os.PathLike)):
        return os.fspath(audio)
    import soundfile as sf
    a = np.asarray(audio)
    if a.ndim == 2 and a.shape[0] < a.shape[1]:       # (C, N) as librosa returns stereo
        a = a.T
    a = a[: int(round(duration * sr))]
    p = os.path.join(work, "audio.wav")
    block = 1 << 16
    try:
        with sf.SoundFile(p, "w", samplerate=int(sr), channels=1 if a.ndim == 1 else a.shape[1],
                          subtype="PCM_16") as f:
            for i in range(0, len(a), block):
                if a.dtype == np.int16:               # 16-bit samples (Music.pcm) as they are
                    f.write(np.ascontiguousarray(a[i:i + block]))
                else:
                    f.write(np.clip(np.asarray(a[i:i + block], dtype=np.float32), -1, 1))
    except sf.SoundFileError as e:                    # LibsndfileError is not an OSError
        raise _soundtrack_error(e, work, path) from None
    return p


def _soundtrack_error(e: Exception, work: str, path: str) -> OSError:
    """The OSError naming ``path`` for libsndfile's error while writing the soundtrack in
    ``work``: ENOSPC where the disk has no room left, else EIO with libsndfile's text (its
    "System error." for ``ulimit -f``)."""
    try:
        st = os.statvfs(work)
        full = st.f_bavail * st.f_frsize < (1 << 20)
    except (OSError, AttributeError):
        full = False
    if full:
        return OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), path)
    return OSError(errno.EIO, f"could not write the soundtrack (libsndfile: {_one_line(e)})", path)


def _one_line(e) -> str:
    return " ".join(str(e).split())


def _gif(frames, fps: float, loop: int = 0) -> bytes:
    """An iterable of (H, W, 3) uint8 frames -> animated GIF bytes."""
    import io

    from PIL import Image

    images = (Image.fromarray(np.ascontiguousarray(x)) for x in frames)
    first = next(images)
    buf = io.BytesIO()
    delay = int(round(1000 / fps / 10)) * 10
    first.save(buf, format="GIF", save_all=True, append_images=images, duration=delay,
               loop=loop, optimize=False, disposal=1)
    return buf.getvalue()


def gif_bytes(frames, fps: float, *, loop: int = 0) -> bytes:
    """(N, H, W, 3) uint8 (or an iterable of (H, W, 3) frames) -> an animated GIF (bytes) at
    ``fps`` (GIF delays are whole 10 ms)."""
    it, _, _ = _frame_source(frames, None)
    return _gif(it, fps, loop)


def video_info(path) -> dict:
    """Streams and duration of a media file from ``ffmpeg -i``: {"duration_s", "video", "audio",
    "width", "height", "fps"} (video/audio: codec names or None)."""
    import re

    p = os.fspath(path)
    if not os.path.isfile(p):
        raise DataError(f"{p}: media file not found")
    err = subprocess.run([ffmpeg_exe(), "-hide_banner", "-i", p], capture_output=True,
                         text=True).stderr
    dur = re.search(r"Duration: (\d+):(\d+):([\d.]+)", err)
    v = re.search(r"Stream #\S+.*?Video: (\w+).*?(\d{2,5})x(\d{2,5})", err)
    fr = re.search(r"Video:.*?([\d.]+) fps", err)
    a = re.search(r"Stream #\S+.*?Audio: (\w+)", err)
    return {
        "duration_s": (int(dur[1]) * 3600 + int(dur[2]) * 60 + float(dur[3])) if dur else None,
        "video": v[1] if v else None, "width": int(v[2]) if v else None,
        "height": int(v[3]) if v else None,
        "fps": float(fr[1]) if fr else None, "audio": a[1] if a else None,
    }
