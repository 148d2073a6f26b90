"""``mrd render MOTION --out FILE [--music FILE]``: a video, GIF or contact sheet of a motion file.

MOTION is an AIST++ pickle (also ours, from ``export.write_aistpp_pickle``), an EDGE pickle
(``smpl_poses``/``smpl_trans``/``full_pose``, z-up) or a FineDance ``(T, 315)`` npy. The output
kind follows FILE's extension: ``.mp4`` (H.264, with the music when given or found next to an
AIST++ motion), ``.gif``, or ``.png`` (a contact sheet).
"""
from __future__ import annotations

import os

from ..errors import DataError
from .args import _parse, check_out_file, positive_float, positive_int, write_error

#: The highest ``--fps``: a video frame rate (a higher one only multiplies the frames to draw,
#: 1e9 asked for a billion frames a second and ran out of memory resampling).
MAX_FPS = 240.0
#: The largest ``--width`` / ``--height`` (8K UHD's width): a frame is then 100 MB per view.
MAX_PIXELS = 7680


def frame_rate(text: str) -> float:
    """``--fps``: 0 (keep the file's) or a finite number in (0, MAX_FPS]."""
    return _parse(text, float, f"0 or a frame rate in (0, {MAX_FPS:g}]",
                  lambda v: 0 <= v <= MAX_FPS)


def pixels(text: str) -> int:
    """``--width`` / ``--height``: an integer in [1, MAX_PIXELS]."""
    return _parse(text, int, f"an integer from 1 to {MAX_PIXELS}", lambda v: 1 <= v <= MAX_PIXELS)


def load_any_motion(path):
    """A ``Motion`` from an AIST++/EDGE pickle or a FineDance npy (by extension and keys)."""
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise DataError(f"{path}: motion file not found")
    ext = os.path.splitext(path)[1].lower()
    if ext == ".npy":
        from ..data import finedance
        return finedance.load_motion(path)
    if ext == ".pkl":
        from ..data import aistpp, safe_pickle
        d = safe_pickle.load(path)
        if isinstance(d, dict) and "full_pose" in d and "smpl_scaling" not in d:
            from ..export import read_edge_pickle
            return read_edge_pickle(path)
        return aistpp.load_motion(path)
    raise DataError(f"{path}: expected an AIST++/EDGE .pkl or a FineDance .npy motion, found "
                    f"{ext or 'no extension'}")


def find_music(motion_path) -> str | None:
    """The wav of an AIST++ sequence in a dataset tree (``<root>/motions/x.pkl`` ->
    ``<root>/wav/<music id>.wav``), if it exists."""
    from ..data import aistpp
    name = os.path.splitext(os.path.basename(os.fspath(motion_path)))[0]
    root = os.path.dirname(os.path.dirname(os.path.abspath(motion_path)))
    try:
        p = aistpp.music_path(name, root)
    except DataError:
        return None
    return p if os.path.isfile(p) else None


def _in_folder_of(filename, out: str) -> bool:
    """Whether an OSError's file is ``out``, beside it (the temporary file), one of the folders
    above it, or unnamed (``write`` on a full disk)."""
    if filename is None:
        return True
    folder = os.path.dirname(os.path.abspath(out))
    f = os.path.abspath(os.fspath(filename))
    return (os.path.dirname(f) == folder or folder == f
            or folder.startswith(f.rstrip(os.sep) + os.sep))


def render_command(args) -> int:
    out = os.fspath(args.out)
    ext = os.path.splitext(out)[1].lower()
    if ext not in (".png", ".mp4", ".gif"):
        raise DataError(f"--out {out}: expected a .mp4, .gif or .png file name, found "
                        f"{ext or 'no extension'}")
    check_out_file(out)                      # before the rendering, which takes a while
    motion = load_any_motion(args.motion)

    from .. import render
    from ..audio import load_audio

    if args.fps and motion.fps != args.fps:
        motion = motion.resample(args.fps)
    if args.seconds:
        motion = motion.crop(0, min(len(motion), max(1, int(round(args.seconds * motion.fps)))))
    views = args.view.split(",") if args.view else ["front"]
    view = views if len(views) > 1 else views[0]
    music = args.music or (find_music(args.motion) if ext == ".mp4" else None)
    audio, sr = None, None
    if music and ext == ".mp4":
        sr = 44100
        audio = load_audio(music, sr)
    # streamed: each frame goes to the encoder as it is drawn (memory of a few frames, whatever
    # the length); the views are checked here, before any frame
    frames = None if ext == ".png" else render.iter_frames(motion, args.width, args.height,
                                                           view=view)
    try:
        if ext == ".png":
            render.contact_sheet(motion, n=args.frames, path=out, width=args.width,
                                 height=args.height, view=views[0])
        else:
            render.write_video(frames, out, motion.fps, audio=audio, sr=sr)
    except OSError as e:
        if not _in_folder_of(e.filename, out):
            raise                               # not the output: main() names the file
        raise write_error(e, out) from None
    print(f"wrote {out} ({len(motion)} frames at {motion.fps:g} fps, {motion.duration:.1f} s, "
          f"backend {render.backend()})")
    return 0


def add_render_parser(subparsers) -> None:
    p = subparsers.add_parser("render", help="a video/GIF/PNG of a motion file",
                              description=__doc__.split("\n\n")[1] if __doc__ else None)
    p.add_argument("motion", help="AIST++/EDGE .pkl or FineDance .npy motion file")
    p.add_argument("--out", required=True, help="output .mp4, .gif or .png (contact sheet)")
    p.add_argument("--music", help="audio file muxed into the MP4 (trimmed to the video)")
    p.add_argument("--fps", type=frame_rate, default=30.0,
                   help=f"video frame rate (default 30, at most {MAX_FPS:g}; 0 keeps the file's)")
    p.add_argument("--width", type=pixels, default=320,
                   help=f"pixels (default 320, at most {MAX_PIXELS})")
    p.add_argument("--height", type=pixels, default=240,
                   help=f"pixels (default 240, at most {MAX_PIXELS})")
    p.add_argument("--view", default="front",
                   help="front, three_quarter, side, back or top; several comma-separated sit "
                        "side by side")
    p.add_argument("--seconds", type=positive_float, default=None,
                   help="render only the first SECONDS")
    p.add_argument("--frames", type=positive_int, default=8,
                   help="frames on a contact sheet (default 8)")
    p.set_defaults(func=render_command)
