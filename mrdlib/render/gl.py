"""Offscreen OpenGL rendering of the mesh-free body with pyrender (EGL or OSMesa).

One ``GLBodyRenderer`` holds one pyrender scene and one ``OffscreenRenderer``: the meshes (a sphere
per joint, a capsule per bone, a checker floor) are built once; each frame only moves their nodes
(``scene.set_pose``), moves the camera and reads the pixels back.

Importing this module selects PyOpenGL's platform (``PYOPENGL_PLATFORM``), which PyOpenGL allows
once per process: call ``mrdlib.render.backend()`` rather than importing it directly.
"""
from __future__ import annotations

import os

import numpy as np

from ..skeleton import SMPL24
from .scene import BONES, RenderConfig, floor_offset, segment_transforms

if not hasattr(np, "infty"):      # pyrender 0.1.45 still uses the alias that numpy 2 removed
    np.infty = np.inf

import pyrender  # noqa: E402
import trimesh  # noqa: E402

HEAD = SMPL24.index("head")


def platform() -> str:
    """The PyOpenGL platform this process uses ("egl", "osmesa", ...)."""
    return os.environ.get("PYOPENGL_PLATFORM", "")


def _material(rgb) -> "pyrender.MetallicRoughnessMaterial":
    return pyrender.MetallicRoughnessMaterial(baseColorFactor=(*rgb, 1.0), metallicFactor=0.0,
                                              roughnessFactor=0.8)


def _floor_mesh(config: RenderConfig) -> "pyrender.Mesh":
    """A flat checkerboard of ``floor_cells`` x ``floor_cells`` squares centred at the origin."""
    n, c = config.floor_cells, config.floor_cell
    verts, faces, colors = [], [], []
    for i in range(n):
        for k in range(n):
            x0, z0 = (i - n / 2) * c, (k - n / 2) * c
            base = len(verts)
            verts += [(x0, 0, z0), (x0, 0, z0 + c), (x0 + c, 0, z0 + c), (x0 + c, 0, z0)]
            faces += [(base, base + 1, base + 2), (base, base + 2, base + 3)]   # normals +y
            rgb = config.floor_colors[(i + k) % 2]
            colors += [(*[int(255 * v) for v in rgb], 255)] * 2
    tm = trimesh.Trimesh(np.array(verts, float), np.array(faces), face_colors=np.array(colors),
                         process=False)
    return pyrender.Mesh.from_trimesh(tm, smooth=False)


class GLBodyRenderer:
    """Renders (24, 3) joint frames to (H, W, 3) uint8 images; build once, call ``render`` per
    frame.

    The body is a few *instanced* meshes: one sphere mesh per side colour drawn at every joint of
    that side, one unit cylinder per side colour stretched onto every bone (the joint spheres cap
    the cylinders, so each bone reads as a capsule), a larger sphere for the head. A frame uploads
    the new instance transforms (a few KB) instead of rebuilding anything: seven draw calls for
    the body instead of forty-seven, which is what makes 30+ fps possible on a software rasteriser.
    """

    def __init__(self, config: RenderConfig):
        self.config = config
        self.scene = pyrender.Scene(bg_color=(*config.background, 1.0), ambient_light=(0.35,) * 3)
        self._groups = []        # (pyrender.Mesh, kind "joint"/"bone", indices into joints/BONES)
        self._build_body()
        self._floor = self.scene.add(_floor_mesh(config))
        aspect = config.width / config.height
        self._camera = self.scene.add(
            pyrender.PerspectiveCamera(yfov=np.radians(config.yfov_deg), aspectRatio=aspect,
                                       znear=0.05, zfar=60.0), pose=np.eye(4))
        # soft lighting: a key light from the front-top and a weaker fill from the back-side, on
        # top of the scene's ambient term
        for direction, intensity in (((0.3, -1.0, -0.6), 2.6), ((-0.6, -0.4, 0.7), 1.2)):
            self.scene.add(pyrender.DirectionalLight(color=np.ones(3), intensity=intensity),
                           pose=_light_pose(direction))

    def _build_body(self) -> None:
        cfg = self.config
        shapes = {
            "joint": trimesh.creation.icosphere(subdivisions=2, radius=cfg.joint_radius),
            "head": trimesh.creation.icosphere(subdivisions=2, radius=cfg.head_radius),
            "bone": trimesh.creation.cylinder(radius=cfg.bone_radius, height=1.0, sections=14),
        }
        groups: dict = {}
        for j in range(SMPL24.n_joints):
            kind = "head" if j == HEAD else "joint"
            groups.setdefault((kind, cfg.side_color(j)), []).append(j)
        for b, (_, c) in enumerate(BONES):
            groups.setdefault(("bone", cfg.side_color(c)), []).append(b)
        for (kind, rgb), idx in groups.items():
            poses = np.tile(np.eye(4), (len(idx), 1, 1))
            mesh = pyrender.Mesh.from_trimesh(shapes[kind], material=_material(rgb), poses=poses,
                                              smooth=kind != "bone")
            self.scene.add(mesh)
            self._groups.append((mesh, kind, np.array(idx)))

    def _instance_poses(self, joints: np.ndarray) -> list:
        parents = np.array([p for p, _ in BONES])
        children = np.array([c for _, c in BONES])
        bones = segment_transforms(joints[parents], joints[children], 1.0)   # (23, 4, 4)
        out = []
        for _, kind, idx in self._groups:
            if kind == "bone":
                out.append(bones[idx])
            else:
                p = np.tile(np.eye(4), (len(idx), 1, 1))
                p[:, :3, 3] = joints[idx]
                out.append(p)
        return out

    def render(self, joints: np.ndarray, camera_pose: np.ndarray, floor_target=None,
               floor_height: float = 0.0) -> np.ndarray:
        """One frame: joints (24, 3) metres, camera_pose (4, 4) -> (H, W, 3) uint8. The floor sits
        at ``floor_height`` under ``floor_target`` (3,) (snapped, see ``floor_offset``)."""
        renderer = shared_offscreen(self.config.width, self.config.height, self.config.msaa)
        renderer._platform.make_current()
        for (mesh, _, _), poses in zip(self._groups, self._instance_poses(joints)):
            _set_instance_poses(mesh.primitives[0], poses)
        floor = np.eye(4)
        if floor_target is not None:
            floor[:3, 3] = floor_offset(np.asarray(floor_target, float), self.config)
        floor[1, 3] = floor_height
        self.scene.set_pose(self._floor, floor)
        self.scene.set_pose(self._camera, np.array(camera_pose, float))
        color, _ = renderer.render(self.scene, flags=pyrender.RenderFlags.NONE)
        return np.ascontiguousarray(color[..., :3])


def _set_instance_poses(primitive, poses: np.ndarray) -> None:
    """Replace the instance transforms of a pyrender primitive in place.

    Before its first draw the primitive only holds ``poses``; once uploaded, its second GL buffer
    is the (K, 4, 4) model-matrix buffer (pyrender 0.1.45, ``Primitive._add_to_context``), which is
    overwritten with ``glBufferSubData`` (same size, column-major like pyrender writes it).
    """
    primitive.poses = poses
    if primitive._in_context():
        from OpenGL import GL
        data = np.ascontiguousarray(np.transpose(poses, (0, 2, 1)), dtype=np.float32)
        GL.glBindBuffer(GL.GL_ARRAY_BUFFER, primitive._buffers[1])
        GL.glBufferSubData(GL.GL_ARRAY_BUFFER, 0, data.nbytes, data)
        GL.glBindBuffer(GL.GL_ARRAY_BUFFER, 0)


def _light_pose(direction) -> np.ndarray:
    """(4, 4) pose of a directional light shining along ``direction`` (its local -z)."""
    from .scene import look_at
    d = np.asarray(direction, float)
    return look_at(-d, np.zeros(3), up=(0.0, 0.0, 1.0) if abs(d[1]) > 0.99 else (0.0, 1.0, 0.0))


_OFFSCREEN: list = []     # the one OffscreenRenderer of this process (see shared_offscreen)
_MSAA = {"samples": 4}    # samples of pyrender's multisampled framebuffer (see _use_msaa)


def _install_msaa_hook() -> None:
    """Let us choose the multisampling of pyrender's main framebuffer.

    pyrender 0.1.45 hard-codes 4x MSAA (``Renderer._configure_main_framebuffer``); on a software
    rasteriser (Mesa llvmpipe) that costs about a third of the frame time. pyrender calls the GL
    function through its module namespace, so a wrapper there substitutes our sample count
    (0 = a plain single-sampled buffer).
    """
    import pyrender.renderer as pr
    if getattr(pr, "_mrd_msaa_hook", False):
        return
    original = pr.glRenderbufferStorageMultisample

    def storage(target, samples, internal_format, width, height):
        return original(target, _MSAA["samples"], internal_format, width, height)

    pr.glRenderbufferStorageMultisample = storage
    pr._mrd_msaa_hook = True


def shared_offscreen(width: int, height: int, msaa: int = 4) -> "pyrender.OffscreenRenderer":
    """The process's single offscreen GL context, sized ``width`` x ``height`` with ``msaa``
    samples per pixel.

    One context for the whole process, never deleted: with EGL, deleting any pyrender
    OffscreenRenderer terminates the display that every other one shares (their next frame fails
    with EGL_BAD_CONTEXT), so scenes come and go but the context stays.
    """
    _install_msaa_hook()
    if not _OFFSCREEN:
        _MSAA["samples"] = msaa
        _OFFSCREEN.append(pyrender.OffscreenRenderer(width, height))
    r = _OFFSCREEN[0]
    if msaa != _MSAA["samples"]:
        _MSAA["samples"] = msaa
        if r._renderer is not None:          # rebuilt with the new sample count on the next frame
            r._platform.make_current()
            r._renderer._delete_main_framebuffer()
    if (r.viewport_width, r.viewport_height) != (width, height):
        r.viewport_width, r.viewport_height = width, height
    return r


def probe() -> None:
    """Create the shared context (raises when this platform cannot render)."""
    shared_offscreen(16, 16)
