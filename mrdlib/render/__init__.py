"""Pictures of dance, at the edge of the library: nothing in the paper's sections imports this.

    scene.py    the mesh-free body (capsule bones, sphere joints), cameras, views, the floor
    gl.py       pyrender offscreen (EGL, else OSMesa)
    mpl.py      the matplotlib fallback and 3-D stick figures
    frames.py   backend choice, ``render_frames``, ``render_panels``, ``contact_sheet``, and their
                streaming forms ``iter_frames``, ``iter_panels`` (a ``FrameStream``)
    video.py    ``write_video`` (MP4 with the music, or GIF; from an array or a stream of frames),
                ``gif_bytes``, ``video_info``
    widgets.py  notebook scrubbers and the static figures they wrap
    figures.py  the course's figures (Figure 4's pruning drawing, ...)

``backend()`` names the renderer in use; ``MRD_RENDER_BACKEND=egl|osmesa|matplotlib`` forces one.

A long video in bounded memory: ``write_video(iter_panels([m1, m2], titles=[...]), path, fps,
audio=..., sr=...)`` renders and encodes frame by frame (``render_panels`` + ``write_video`` give
the same file, holding every frame). The same input gives the same bytes (MP4, GIF, PNG).
"""
from .frames import (
    BACKENDS,
    PROGRESS_MIN_FRAMES,
    FrameStream,
    backend,
    contact_sheet,
    egl_display_works,
    iter_frames,
    iter_panels,
    plot_skeleton,
    render_frames,
    render_panels,
)
from .scene import VIEWS, RenderConfig
from .video import ffmpeg_exe, gif_bytes, video_info, write_video

__all__ = ["BACKENDS", "PROGRESS_MIN_FRAMES", "FrameStream", "backend", "contact_sheet",
           "egl_display_works", "iter_frames", "iter_panels", "plot_skeleton", "render_frames",
           "render_panels", "VIEWS", "RenderConfig", "ffmpeg_exe", "gif_bytes", "video_info",
           "write_video"]
