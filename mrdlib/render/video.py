"""Video and GIF: frames (N, H, W, 3) uint8 -> MP4 (H.264 with the music muxed in) or GIF.

The encoder is imageio-ffmpeg's bundled ffmpeg (else one on the PATH); files are written to a
temporary name beside the target and renamed, so a failed encode leaves nothing behind.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import tempfile

import numpy as np

from ..errors import DataError, MrdError
from ..io_utils import atomic_path
from ..progress import track
from .frames import PROGRESS_MIN_FRAMES


def _check_frames(frames) -> np.ndarray:
    f = np.asarray(frames)
    if f.ndim != 4 or f.shape[-1] != 3 or len(f) == 0:
        raise DataError(f"frames: expected (N, H, W, 3) uint8 with N >= 1, found shape {f.shape}")
    if f.dtype != np.uint8:
        raise DataError(f"frames: expected dtype uint8 (from render_frames), found {f.dtype}")
    return f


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
                progress: bool | None = None, crf: int = 23) -> str:
    """Write frames as MP4 (H.264, yuv420p) with the music muxed in, or as a GIF (by extension).

    frames: (N, H, W, 3) uint8. audio: None, a mono/stereo array (with ``sr`` Hz) or an audio file;
    it is trimmed to the video's N / fps seconds (AAC in the MP4; ignored for GIFs). Odd sizes are
    padded to even (H.264 needs even). Written atomically; returns ``path``.
    """
    f = _check_frames(frames)
    path = os.fspath(path)
    if not fps > 0:
        raise DataError(f"write_video fps: expected a positive frame rate, found {fps!r}")
    ext = os.path.splitext(path)[1].lower()
    if ext == ".gif":
        with atomic_path(path, suffix=".gif") as tmp:
            with open(tmp, "wb") as fh:
                fh.write(gif_bytes(f, fps))
        return path
    if ext not in (".mp4", ".m4v", ".mov"):
        raise DataError(f"{path}: expected a .mp4 or .gif file name, found {ext or 'no extension'}")
    if audio is not None and not isinstance(audio, (str, os.PathLike)) and not sr:
        raise DataError("write_video sr: expected the sample rate of the audio array, found none")
    duration = len(f) / fps
    pad_h, pad_w = f.shape[1] % 2, f.shape[2] % 2
    if pad_h or pad_w:
        f = np.pad(f, ((0, 0), (0, pad_h), (0, pad_w), (0, 0)), mode="edge")
    h, w = f.shape[1:3]
    with tempfile.TemporaryDirectory(prefix="mrd-video-") as work:
        cmd = [ffmpeg_exe(), "-y", "-v", "error", "-f", "rawvideo", "-pix_fmt", "rgb24",
               "-s", f"{w}x{h}", "-r", f"{fps}", "-i", "-"]
        if audio is not None:
            cmd += ["-t", f"{duration:.6f}", "-i", _audio_file(audio, sr, duration, work)]
        cmd += ["-map", "0:v:0"] + (["-map", "1:a:0", "-c:a", "aac", "-b:a", "160k"]
                                    if audio is not None else [])
        cmd += ["-c:v", "libx264", "-pix_fmt", "yuv420p", "-crf", str(crf), "-preset", "veryfast",
                "-movflags", "+faststart", "-t", f"{duration:.6f}"]
        with atomic_path(path, suffix=ext) as tmp:
            proc = subprocess.Popen(cmd + [tmp], stdin=subprocess.PIPE, stderr=subprocess.PIPE)
            try:
                show = (progress if progress is not None
                        else (None if len(f) > PROGRESS_MIN_FRAMES else False))
                for frame in track(f, show, desc="encode", unit="frame"):
                    proc.stdin.write(np.ascontiguousarray(frame).tobytes())
                proc.stdin.close()
            except BrokenPipeError:
                pass
            err = proc.stderr.read().decode(errors="replace")
            if proc.wait() != 0:
                raise MrdError(f"{path}: ffmpeg failed to encode the video: {err.strip()[-500:]}")
    return path


def _audio_file(audio, sr, duration: float, work: str) -> str:
    """A file ffmpeg can read for ``audio`` (a path as is; an array written as 16-bit wav,
    trimmed to ``duration`` seconds)."""
    if isinstance(audio, (str, os.PathLike)):
        p = os.fspath(audio)
        if not os.path.isfile(p):
            raise DataError(f"{p}: audio file not found")
        return p
    import soundfile as sf
    a = np.asarray(audio, dtype=np.float32)
    if a.ndim == 2 and a.shape[0] < a.shape[1]:       # (C, N) as librosa returns stereo
        a = a.T
    if a.ndim not in (1, 2) or len(a) == 0:
        raise DataError(f"write_video audio: expected (N,) or (N, C) samples, "
                        f"found shape {a.shape}")
    a = a[: int(round(duration * sr))]
    p = os.path.join(work, "audio.wav")
    sf.write(p, np.clip(a, -1, 1), int(sr), subtype="PCM_16")
    return p


def gif_bytes(frames, fps: float, *, loop: int = 0) -> bytes:
    """(N, H, W, 3) uint8 -> an animated GIF (bytes) at ``fps`` (GIF delays are whole 10 ms)."""
    import io

    from PIL import Image

    f = _check_frames(frames)
    images = [Image.fromarray(x) for x in f]
    buf = io.BytesIO()
    delay = int(round(1000 / fps / 10)) * 10
    images[0].save(buf, format="GIF", save_all=True, append_images=images[1:], duration=delay,
                   loop=loop, optimize=False, disposal=1)
    return buf.getvalue()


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
