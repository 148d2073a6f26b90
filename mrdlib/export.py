"""Writing dances in the formats other tools read: BVH (Blender, MotionBuilder), AIST++ pickles and
EDGE pickles.

BVH (Biovision hierarchy): a ``HIERARCHY`` of joints with rest ``OFFSET``s and ``CHANNELS``, then a
``MOTION`` block with one line of channel values per frame. Its forward kinematics is ours
(``mrdlib.skeleton``): with ``L_i`` the rotation from joint i's Euler channels,

    R_0 = L_0,  p_0 = root;     R_i = R_parent L_i,  p_i = R_parent o_i + p_parent

so the SMPL offsets go in as ``OFFSET`` and each local rotation as Euler angles in degrees. The
channel order ``Zrotation Xrotation Yrotation`` means ``L = Rz(a) Rx(b) Ry(c)`` (intrinsic Z-X-Y,
scipy's ``"ZXY"``), the common choice for y-up bodies.

EDGE (Tseng et al., CVPR 2023) works z-up: its dataset code rotates AIST++'s y-up data by +90
degrees about x, ``(x, y, z) -> (x, -z, y)``, applied to the root rotation and position. Its
output pickles hold ``smpl_poses`` (T, 72), ``smpl_trans`` (T, 3) and ``full_pose`` (T, 24, 3)
joint positions, all in that z-up frame, at 30 fps. We convert at export and import only: the
rest of the library works y-up, as AIST++ does.
"""
from __future__ import annotations

import os
import warnings

import numpy as np

from . import rotations as rot
from .errors import DataError
from .io_utils import atomic_path
from .motion import MODEL_FPS, N_JOINTS, Motion, check_axis_angle, frame_blocks
from .skeleton import SMPL24

#: BVH rotation channel order (intrinsic): L = Rz Rx Ry.
BVH_EULER_ORDER = "ZXY"
#: Y-up (AIST++, ours) -> z-up (EDGE): +90 degrees about x.
Y_UP_TO_Z_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
EDGE_FPS = MODEL_FPS


def _check_motion(motion, name: str = "motion") -> Motion:
    if not isinstance(motion, Motion):
        raise DataError(f"{name}: expected a mrdlib.motion.Motion, found {type(motion).__name__}")
    return motion


# --------------------------------------------------------------------------------------------
# BVH
# --------------------------------------------------------------------------------------------

def bvh_euler_degrees(motion: Motion) -> np.ndarray:
    """(T, 24, 3) BVH rotation channels of every joint, degrees, in ``BVH_EULER_ORDER``."""
    from scipy.spatial.transform import Rotation

    eul = np.empty((len(motion), N_JOINTS, 3))
    for a, b in frame_blocks(len(motion)):           # memory bounded by the block
        mats = rot.axis_angle_to_matrix(motion.rotations[a:b]).reshape(-1, 3, 3)
        with warnings.catch_warnings():
            # at gimbal lock scipy warns and picks one of the equivalent angle triples: exact
            warnings.filterwarnings("ignore", message=".*[Gg]imbal lock.*")
            part = Rotation.from_matrix(mats).as_euler(BVH_EULER_ORDER, degrees=True)
        eul[a:b] = part.reshape(b - a, N_JOINTS, 3)
    return eul


def bvh_text(motion: Motion, *, scale: float = 1.0, skeleton=SMPL24, decimals: int = 6) -> str:
    """The BVH file of ``motion`` as text. ``scale`` multiplies lengths (1.0: metres, as Blender
    expects; 100.0: centimetres, as many mocap tools do). Any fps (``Frame Time`` = 1 / fps)."""
    return "".join(bvh_chunks(motion, scale=scale, skeleton=skeleton, decimals=decimals))


def bvh_chunks(motion: Motion, *, scale: float = 1.0, skeleton=SMPL24, decimals: int = 6):
    """``bvh_text`` as a generator of text pieces (the hierarchy, then a block of frames at a
    time): ``write_bvh`` streams them to the file, so memory does not grow with the song."""
    m = _check_motion(motion)
    names = skeleton.names
    children = [skeleton.children(j) for j in range(skeleton.n_joints)]
    rot_channels = " ".join(f"{a}rotation" for a in BVH_EULER_ORDER)
    fmt = f"{{:.{decimals}f}}"
    lines = ["HIERARCHY"]

    def emit(j: int, depth: int) -> None:
        pad = "  " * depth
        off = skeleton.offsets[j] * scale if skeleton.parents[j] >= 0 else np.zeros(3)
        head = "ROOT" if skeleton.parents[j] < 0 else "JOINT"
        lines.append(f"{pad}{head} {names[j]}")
        lines.append(f"{pad}{{")
        lines.append(f"{pad}  OFFSET " + " ".join(fmt.format(v) for v in off))
        if skeleton.parents[j] < 0:
            lines.append(f"{pad}  CHANNELS 6 Xposition Yposition Zposition {rot_channels}")
        else:
            lines.append(f"{pad}  CHANNELS 3 {rot_channels}")
        for c in children[j]:
            emit(c, depth + 1)
        if not children[j]:
            # an End Site gives the leaf a visible length in viewers: half the incoming bone
            tip = skeleton.offsets[j] * 0.5 * scale
            lines.append(f"{pad}  End Site")
            lines.append(f"{pad}  {{")
            lines.append(f"{pad}    OFFSET " + " ".join(fmt.format(v) for v in tip))
            lines.append(f"{pad}  }}")
        lines.append(f"{pad}}}")

    emit(0, 0)
    # MOTION: channels in the order the hierarchy declared them (depth-first)
    order = []

    def walk(j: int) -> None:
        order.append(j)
        for c in children[j]:
            walk(c)

    walk(0)
    lines += ["MOTION", f"Frames: {len(m)}", f"Frame Time: {1.0 / m.fps:.8f}"]
    yield "\n".join(lines) + "\n"
    for a, b in frame_blocks(len(m)):
        if b == a:
            break
        part = m.crop(a, b)
        eul = bvh_euler_degrees(part)[:, order]                           # (b - a, J, 3)
        values = np.concatenate([part.root * scale, eul.reshape(b - a, -1)], axis=1)
        yield "".join(" ".join(fmt.format(v) for v in row) + "\n" for row in values)


def write_bvh(path, motion: Motion, *, scale: float = 1.0) -> str:
    """Write ``motion`` as a BVH file for the SMPL 24 hierarchy (atomic). Returns ``path``."""
    path = os.fspath(path)
    if not path.lower().endswith(".bvh"):
        raise DataError(f"{path}: expected a .bvh file name, "
                        f"found {os.path.splitext(path)[1] or 'no extension'}")
    chunks = bvh_chunks(motion, scale=scale)
    with atomic_path(path) as tmp:
        with open(tmp, "w", encoding="ascii", newline="\n") as f:
            for text in chunks:
                f.write(text)
    return path


# --------------------------------------------------------------------------------------------
# AIST++ and EDGE pickles
# --------------------------------------------------------------------------------------------

def write_aistpp_pickle(path, motion: Motion, *, scaling: float = 1.0) -> str:
    """Write an AIST++ motion pickle (60 fps, y-up; ``smpl_trans = root * scaling``), readable
    by ``mrdlib.data.aistpp.load_motion`` and by AIST++'s own tools. Returns ``path``."""
    from .data import aistpp

    aistpp.save_motion(os.fspath(path), _check_motion(motion), scaling=scaling)
    return os.fspath(path)


def to_z_up(motion: Motion) -> tuple:
    """(root rotations (T, 3) axis-angle, root positions (T, 3)) in EDGE's z-up frame:
    ``R0' = Y_UP_TO_Z_UP R0``, ``p0' = Y_UP_TO_Z_UP p0`` (rotating the root rotates every joint)."""
    r0 = Y_UP_TO_Z_UP @ rot.axis_angle_to_matrix(motion.rotations[:, 0])
    return rot.matrix_to_axis_angle(r0), motion.root @ Y_UP_TO_Z_UP.T


def edge_dict(motion: Motion, fps: float = EDGE_FPS) -> dict:
    """EDGE's output dict of ``motion`` (resampled to ``fps``), z-up."""
    m = _check_motion(motion)
    m = m if m.fps == fps else m.resample(fps)
    root_rot, root_pos = to_z_up(m)
    poses = m.rotations.copy()
    poses[:, 0] = root_rot
    return {
        "smpl_poses": poses.reshape(len(m), 3 * N_JOINTS).astype(np.float32),
        "smpl_trans": root_pos.astype(np.float32),
        "full_pose": (m.joints() @ Y_UP_TO_Z_UP.T).astype(np.float32),
    }


def write_edge_pickle(path, motion: Motion, *, fps: float = EDGE_FPS) -> str:
    """Write an EDGE-format pickle (``smpl_poses``, ``smpl_trans``, ``full_pose``; z-up, 30 fps
    by default). Returns ``path``."""
    from .data import safe_pickle

    path = os.fspath(path)
    with atomic_path(path, suffix=".pkl") as tmp:
        with open(tmp, "wb") as f:
            f.write(safe_pickle.dumps(edge_dict(motion, fps)))
    return path


def read_edge_pickle(path, *, fps: float = EDGE_FPS) -> Motion:
    """Read an EDGE-format pickle back into our y-up ``Motion`` at ``fps`` (EDGE's is 30).

    Raises DataError naming the file unless it holds real-valued ``smpl_poses`` (T, 72) and
    ``smpl_trans`` (T, 3), finite.
    """
    from .data import safe_pickle
    from .errors import check_finite, describe_keys, real_array

    path = os.fspath(path)
    d = safe_pickle.load(path)
    if not isinstance(d, dict):
        raise DataError(f"{path}: expected a dict of arrays (an EDGE pickle), "
                        f"found {type(d).__name__}")
    for key in ("smpl_poses", "smpl_trans"):
        if key not in d:
            raise DataError(f"{path}: expected key {key!r} in an EDGE pickle, "
                            f"found keys {describe_keys(d)}")
    poses = real_array(f"{path}: smpl_poses", d["smpl_poses"])
    trans = real_array(f"{path}: smpl_trans", d["smpl_trans"])
    if poses.ndim != 2 or poses.shape[1] != 3 * N_JOINTS:
        raise DataError(f"{path}: smpl_poses: expected (T, {3 * N_JOINTS}), found {poses.shape}")
    if trans.shape != (len(poses), 3):
        raise DataError(f"{path}: smpl_trans: expected shape ({len(poses)}, 3), "
                        f"found {trans.shape}")
    check_finite(f"{path}: smpl_poses", poses)
    check_finite(f"{path}: smpl_trans", trans)
    poses = poses.reshape(-1, N_JOINTS, 3)
    check_axis_angle(f"{path}: smpl_poses", poses)
    back = Y_UP_TO_Z_UP.T                                   # z-up -> y-up (the inverse rotation)
    poses[:, 0] = rot.matrix_to_axis_angle(back @ rot.axis_angle_to_matrix(poses[:, 0]))
    root = trans @ back.T
    return Motion(poses, root, fps, meta={"source": path, "format": "edge"})
