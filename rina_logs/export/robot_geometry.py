"""Robot geometry for the 3D view: primitive shapes from the MJCF and link poses over time.

The shapes come from MuJoCo's compiled model (so ``fromto`` capsules and default classes are
already resolved); the poses come from the Pinocchio model of ``rina_logs.robots.model``,
evaluated for every sample at once (numpy/scipy, no per-sample Python loop).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt
import pinocchio as pin
from scipy.spatial.transform import Rotation

from rina_logs._optional import requires_extra
from rina_logs.errors import ModelError, SchemaError
from rina_logs.robots.model import RobotModel
from rina_logs.run import LEGS

with requires_extra("view"):
    import mujoco

FloatArray = npt.NDArray[np.float64]

# MuJoCo geom type enum -> our shape kind; planes, height fields and meshes are not drawn.
_MJ_KINDS: dict[int, str] = {
    int(mujoco.mjtGeom.mjGEOM_SPHERE): "sphere",
    int(mujoco.mjtGeom.mjGEOM_CAPSULE): "capsule",
    int(mujoco.mjtGeom.mjGEOM_ELLIPSOID): "ellipsoid",
    int(mujoco.mjtGeom.mjGEOM_CYLINDER): "cylinder",
    int(mujoco.mjtGeom.mjGEOM_BOX): "box",
}


@dataclass(frozen=True)
class GeomShape:
    """One primitive shape fixed to a body, in MuJoCo's conventions."""

    name: str
    body: str
    kind: str  # sphere | capsule | ellipsoid | cylinder | box
    size: tuple[float, float, float]  # MuJoCo geom_size: radius / half-length / half-sizes
    pos: tuple[float, float, float]  # in the body frame
    quat_wxyz: tuple[float, float, float, float]  # body from geom
    rgba: tuple[float, float, float, float]


@dataclass(frozen=True)
class LinkPoses:
    """World poses of links and feet for every sample."""

    links: list[str]
    pos: FloatArray  # (links, N, 3), world
    quat_xyzw: FloatArray  # (links, N, 4), world from link, scalar last (rerun's order)
    feet: dict[str, FloatArray]  # leg -> (N, 3) world position of the foot frame


def model_geoms(path: str | Path) -> tuple[list[GeomShape], int]:
    """Return the primitive shapes attached to moving bodies, and how many geoms were skipped (meshes etc.)."""
    p = Path(path)
    try:
        mj = mujoco.MjModel.from_xml_path(str(p))
    except ValueError as err:
        raise ModelError(f"MuJoCo could not load the model for its geometry: {err}", path=p) from err
    shapes: list[GeomShape] = []
    skipped = 0
    for g in range(mj.ngeom):
        body_id = int(mj.geom_bodyid[g])
        if body_id == 0:  # world body: floor and scenery, not the robot
            continue
        kind = _MJ_KINDS.get(int(mj.geom_type[g]))
        if kind is None:
            skipped += 1
            continue
        size = mj.geom_size[g]
        pos = mj.geom_pos[g]
        quat = mj.geom_quat[g]
        rgba = mj.geom_rgba[g]
        shapes.append(
            GeomShape(
                name=mujoco.mj_id2name(mj, mujoco.mjtObj.mjOBJ_GEOM, g) or f"geom{g}",
                body=mujoco.mj_id2name(mj, mujoco.mjtObj.mjOBJ_BODY, body_id) or f"body{body_id}",
                kind=kind,
                size=(float(size[0]), float(size[1]), float(size[2])),
                pos=(float(pos[0]), float(pos[1]), float(pos[2])),
                quat_wxyz=(float(quat[0]), float(quat[1]), float(quat[2]), float(quat[3])),
                rgba=(float(rgba[0]), float(rgba[1]), float(rgba[2]), float(rgba[3])),
            )
        )
    return shapes, skipped


def quat_mul(a: FloatArray, b: FloatArray) -> FloatArray:
    """Return the Hamilton products a * b of (…, 4) quaternions (w, x, y, z), broadcast over rows."""
    aw, ax, ay, az = np.moveaxis(np.asarray(a, dtype=np.float64), -1, 0)
    bw, bx, by, bz = np.moveaxis(np.asarray(b, dtype=np.float64), -1, 0)
    return np.stack(
        (
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ),
        axis=-1,
    )


def quat_apply(quat: FloatArray, vec: FloatArray) -> FloatArray:
    """Return the vectors rotated by unit quaternions (w, x, y, z), broadcast over rows."""
    quat = np.asarray(quat, dtype=np.float64)
    w = quat[..., :1]
    u = quat[..., 1:]
    t = 2.0 * np.cross(u, vec)
    return np.asarray(vec + w * t + np.cross(u, t), dtype=np.float64)


def _matrix_quat(matrix: FloatArray) -> FloatArray:
    x, y, z, w = Rotation.from_matrix(matrix).as_quat()
    return np.array([w, x, y, z])


def _base_quats(quat_wxyz: FloatArray) -> FloatArray:
    quat = np.asarray(quat_wxyz, dtype=np.float64)
    norms = np.linalg.norm(quat, axis=1)
    bad = np.flatnonzero(~np.isfinite(norms) | (norms < 1e-9))
    if bad.size:
        i = int(bad[0])
        raise SchemaError(f"base orientation: quaternion at row {i} is {quat[i].tolist()}, not a rotation")
    return np.asarray(quat / norms[:, None], dtype=np.float64)


def _joint_axis(model: pin.Model, joint_id: int) -> tuple[FloatArray, FloatArray]:
    """Return the (linear, angular) parts of a 1-DoF joint's constant motion subspace."""
    jm = model.joints[joint_id]
    if jm.nq != 1 or jm.nv != 1:
        raise ModelError(
            f"joint {model.names[joint_id]!r} ({jm.shortname()}) has nq={jm.nq}; the 3D view supports 1-DoF joints only"
        )
    jd = jm.createData()
    jm.calc(jd, pin.neutral(model))
    s = np.asarray(jd.S, dtype=np.float64).reshape(6)
    return s[:3], s[3:]


def base_body(robot: RobotModel) -> str | None:
    """Return the name of the body the free-flyer joint carries (the base link), None if there is none."""
    frames = robot.model.frames
    return next((f.name for f in frames if f.parentJoint == 1 and f.type == pin.FrameType.BODY), None)


def link_poses(
    robot: RobotModel, base_pos: FloatArray, base_quat_wxyz: FloatArray, q: FloatArray, links: list[str]
) -> LinkPoses:
    """Return world poses of the named body frames and of the feet, for all N samples at once.

    ``base_pos`` (N, 3) and ``base_quat_wxyz`` (N, 4) are the free-flyer pose (world from base);
    ``q`` (N, joints) is in the robot's joint order. Forward kinematics is the Pinocchio model's
    own joint tree: oMi = oMparent * jointPlacement * exp(S q), composed as numpy quaternions.
    """
    model = robot.model
    n = len(q)
    if model.joints[1].shortname() != "JointModelFreeFlyer":
        raise ModelError(f"robot model's first joint is {model.joints[1].shortname()}, not a free flyer")
    q_full = np.tile(pin.neutral(model), (n, 1))
    q_full[:, robot.q_index] = q
    root = model.jointPlacements[1]
    rot: list[FloatArray | None] = [None] * model.njoints  # world from joint, (N, 4) wxyz
    pos: list[FloatArray | None] = [None] * model.njoints  # (N, 3)
    root_quat = _matrix_quat(root.rotation)
    rot[1] = quat_mul(root_quat, _base_quats(base_quat_wxyz))
    pos[1] = root.translation + quat_apply(root_quat, np.asarray(base_pos, dtype=np.float64))
    for i in range(2, model.njoints):
        parent = int(model.parents[i])
        r_parent, p_parent = rot[parent], pos[parent]
        if r_parent is None or p_parent is None:  # Pinocchio orders joints parent-first
            raise ModelError(f"joint {model.names[i]!r} comes before its parent in the model")
        lin, ang = _joint_axis(model, i)
        qi = q_full[:, model.joints[i].idx_q][:, None]
        placement = model.jointPlacements[i]
        r_fixed = quat_mul(r_parent, _matrix_quat(placement.rotation))
        p_joint = p_parent + quat_apply(r_parent, placement.translation)
        if np.linalg.norm(lin) < 1e-12:  # revolute through the joint origin: exp(S q) is a pure rotation
            norm = float(np.linalg.norm(ang))
            half = 0.5 * norm * qi
            rot[i] = quat_mul(r_fixed, np.hstack((np.cos(half), np.sin(half) * (ang / norm))))
            pos[i] = p_joint
        elif np.linalg.norm(ang) < 1e-12:  # prismatic: a pure translation
            rot[i] = r_fixed
            pos[i] = p_joint + quat_apply(r_fixed, qi * lin)
        else:
            raise ModelError(f"joint {model.names[i]!r} is helical; the 3D view supports revolute and prismatic joints")

    def frame_pose(name: str) -> tuple[FloatArray, FloatArray]:
        if not model.existFrame(name):
            raise ModelError(f"robot model has no frame {name!r} for the 3D view")
        frame = model.frames[model.getFrameId(name)]
        r_joint, p_joint = rot[frame.parentJoint], pos[frame.parentJoint]
        if r_joint is None or p_joint is None:  # a frame on the universe: fixed in the world
            r_joint, p_joint = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)), np.zeros((n, 3))
        placement = frame.placement
        return p_joint + quat_apply(r_joint, placement.translation), quat_mul(r_joint, _matrix_quat(placement.rotation))

    link_pos = np.zeros((len(links), n, 3))
    link_quat = np.zeros((len(links), n, 4))
    for k, name in enumerate(links):
        p, r = frame_pose(name)
        link_pos[k], link_quat[k] = p, r[:, [1, 2, 3, 0]]
    feet = {leg: frame_pose(model.frames[fid].name)[0] for leg, fid in robot.foot_frames.items() if leg in LEGS}
    return LinkPoses(links=list(links), pos=link_pos, quat_xyzw=link_quat, feet=feet)
