"""Pictures of dance: offscreen frames, side-by-side panels, videos with sound, contact sheets.

Rendering goes through pyrender offscreen (EGL, else OSMesa) and falls back to matplotlib (Agg)
when no OpenGL works; ``backend()`` names the one in use and ``MRD_RENDER_BACKEND`` (``egl``,
``osmesa`` or ``matplotlib``) forces one. PyOpenGL picks its platform once per process, so the
choice is made once, on first use, and kept.

The body is mesh-free (no SMPL model file): capsule bones and sphere joints, the dancer's left in
blue and right in orange, on an endless checker floor, under a key and a fill light, seen by a
camera that follows the dancer (``mrdlib.render.scene``). One renderer per look is built once and
reused: each frame only moves the instances and the camera.

Streaming: ``iter_frames`` and ``iter_panels`` return a ``FrameStream`` that renders one frame at
a time as it is iterated (every panel of frame t, then frame t + 1), so a video of any length is
encoded without holding its frames (``write_video`` takes the stream). ``render_frames`` and
``render_panels`` fill an array from the same stream: the pixels are the same either way.

Determinism: pyrender keeps a scene's mesh and light nodes in Python sets, ordered by object
address, so the draw order (which wins an equal-depth fragment) and the order the shader sums the
lights (floating point) changed from run to run: a few pixels differed between identical runs.
``_renderer`` replaces those sets with ones in a fixed order (``_fix_draw_order``).

Shapes: ``N`` frames, ``H`` x ``W`` pixels, ``K`` panels, ``V`` views; images are uint8 RGB.
"""
from __future__ import annotations

import ctypes.util
import hashlib
import os
import sys
import warnings
from collections.abc import MutableSet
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
    view_angles,
)

BACKENDS = ("egl", "osmesa", "matplotlib")
#: Renders longer than this many frames show a progress bar (unless ``progress=False``).
PROGRESS_MIN_FRAMES = 300

_STATE: dict = {}          # "backend": the chosen backend name; "renderers": {config: renderer}

__all__ = ["backend", "render_frames", "render_panels", "iter_frames", "iter_panels",
           "FrameStream", "contact_sheet", "plot_skeleton", "RenderConfig", "VIEWS"]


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
            r = GLBodyRenderer(config)
            _fix_draw_order(r.scene)
            cache[config] = r
    return cache[config]


class _OrderedSet(MutableSet):
    """A set that iterates in insertion order (what pyrender's node sets lack)."""

    def __init__(self, items=()):
        self._items = dict.fromkeys(items)

    def __contains__(self, item) -> bool:
        return item in self._items

    def __iter__(self):
        return iter(self._items)

    def __len__(self) -> int:
        return len(self._items)

    def add(self, item) -> None:
        self._items[item] = None

    def discard(self, item) -> None:
        self._items.pop(item, None)


def _node_key(node) -> tuple:
    """A sort key of a pyrender mesh or light node from its content (never its address)."""
    if node.mesh is not None:
        prims = node.mesh.primitives
        return (0,) + tuple((tuple(np.asarray(p.material.baseColorFactor, float).tolist()),
                             hashlib.sha256(np.ascontiguousarray(p.positions).tobytes()).digest(),
                             0 if p.poses is None else len(p.poses)) for p in prims)
    light = node.light
    return (1, type(light).__name__, float(light.intensity),
            tuple(np.asarray(light.color, float).tolist()), np.asarray(node.matrix).tobytes())


def _fix_draw_order(scene) -> None:
    """Give a pyrender scene's mesh and light node sets a fixed order (sorted by content).

    pyrender 0.1.45 keeps them in ``set``s, which iterate in the order of the nodes' addresses:
    the meshes were drawn (and the lights summed in the shader) in an order that changed from
    run to run, and so did a few pixels of every video. Nodes added later keep insertion order.
    """
    for name in ("_mesh_nodes", "_point_light_nodes", "_spot_light_nodes",
                 "_directional_light_nodes"):
        nodes = getattr(scene, name, None)
        if nodes is not None and not isinstance(nodes, _OrderedSet):
            setattr(scene, name, _OrderedSet(sorted(nodes, key=_node_key)))


def _config(config: RenderConfig | None, width: int | None, height: int | None) -> RenderConfig:
    cfg = config or RenderConfig()
    cfg = replace(cfg, width=int(width or cfg.width), height=int(height or cfg.height))
    check_size(cfg.width, cfg.height)
    return cfg


# --------------------------------------------------------------------------------------------
# Frames
# --------------------------------------------------------------------------------------------

#: Frames of forward kinematics (and camera poses) computed at a time while streaming.
FK_CHUNK = 1024


def _is_motion(x) -> bool:
    return callable(getattr(x, "joints", None)) and callable(getattr(x, "crop", None))


class _Dance:
    """One dance made ready to draw frame by frame: its floor, follow-camera targets and the
    renderer of its look. Joints and camera poses of a Motion are computed ``FK_CHUNK`` frames at
    a time, when drawn (the first pass only keeps the pelvis track and the lowest joint): what it
    holds per frame is 24 bytes of targets, whatever the song's length. An (N, 24, 3) array is
    used as given (it is the caller's already)."""

    def __init__(self, joints, width, height, view, fps, config):
        rate = fps_of(joints, fps)
        self.config = cfg = _config(config, width, height)
        self.views = list(view) if isinstance(view, list) else [view]
        for v in self.views:
            view_angles(v)                               # an unknown view is refused now
        if _is_motion(joints) and len(joints) > FK_CHUNK:
            self._motion, self._joints = joints, None
            n = len(joints)
            pelvis = np.empty((n, 1, 3))
            floor = np.inf
            for a in range(0, n, FK_CHUNK):
                j = self._chunk_joints(a, n)
                pelvis[a:a + len(j), 0] = j[:, 0]
                floor = min(floor, floor_height_of(j))
        else:
            self._motion, self._joints = None, as_joints(joints)
            pelvis = self._joints[:, :1]
            floor = floor_height_of(self._joints)
        self.n = len(pelvis)
        self.floor = floor
        self.targets = follow_targets(pelvis, rate, cfg, floor)   # uses the pelvis (joint 0) only
        self.renderer = _renderer(cfg)
        self.height, self.width = cfg.height, cfg.width * len(self.views)
        self._chunk = (-1, None, None)                   # (start, joints, [camera poses per view])

    def __len__(self) -> int:
        return self.n

    def _chunk_joints(self, start: int, n: int) -> np.ndarray:
        """Joints of the Motion's frames [start, start + FK_CHUNK) (FK of that crop alone)."""
        return as_joints(self._motion.crop(start, min(n, start + FK_CHUNK)))

    def at(self, t: int) -> tuple:
        """(joints (24, 3), [camera pose (4, 4) per view]) of frame ``t``."""
        start = t - t % FK_CHUNK
        if self._chunk[0] != start:
            stop = min(self.n, start + FK_CHUNK)
            j = (self._joints[start:stop] if self._motion is None
                 else self._chunk_joints(start, self.n))
            cams = [camera_poses(self.targets[start:stop], self.config, v) for v in self.views]
            self._chunk = (start, j, cams)
        _, j, cams = self._chunk
        return j[t - start], [c[t - start] for c in cams]


def _draw(dance: _Dance, t: int) -> np.ndarray:
    """Frame ``t`` of ``dance``, its views side by side: (H, V * W, 3) uint8. Every frame of
    every render goes through here, once."""
    cfg, r = dance.config, dance.renderer
    joints, cams = dance.at(t)
    target = dance.targets[t]
    out = np.empty((dance.height, dance.width, 3), dtype=np.uint8)
    for k, v in enumerate(dance.views):
        if isinstance(r, MplBodyRenderer):
            img = r.render(joints, v, target, dance.floor)
        else:
            img = r.render(joints, cams[k], target, dance.floor)
        out[:, k * cfg.width:(k + 1) * cfg.width] = img
    return out


class FrameStream:
    """Frames of one or more dances side by side, rendered one at a time as it is iterated.

    ``iter(stream)`` yields ``len(stream)`` fresh (H, W, 3) uint8 frames: for each frame index
    it draws panel 1, panel 2, ... (one pass over time), writes the titles and joins the panels;
    a panel shorter than the longest holds its last frame (drawn once). Memory stays that of a
    few frames whatever the length. Each ``iter()`` renders again (the same pixels).
    ``shape`` is the (N, H, W, 3) of the array ``render_panels`` would return.
    """

    def __init__(self, dances: list, titles=None, progress: bool | None = None):
        self._dances = dances
        self._titles = list(titles) if titles is not None else None
        self._stamps = [None] * len(dances)
        self.n_frames = max(len(d) for d in dances)
        self.height = dances[0].height
        self.width = sum(d.width for d in dances)
        #: the render progress bar: shown for long renders unless ``progress=False``
        self.progress = (progress if progress is not None
                         else (None if self.n_frames > PROGRESS_MIN_FRAMES else False))

    def __len__(self) -> int:
        return self.n_frames

    @property
    def shape(self) -> tuple:
        return (self.n_frames, self.height, self.width, 3)

    def __repr__(self) -> str:
        return f"FrameStream(panels={len(self._dances)}, shape={self.shape})"

    def __iter__(self):
        last = [None] * len(self._dances)
        for t in track(range(self.n_frames), self.progress, desc="render", unit="frame"):
            for k, dance in enumerate(self._dances):
                if t < len(dance):
                    img = _draw(dance, t)
                    if self._titles is not None:
                        _stamp(img, self._title_stamp(k, img))
                    last[k] = img
            yield last[0] if len(last) == 1 else np.concatenate(last, axis=1)

    def _title_stamp(self, k: int, first: np.ndarray) -> tuple:
        """Panel k's title, drawn once over its first frame (see ``_title_stamp``)."""
        if self._stamps[k] is None:
            self._stamps[k] = _title_stamp(first, self._titles[k])
        return self._stamps[k]


def iter_frames(joints, width: int | None = None, height: int | None = None, *, view="front",
                fps: float | None = None, config: RenderConfig | None = None,
                progress: bool | None = None) -> FrameStream:
    """``render_frames`` one frame at a time: a ``FrameStream`` of (height, V * width, 3) uint8
    frames (same arguments, same pixels). The arguments are checked now; frames are rendered as
    the stream is iterated, e.g. by ``write_video(iter_frames(motion), "dance.mp4", 30)``."""
    return FrameStream([_Dance(joints, width, height, view, fps, config)], progress=progress)


def iter_panels(motions, titles=None, width: int | None = None, height: int | None = None, *,
                view="front", fps: float | None = None, config: RenderConfig | None = None,
                progress: bool | None = None) -> FrameStream:
    """``render_panels`` one frame at a time: a ``FrameStream`` of (height, K * width (x V), 3)
    uint8 frames, both panels of a frame drawn in one pass (same arguments, same pixels)."""
    motions = list(motions)
    if not motions:
        raise DataError("render_panels: expected at least one motion, found none")
    if titles is not None and len(titles) != len(motions):
        raise DataError(f"render_panels titles: expected {len(motions)} titles, "
                        f"found {len(titles)}")
    dances = [_Dance(m, width, height, view, fps, config) for m in motions]
    return FrameStream(dances, titles, progress)


def _to_array(stream: FrameStream) -> np.ndarray:
    out = np.empty(stream.shape, dtype=np.uint8)
    for t, frame in enumerate(stream):
        out[t] = frame
    return out


def render_frames(joints, width: int | None = None, height: int | None = None, *, view="front",
                  fps: float | None = None,
                  config: RenderConfig | None = None, progress: bool | None = None) -> np.ndarray:
    """Render a dance to images.

    joints: a ``Motion`` or (N, 24, 3) joint positions (metres, y-up); a single (24, 3) frame too.
    view:   a name in ``VIEWS`` ("front", "side", ...), an (azimuth, elevation) pair in degrees,
            or a list of those: the views then sit side by side (width ``V * width``).
    fps:    frame rate for the camera's follow smoothing (default: the Motion's, else 30).
    width, height: pixels per view (default: the config's, 320 x 240).
    Returns (N, height, V * width, 3) uint8: every frame in memory (230 KB a frame at 320 x 240,
    7 MB a second); for a long video stream them instead (``iter_frames``).
    """
    return _to_array(iter_frames(joints, width, height, view=view, fps=fps, config=config,
                                 progress=progress))


def render_panels(motions, titles=None, width: int | None = None, height: int | None = None, *,
                  view="front", fps: float | None = None, config: RenderConfig | None = None,
                  progress: bool | None = None) -> np.ndarray:
    """Several dances side by side (e.g. ground truth | stage 1 | stage 2), each with its own
    follow camera and an optional title drawn on top.

    motions: a list of K Motions or (N_k, 24, 3) arrays; shorter ones hold their last frame.
    Returns (max N_k, height, K * width (x V views), 3) uint8, all in memory (``iter_panels``
    streams the same frames).
    """
    return _to_array(iter_panels(motions, titles, width, height, view=view, fps=fps,
                                 config=config, progress=progress))


def _title_stamp(frame: np.ndarray, text: str) -> tuple:
    """``text`` written at the top centre of ``frame`` (H, W, 3): (rows, mask, pixels), the
    pixels the text changed in the top ``rows`` rows. Pasting only those (``_stamp``) keeps a
    head reaching into the band visible; the same stamp goes on every frame of a panel."""
    from PIL import Image, ImageDraw, ImageFont

    h, w = frame.shape[:2]
    size = max(10, h // 16)
    try:
        font = ImageFont.load_default(size=size)
    except TypeError:     # Pillow < 10.1 has one fixed bitmap font
        font = ImageFont.load_default()
    rows = size + 8
    before = np.asarray(frame[:rows])
    img = Image.fromarray(before.copy())
    draw = ImageDraw.Draw(img)
    tw = draw.textlength(text, font=font)
    draw.text(((w - tw) / 2, 3), text, fill=(30, 30, 35), font=font)
    band = np.asarray(img)
    mask = np.any(band != before, axis=-1)
    return rows, mask, band[mask]


def _stamp(frame: np.ndarray, stamp: tuple) -> None:
    """Paste a ``_title_stamp`` onto ``frame`` (H, W, 3), in place."""
    rows, mask, pixels = stamp
    frame[:rows][mask] = pixels


def _draw_title(frames: np.ndarray, text: str) -> np.ndarray:
    """Write ``text`` at the top centre of every frame (same label: drawn once, pasted N times)."""
    stamp = _title_stamp(frames[0], text)
    out = frames.copy()
    for frame in out:
        _stamp(frame, stamp)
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
        write_png(sheet, path)
    return sheet


def write_png(image, path) -> str:
    """Write an (H, W, 3) uint8 image as PNG, atomically: Pillow's encoder at a fixed level and
    no metadata chunks (no time, no software), so the same pixels give the same bytes."""
    from PIL import Image

    img = np.ascontiguousarray(image, dtype=np.uint8)
    with atomic_path(path, suffix=".png") as tmp:
        Image.fromarray(img).save(tmp, format="PNG", compress_level=6, optimize=False)
    return os.fspath(path)
