"""Pictures of dance: offscreen frames, side-by-side panels, videos with sound, contact sheets.

Rendering goes through pyrender offscreen (EGL, else OSMesa) and falls back to matplotlib (Agg)
when no OpenGL works; ``backend()`` names the one in use and ``MRD_RENDER_BACKEND`` (``egl``,
``osmesa`` or ``matplotlib``) forces one. PyOpenGL picks its platform once per process, so the
choice is made once, on first use, and kept.

The body is mesh-free (no SMPL model file): capsule bones and sphere joints, the dancer's left in
blue and right in orange, on an endless checker floor, under a key and a fill light, seen by a
camera that follows the dancer (``mrdlib.render.scene``). One renderer per look is built once and
reused: each frame only moves the instances and the camera.

Shapes: ``N`` frames, ``H`` x ``W`` pixels, ``K`` panels, ``V`` views; images are uint8 RGB.
"""
from __future__ import annotations

import ctypes.util
import os
import sys
import warnings
from dataclasses import replace

import numpy as np

from ..errors import DataError, MrdError
from ..io_utils import atomic_path
from ..progress import track
from .mpl import MplBodyRenderer, plot_skeleton  # noqa: F401  (plot_skeleton is public here)
from .scene import (
    VIEWS,
    RenderConfig,
    as_joints,
    camera_poses,
    check_size,
    floor_height_of,
    follow_targets,
    fps_of,
)

BACKENDS = ("egl", "osmesa", "matplotlib")
#: Renders longer than this many frames show a progress bar (unless ``progress=False``).
PROGRESS_MIN_FRAMES = 300

_STATE: dict = {}          # "backend": the chosen backend name; "renderers": {config: renderer}

__all__ = ["backend", "render_frames", "render_panels", "contact_sheet",
           "plot_skeleton", "RenderConfig", "VIEWS"]


# --------------------------------------------------------------------------------------------
# Backend choice
# --------------------------------------------------------------------------------------------

def backend() -> str:
    """The rendering backend of this process: "egl", "osmesa" or "matplotlib".

    Order: ``MRD_RENDER_BACKEND`` if set; else the platform in ``PYOPENGL_PLATFORM`` if the user
    set one; else EGL when libEGL initialises a display (probed with ctypes, before PyOpenGL
    fixes its platform), else OSMesa when libOSMesa is installed; else matplotlib. A GL platform
    that then fails to create a context falls back to matplotlib with a warning (a forced one
    raises instead).
    """
    if "backend" not in _STATE:
        _STATE["backend"] = _choose_backend()
    return _STATE["backend"]


def _choose_backend() -> str:
    forced = os.environ.get("MRD_RENDER_BACKEND", "").strip().lower()
    if forced and forced not in BACKENDS:
        raise MrdError(f"MRD_RENDER_BACKEND: expected one of {BACKENDS}, found {forced!r}")
    if forced == "matplotlib":
        return "matplotlib"
    user_platform = os.environ.get("PYOPENGL_PLATFORM", "").strip().lower()
    if forced:
        platform = forced
    elif user_platform:
        platform = user_platform
    elif egl_display_works():
        platform = "egl"
    elif ctypes.util.find_library("OSMesa"):
        platform = "osmesa"
    else:
        return "matplotlib"
    chosen = _pyopengl_platform()
    if chosen is not None and chosen != platform:     # PyOpenGL fixed its platform already
        return _gl_failed(forced, platform, f"PyOpenGL was imported with platform {chosen!r} "
                          f"before mrdlib.render chose one; set PYOPENGL_PLATFORM={platform} or "
                          f"call mrdlib.render.backend() before importing pyrender/OpenGL")
    if not user_platform:
        os.environ["PYOPENGL_PLATFORM"] = platform     # must precede the first OpenGL import
    try:
        from . import gl as render_gl
        render_gl.probe()
    except Exception as e:  # no display/driver: any GL error means "this platform cannot render"
        hint = " (OSMesa needs PyOpenGL >= 3.1.7)" if platform == "osmesa" else ""
        return _gl_failed(forced, platform, f"{type(e).__name__}: {e}{hint}")
    return platform


def egl_display_works() -> bool:
    """Whether libEGL can initialise a display (a GPU or Mesa's software device), tried through
    ctypes so that PyOpenGL's once-per-process platform choice is still open afterwards.
    Mirrors pyrender's EGL start: the first EGL device if the device extensions exist, else the
    default display."""
    name = ctypes.util.find_library("EGL")
    if not name:
        return False
    try:
        egl = ctypes.CDLL(name)
        vp, i32 = ctypes.c_void_p, ctypes.c_int32
        egl.eglGetProcAddress.restype, egl.eglGetProcAddress.argtypes = vp, [ctypes.c_char_p]
        egl.eglGetDisplay.restype, egl.eglGetDisplay.argtypes = vp, [vp]
        egl.eglInitialize.argtypes = [vp, ctypes.POINTER(i32), ctypes.POINTER(i32)]
        egl.eglTerminate.argtypes = [vp]
        display = None
        query = egl.eglGetProcAddress(b"eglQueryDevicesEXT")
        get_platform_display = egl.eglGetProcAddress(b"eglGetPlatformDisplayEXT")
        if query and get_platform_display:
            devices, n = (vp * 4)(), i32(0)
            if ctypes.CFUNCTYPE(ctypes.c_uint, i32, ctypes.POINTER(vp), ctypes.POINTER(i32))(query)(
                    4, devices, ctypes.byref(n)) and n.value > 0:
                EGL_PLATFORM_DEVICE_EXT = 0x313F
                display = ctypes.CFUNCTYPE(vp, ctypes.c_uint, vp, vp)(get_platform_display)(
                    EGL_PLATFORM_DEVICE_EXT, devices[0], None)
        display = display or egl.eglGetDisplay(None)
        if not display:
            return False
        major, minor = i32(0), i32(0)
        ok = bool(egl.eglInitialize(display, ctypes.byref(major), ctypes.byref(minor)))
        if ok:
            egl.eglTerminate(display)
        return ok
    except (OSError, AttributeError):   # a broken or foreign libEGL: treat as "no EGL"
        return False


def _pyopengl_platform() -> str | None:
    """The platform PyOpenGL already settled on in this process ("egl", "osmesa", "glx", ...), or
    None while it is still open (``OpenGL.platform`` not imported yet)."""
    mod = sys.modules.get("OpenGL.platform")
    if mod is None:
        return None
    name = type(getattr(mod, "PLATFORM", None)).__name__.lower()
    for known in ("egl", "osmesa", "glx", "darwin", "win32"):
        if known in name:
            return known
    return name


def _gl_failed(forced: str, platform: str, why: str) -> str:
    if forced:
        raise MrdError(f"MRD_RENDER_BACKEND={forced}: expected a working {platform} OpenGL "
                       f"context, found none ({why}); install the headless GL libraries "
                       f"(libegl1 or libosmesa6) or use MRD_RENDER_BACKEND=matplotlib")
    warnings.warn(f"offscreen OpenGL ({platform}) unavailable ({why}); rendering with matplotlib",
                  RuntimeWarning, stacklevel=4)
    return "matplotlib"


def _renderer(config: RenderConfig):
    """The cached renderer of this look (built on first use, reused across calls)."""
    cache = _STATE.setdefault("renderers", {})
    if config not in cache:
        if backend() == "matplotlib":
            cache[config] = MplBodyRenderer(config)
        else:
            from .gl import GLBodyRenderer
            cache[config] = GLBodyRenderer(config)
    return cache[config]


def _config(config: RenderConfig | None, width: int | None, height: int | None) -> RenderConfig:
    cfg = config or RenderConfig()
    cfg = replace(cfg, width=int(width or cfg.width), height=int(height or cfg.height))
    check_size(cfg.width, cfg.height)
    return cfg


# --------------------------------------------------------------------------------------------
# Frames
# --------------------------------------------------------------------------------------------

def render_frames(joints, width: int | None = None, height: int | None = None, *, view="front",
                  fps: float | None = None,
                  config: RenderConfig | None = None, progress: bool | None = None) -> np.ndarray:
    """Render a dance to images.

    joints: a ``Motion`` or (N, 24, 3) joint positions (metres, y-up); a single (24, 3) frame too.
    view:   a name in ``VIEWS`` ("front", "side", ...), an (azimuth, elevation) pair in degrees,
            or a list of those: the views then sit side by side (width ``V * width``).
    fps:    frame rate for the camera's follow smoothing (default: the Motion's, else 30).
    width, height: pixels per view (default: the config's, 320 x 240).
    Returns (N, height, V * width, 3) uint8.
    """
    j = as_joints(joints)
    rate = fps_of(joints, fps)
    cfg = _config(config, width, height)
    views = list(view) if isinstance(view, list) else [view]
    floor = floor_height_of(j)
    targets = follow_targets(j, rate, cfg, floor)
    cams = [camera_poses(targets, cfg, v) for v in views]
    r = _renderer(cfg)
    out = np.empty((len(j), cfg.height, cfg.width * len(views), 3), dtype=np.uint8)
    show = progress if progress is not None else (None if len(j) > PROGRESS_MIN_FRAMES else False)
    for t in track(range(len(j)), show, desc="render", unit="frame"):
        for k, v in enumerate(views):
            if isinstance(r, MplBodyRenderer):
                img = r.render(j[t], v, targets[t], floor)
            else:
                img = r.render(j[t], cams[k][t], targets[t], floor)
            out[t, :, k * cfg.width:(k + 1) * cfg.width] = img
    return out


def render_panels(motions, titles=None, width: int | None = None, height: int | None = None, *,
                  view="front", fps: float | None = None, config: RenderConfig | None = None,
                  progress: bool | None = None) -> np.ndarray:
    """Several dances side by side (e.g. ground truth | stage 1 | stage 2), each with its own
    follow camera and an optional title drawn on top.

    motions: a list of K Motions or (N_k, 24, 3) arrays; shorter ones hold their last frame.
    Returns (max N_k, height, K * width (x V views), 3) uint8.
    """
    motions = list(motions)
    if not motions:
        raise DataError("render_panels: expected at least one motion, found none")
    if titles is not None and len(titles) != len(motions):
        raise DataError(f"render_panels titles: expected {len(motions)} titles, "
                        f"found {len(titles)}")
    panels = [render_frames(m, width, height, view=view, fps=fps, config=config, progress=progress)
              for m in motions]
    n = max(len(p) for p in panels)
    panels = [np.concatenate([p, np.repeat(p[-1:], n - len(p), axis=0)]) if len(p) < n else p
              for p in panels]
    if titles is not None:
        panels = [_draw_title(p, t) for p, t in zip(panels, titles)]
    return np.concatenate(panels, axis=2)


def _draw_title(frames: np.ndarray, text: str) -> np.ndarray:
    """Write ``text`` at the top centre of every frame (same label: drawn once, pasted N times)."""
    from PIL import Image, ImageDraw, ImageFont

    h, w = frames.shape[1:3]
    size = max(10, h // 16)
    try:
        font = ImageFont.load_default(size=size)
    except TypeError:     # Pillow < 10.1 has one fixed bitmap font
        font = ImageFont.load_default()
    band = np.asarray(frames[0, : size + 8]).copy()
    img = Image.fromarray(band)
    draw = ImageDraw.Draw(img)
    tw = draw.textlength(text, font=font)
    draw.text(((w - tw) / 2, 3), text, fill=(30, 30, 35), font=font)
    band = np.asarray(img)
    out = frames.copy()
    # paste only the pixels the text changed, so a head reaching into the band stays visible
    mask = np.any(band != np.asarray(frames[0, : size + 8]), axis=-1)
    out[:, : size + 8][:, mask] = band[mask]
    return out


def contact_sheet(joints, n: int = 8, path=None, *, cols: int = 4, width: int = 240,
                  height: int = 180, view="front", fps: float | None = None,
                  config: RenderConfig | None = None) -> np.ndarray:
    """A grid of ``n`` evenly spaced frames of a dance, each labelled with its time in seconds.

    Written as PNG to ``path`` (atomically) when given. Returns (rows * height, cols * width, 3).
    """
    j = as_joints(joints)
    rate = fps_of(joints, fps)
    if n < 1:
        raise DataError(f"contact_sheet n: expected at least 1 frame, found {n}")
    idx = np.unique(np.linspace(0, len(j) - 1, n).round().astype(int))
    cfg = _config(config, width, height)
    # render every picked frame with the camera of the whole sequence, so framing matches a video
    floor = floor_height_of(j)
    targets = follow_targets(j, rate, cfg, floor)[idx]
    r = _renderer(cfg)
    cams = camera_poses(targets, cfg, view)
    tiles = []
    for k, t in enumerate(idx):
        img = (r.render(j[t], view, targets[k], floor) if isinstance(r, MplBodyRenderer)
               else r.render(j[t], cams[k], targets[k], floor))
        tiles.append(_draw_title(img[None], f"t = {t / rate:.2f} s")[0])
    cols = min(cols, len(tiles))
    rows = -(-len(tiles) // cols)
    sheet = np.full((rows * cfg.height, cols * cfg.width, 3), 255, dtype=np.uint8)
    for k, tile in enumerate(tiles):
        r0, c0 = divmod(k, cols)
        sheet[r0 * cfg.height:(r0 + 1) * cfg.height, c0 * cfg.width:(c0 + 1) * cfg.width] = tile
    if path is not None:
        import imageio.v3 as iio
        with atomic_path(path, suffix=".png") as tmp:
            iio.imwrite(tmp, sheet, extension=".png")
    return sheet
