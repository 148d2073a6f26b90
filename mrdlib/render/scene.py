"""What every renderer of mrdlib shares: the look (``RenderConfig``), the body's segments and
colours, and the follow camera. Pure numpy, no GL: ``mrdlib.render.gl`` and ``mrdlib.render.mpl``
draw the same scene from these numbers, so the GL frames and the matplotlib fallback agree on
framing.

Conventions: y-up metres, like the rest of mrdlib. A camera pose is a (4, 4) camera-to-world matrix
in OpenGL's convention (the camera looks along its own -z, +y is up in the image).

Shapes: ``N`` frames, ``J`` = 24 joints, ``V`` views.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import DataError
from ..skeleton import SMPL24

#: Bones of the mesh-free body: (parent, child) for every non-root joint of SMPL24.
BONES = tuple((p, c) for c, p in enumerate(SMPL24.parents) if p >= 0)
#: Side of each joint: +1 left, -1 right, 0 centre (from SMPL's joint names).
SIDES = tuple(1 if n.startswith("left_") else -1 if n.startswith("right_") else 0
              for n in SMPL24.names)

#: Named views: (azimuth, elevation) in degrees. Azimuth 0 looks at the body's front (SMPL +z):
#: the camera sits on +z and looks towards -z; 90 sits on the body's left (+x).
VIEWS = {
    "front": (0.0, 12.0),
    "three_quarter": (35.0, 15.0),
    "side": (90.0, 10.0),
    "back": (180.0, 12.0),
    "top": (0.0, 75.0),
}


@dataclass(frozen=True)
class RenderConfig:
    """How a dance is drawn. Colours are RGB in [0, 1]; lengths in metres."""

    width: int = 320
    height: int = 240
    left_color: tuple = (0.18, 0.45, 0.85)     # blue: the dancer's left side
    right_color: tuple = (0.90, 0.38, 0.18)    # orange: the dancer's right side
    centre_color: tuple = (0.55, 0.55, 0.58)   # grey: spine, head, pelvis
    background: tuple = (0.97, 0.97, 0.98)
    floor_colors: tuple = ((0.86, 0.87, 0.89), (0.74, 0.76, 0.79))
    floor_cell: float = 0.5                    # checker square, metres
    floor_cells: int = 24                      # squares per side (floor = 12 m x 12 m)
    bone_radius: float = 0.04
    joint_radius: float = 0.05
    head_radius: float = 0.10
    distance: float = 3.6                      # camera to target, metres
    target_height: float = 0.95                # the camera looks at this height above the floor
    yfov_deg: float = 45.0
    follow_sigma_s: float = 0.5                # camera follow smoothing (Gaussian sigma, seconds)
    view: str = "front"
    msaa: int = 0                              # GL MSAA (0: off, fastest on a CPU; 4: smooth)

    @classmethod
    def tiny(cls) -> "RenderConfig":
        return cls()

    @classmethod
    def paper(cls) -> "RenderConfig":
        return cls(width=640, height=480, msaa=4)

    def side_color(self, joint: int) -> tuple:
        """Colour of a joint (and of the bone ending at it) by its side."""
        s = SIDES[joint]
        return self.left_color if s > 0 else self.right_color if s < 0 else self.centre_color


def as_joints(joints_or_motion) -> np.ndarray:
    """(N, 24, 3) float64 joint positions from a ``Motion`` (by FK), an (N, 24, 3) or a single
    (24, 3) array. Raises DataError naming the expected shape."""
    if hasattr(joints_or_motion, "joints") and callable(joints_or_motion.joints):
        j = np.asarray(joints_or_motion.joints(), dtype=np.float64)
    else:
        j = np.asarray(joints_or_motion, dtype=np.float64)
    if j.ndim == 2:
        j = j[None]
    if j.ndim != 3 or j.shape[1:] != (SMPL24.n_joints, 3) or len(j) == 0:
        raise DataError(f"joints: expected a Motion or an (N, {SMPL24.n_joints}, 3) array with "
                        f"N >= 1, found shape {j.shape}")
    if not np.isfinite(j).all():
        raise DataError(f"joints: expected finite positions, "
                        f"found {int((~np.isfinite(j)).sum())} NaN/inf")
    return j


def fps_of(joints_or_motion, fps: float | None, default: float = 30.0) -> float:
    """The frame rate: the argument, else the Motion's, else ``default``."""
    if fps is not None:
        return float(fps)
    return float(getattr(joints_or_motion, "fps", default))


def follow_targets(joints: np.ndarray, fps: float, config: RenderConfig,
                   floor_height: float = 0.0) -> np.ndarray:
    """(N, 3) points the camera looks at: the pelvis's floor position, smoothed over time by a
    Gaussian of ``config.follow_sigma_s`` seconds (so the camera glides instead of shaking), at
    ``config.target_height`` above the floor (``floor_height``, metres)."""
    from scipy.ndimage import gaussian_filter1d

    xz = joints[:, 0, [0, 2]]
    sigma = config.follow_sigma_s * fps
    if sigma > 0 and len(xz) > 1:
        xz = gaussian_filter1d(xz, sigma=sigma, axis=0, mode="nearest")
    target = np.empty((len(joints), 3))
    target[:, 0], target[:, 2] = xz[:, 0], xz[:, 1]
    target[:, 1] = floor_height + config.target_height
    return target


def view_angles(view) -> tuple:
    """(azimuth, elevation) degrees of a named view or an explicit pair."""
    if isinstance(view, str):
        if view not in VIEWS:
            raise DataError(f"view: expected one of {tuple(VIEWS)} or (azimuth, elevation), "
                            f"found {view!r}")
        return VIEWS[view]
    az, el = view
    return float(az), float(el)


def look_at(eye: np.ndarray, target: np.ndarray, up=(0.0, 1.0, 0.0)) -> np.ndarray:
    """(4, 4) camera-to-world pose at ``eye`` looking at ``target`` (OpenGL: view along -z)."""
    eye, target, up = (np.asarray(a, dtype=np.float64) for a in (eye, target, up))
    z = eye - target
    z /= np.linalg.norm(z)
    x = np.cross(up, z)
    if np.linalg.norm(x) < 1e-8:          # looking straight down: any horizontal x will do
        x = np.array([1.0, 0.0, 0.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    pose = np.eye(4)
    pose[:3, 0], pose[:3, 1], pose[:3, 2], pose[:3, 3] = x, y, z, eye
    return pose


def floor_height_of(joints: np.ndarray) -> float:
    """Height of the floor under a sequence: its lowest joint (AIST++'s floor is not at y = 0)."""
    return float(joints[..., 1].min())


def camera_poses(targets: np.ndarray, config: RenderConfig, view=None) -> np.ndarray:
    """(N, 4, 4) follow-camera poses for (N, 3) look-at ``targets``: at ``config.distance`` from
    each target, in the direction given by the view's azimuth and elevation."""
    az, el = (np.radians(a) for a in view_angles(config.view if view is None else view))
    direction = np.array([np.sin(az) * np.cos(el), np.sin(el), np.cos(az) * np.cos(el)])
    return np.stack([look_at(t + config.distance * direction, t)
                     for t in np.asarray(targets, float)])


def segment_transforms(a: np.ndarray, b: np.ndarray, rest_length: np.ndarray) -> np.ndarray:
    """(..., 4, 4) transforms that carry a bone modelled along +z, centred at the origin with
    length ``rest_length``, onto the segment a -> b (midpoint, direction, length by z-scaling).

    a, b: (..., 3) end points; rest_length: broadcastable to (...,).
    """
    d = b - a
    length = np.linalg.norm(d, axis=-1)
    z = d / np.maximum(length, 1e-9)[..., None]
    # any unit vector not parallel to z, then an orthonormal frame (x, y, z)
    helper = np.where(np.abs(z[..., 1:2]) < 0.9, np.array([0.0, 1.0, 0.0]),
                      np.array([1.0, 0.0, 0.0]))
    x = np.cross(helper, z)
    x /= np.linalg.norm(x, axis=-1, keepdims=True)
    y = np.cross(z, x)
    scale = length / np.maximum(rest_length, 1e-9)
    out = np.zeros(d.shape[:-1] + (4, 4))
    out[..., :3, 0], out[..., :3, 1], out[..., :3, 2] = x, y, z * scale[..., None]
    out[..., :3, 3] = (a + b) / 2
    out[..., 3, 3] = 1.0
    return out


def floor_offset(target: np.ndarray, config: RenderConfig) -> np.ndarray:
    """(3,) translation of the checker floor under ``target``, snapped to two squares so the
    pattern never jumps: the floor looks endless while the dancer travels."""
    period = 2 * config.floor_cell
    off = np.zeros(3)
    off[[0, 2]] = np.round(target[[0, 2]] / period) * period
    return off


def check_size(width: int, height: int) -> None:
    if not (int(width) == width and int(height) == height and 8 <= width <= 4096
            and 8 <= height <= 4096):
        raise DataError(f"width/height: expected integers in [8, 4096], "
                        f"found {width!r} x {height!r}")
