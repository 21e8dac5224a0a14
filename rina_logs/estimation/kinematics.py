"""Leg kinematics batched over time: foot positions and foot Jacobians in the base frame.

Pinocchio's per-sample calls cost microseconds each; the legs of a quadruped are short serial
chains of revolute joints, so forward kinematics is evaluated here for all samples at once with
numpy, from the joint placements and axes of the Pinocchio model (checked against Pinocchio in
tests/estimation/test_kinematics.py). Models whose leg chains hold other joint types fall back
to a per-sample Pinocchio loop.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from rina_logs.errors import ModelError
from rina_logs.robots.model import RobotModel
from rina_logs.run import LEGS

FloatArray = npt.NDArray[np.float64]

_AXES = {"JointModelRX": (1.0, 0.0, 0.0), "JointModelRY": (0.0, 1.0, 0.0), "JointModelRZ": (0.0, 0.0, 1.0)}


@dataclass(frozen=True)
class LegKinematics:
    """Foot positions and foot Jacobians in the base frame, base at the origin (N samples).

    ``leg_jac[n, leg]`` is the (3, 3) Jacobian of that foot's position with respect to the leg's
    own joints, whose velocity columns in Pinocchio's v are ``leg_cols[leg]``; the base columns
    are ``[I, -[p]x]`` (base twist in the base frame), so the full (3, nv) Jacobian is implicit.
    """

    foot_pos: FloatArray  # (N, 4, 3)
    leg_jac: FloatArray  # (N, 4, 3, 3)
    leg_cols: npt.NDArray[np.int64]  # (4, 3)
    nv: int
    leg_axes: FloatArray  # (N, 4, 3, 3): column k is the axis of the leg's joint k (angular Jacobian)

    def shifted(self, offset: FloatArray) -> LegKinematics:
        """Return the kinematics of the points ``foot + offset`` (offset (N, 4, 3), base frame) fixed to the feet.

        Used for the contact point of a round foot: the bottom of the sphere, ``−r Rᵀ e_z`` from its centre.
        """
        jac = self.leg_jac + np.cross(np.swapaxes(self.leg_axes, -1, -2), offset[:, :, None, :]).swapaxes(-1, -2)
        return LegKinematics(foot_pos=self.foot_pos + offset, leg_jac=jac, leg_cols=self.leg_cols, nv=self.nv,
                             leg_axes=self.leg_axes)  # fmt: skip

    def full_jacobian(self) -> FloatArray:
        """Return the full linear foot Jacobians (N, 4, 3, nv), base frame."""
        n = self.foot_pos.shape[0]
        jac = np.zeros((n, 4, 3, self.nv))
        jac[..., :3] = np.eye(3)
        jac[..., 3:6] = -_skew(self.foot_pos)
        for li in range(4):
            jac[:, li][..., self.leg_cols[li]] = self.leg_jac[:, li]
        return jac


def _joint_axis(jmodel: pin.JointModel) -> FloatArray | None:
    name = jmodel.shortname()
    if name in _AXES:
        return np.asarray(_AXES[name], dtype=np.float64)
    if name == "JointModelRevoluteUnaligned":
        axis = np.asarray(jmodel.extract().axis, dtype=np.float64)
        return axis / np.linalg.norm(axis)
    return None


def _chain(robot: RobotModel, leg: str) -> list[int] | None:
    """Return the joint ids from the base to the foot frame's parent joint, or None if not all revolute."""
    model = robot.model
    jid = int(model.frames[robot.foot_frames[leg]].parentJoint)
    chain: list[int] = []
    while jid > 1:
        if _joint_axis(model.joints[jid]) is None:
            return None
        chain.append(jid)
        jid = int(model.parents[jid])
    return chain[::-1] if jid == 1 else None


def _rotations(axis: FloatArray, angle: FloatArray) -> FloatArray:
    """Return rotation matrices (N, 3, 3) about a fixed unit axis (Rodrigues; direct for x, y, z)."""
    c, s_ = np.cos(angle), np.sin(angle)
    for i in range(3):
        if axis[i] == 1.0:
            j, k_ = (i + 1) % 3, (i + 2) % 3
            out = np.zeros((angle.shape[0], 3, 3))
            out[:, i, i] = 1.0
            out[:, j, j], out[:, k_, k_] = c, c
            out[:, j, k_], out[:, k_, j] = -s_, s_
            return out
    k = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    s = np.sin(angle)[:, None, None]
    c1 = (1.0 - np.cos(angle))[:, None, None]
    return np.asarray(np.eye(3) + s * k + c1 * (k @ k), dtype=np.float64)


def _times(rot: FloatArray, fixed: npt.ArrayLike) -> FloatArray:
    """Return ``rot @ fixed`` for a stack of rotations (N, 3, 3) and one vector (3,) or matrix (3, 3), by BLAS.

    (numpy's stacked matmul loops over the N tiny products; one (3N, 3) product is several times faster.)
    """
    m = np.asarray(fixed, dtype=np.float64)
    n = rot.shape[0]
    out = np.ascontiguousarray(rot).reshape(3 * n, 3) @ m
    return np.asarray(out.reshape(n, 3, *m.shape[1:]), dtype=np.float64)


def _turn(rot: FloatArray | None, axis: FloatArray, angle: FloatArray) -> FloatArray:
    """Return ``rot @ R(axis, angle)`` (N, 3, 3); ``rot`` None is the identity.

    About a coordinate axis only two columns of ``rot`` mix (no stacked 3×3 product).
    """
    if rot is None:
        return _rotations(axis, angle)
    for i in range(3):
        if axis[i] == 1.0:
            j, k = (i + 1) % 3, (i + 2) % 3
            c, s = np.cos(angle)[:, None], np.sin(angle)[:, None]
            out = np.empty_like(rot)
            out[:, :, i] = rot[:, :, i]
            out[:, :, j] = c * rot[:, :, j] + s * rot[:, :, k]
            out[:, :, k] = c * rot[:, :, k] - s * rot[:, :, j]
            return out
    return np.asarray(rot @ _rotations(axis, angle), dtype=np.float64)


def leg_kinematics(robot: RobotModel, q: FloatArray) -> LegKinematics:
    """Return foot positions and foot Jacobians for joint angles ``q`` (N, 12, our order), base frame."""
    q = np.asarray(q, dtype=np.float64)
    chains = {leg: _chain(robot, leg) for leg in LEGS}
    if any(c is None or len(c) != 3 for c in chains.values()):
        return _leg_kinematics_pinocchio(robot, q)
    model = robot.model
    n = q.shape[0]
    pos = np.zeros((n, 4, 3))
    jac = np.zeros((n, 4, 3, 3))
    axes = np.zeros((n, 4, 3, 3))
    cols = np.zeros((4, 3), dtype=np.int64)
    column_of_q = {int(robot.q_index[i]): i for i in range(len(robot.joint_names))}
    for li, leg in enumerate(LEGS):
        rot: FloatArray | None = None  # None: identity, which saves the first products
        trans = np.zeros((n, 3))
        origins: list[tuple[FloatArray, FloatArray]] = []
        for k, jid in enumerate(chains[leg] or []):
            place = model.jointPlacements[jid]
            p_rot = np.asarray(place.rotation)
            trans = trans + (np.asarray(place.translation) if rot is None else _times(rot, place.translation))
            if not np.allclose(p_rot, np.eye(3)):
                rot = np.broadcast_to(p_rot, (n, 3, 3)) if rot is None else _times(rot, p_rot)
            axis = _joint_axis(model.joints[jid])
            assert axis is not None  # checked by _chain
            origins.append((trans, np.broadcast_to(axis, (n, 3)) if rot is None else _times(rot, axis)))
            cols[li, k] = int(model.joints[jid].idx_v)
            rot = _turn(rot, axis, q[:, column_of_q[int(model.joints[jid].idx_q)]])
        offset = np.asarray(model.frames[robot.foot_frames[leg]].placement.translation)
        foot = trans + (offset if rot is None else _times(rot, offset))
        pos[:, li] = foot
        for k, (origin, axis_b) in enumerate(origins):
            jac[:, li, :, k] = np.cross(axis_b, foot - origin)
            axes[:, li, :, k] = axis_b
    return LegKinematics(foot_pos=pos, leg_jac=jac, leg_cols=cols, nv=int(model.nv), leg_axes=axes)


def _skew(vec: FloatArray) -> FloatArray:
    """Return the (N, 3, 3) cross-product matrices of vectors (N, 3)."""
    out = np.zeros((*vec.shape[:-1], 3, 3))
    out[..., 0, 1], out[..., 0, 2] = -vec[..., 2], vec[..., 1]
    out[..., 1, 0], out[..., 1, 2] = vec[..., 2], -vec[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -vec[..., 1], vec[..., 0]
    return out


def _leg_kinematics_pinocchio(robot: RobotModel, q: FloatArray) -> LegKinematics:
    """Return the same as :func:`leg_kinematics` with a per-sample Pinocchio loop (any joint type)."""
    model, data = robot.model, robot.new_data()
    n = q.shape[0]
    pos = np.zeros((n, 4, 3))
    full = np.zeros((n, 4, 3, model.nv))
    ang = np.zeros((n, 4, 3, model.nv))
    q_pin = pin.neutral(model)
    q_pin[:7] = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0)
    frames = [robot.foot_frames[leg] for leg in LEGS]
    for i in range(n):
        q_pin[robot.q_index] = q[i]
        pin.computeJointJacobians(model, data, q_pin)
        pin.updateFramePlacements(model, data)
        for li, fid in enumerate(frames):
            pos[i, li] = data.oMf[fid].translation
            frame_jac = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
            full[i, li], ang[i, li] = frame_jac[:3], frame_jac[3:]
    cols = np.zeros((4, 3), dtype=np.int64)
    for li in range(4):
        used = [c for c in range(6, model.nv) if np.any(full[:, li, :, c] != 0.0)]
        if len(used) != 3:
            raise ModelError(f"leg {LEGS[li]} moves its foot with {len(used)} joints; rina-logs needs 3 per leg")
        cols[li] = used
    jac = np.stack([full[:, li][..., cols[li]] for li in range(4)], axis=1)
    axes = np.stack([ang[:, li][..., cols[li]] for li in range(4)], axis=1)
    return LegKinematics(foot_pos=pos, leg_jac=jac, leg_cols=cols, nv=int(model.nv), leg_axes=axes)
