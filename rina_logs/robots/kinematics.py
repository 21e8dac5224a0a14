"""Leg kinematics batched over time: foot positions and foot Jacobians in the base frame.

Pinocchio's per-sample calls cost microseconds each from Python; the legs of a quadruped are
short serial chains of revolute joints, so forward kinematics is evaluated here by one compiled
loop over all samples (:func:`_chain_kinematics`, a fraction of a microsecond per sample), from
the joint placements and axes of the Pinocchio model (checked against Pinocchio in
tests/estimation/test_units.py). Models whose leg chains hold other joint types fall back to a
per-sample Pinocchio loop.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from rina_logs.errors import ModelError
from rina_logs.jit import kernel
from rina_logs.robots.model import RobotModel
from rina_logs.run import LEGS

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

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
        off = np.ascontiguousarray(np.broadcast_to(offset, self.foot_pos.shape), dtype=np.float64)
        pos, jac = np.empty_like(self.foot_pos), np.empty_like(self.leg_jac)
        _shift(np.ascontiguousarray(self.foot_pos), np.ascontiguousarray(self.leg_jac),
               np.ascontiguousarray(self.leg_axes), off, pos, jac)  # fmt: skip
        return LegKinematics(foot_pos=pos, leg_jac=jac, leg_cols=self.leg_cols, nv=self.nv, leg_axes=self.leg_axes)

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


@kernel
def _copy3(src: FloatArray, dst: FloatArray) -> None:  # pragma: no cover - compiled
    """Copy a 3×3 matrix."""
    for i in range(3):
        for j in range(3):
            dst[i, j] = src[i, j]


@kernel
def _chain_kinematics(
    cos_q: FloatArray,
    sin_q: FloatArray,
    q_cols: IntArray,
    place_rot: FloatArray,
    place_trans: FloatArray,
    axes: FloatArray,
    axis_kind: IntArray,
    foot_offset: FloatArray,
    point_offset: FloatArray,
    pos: FloatArray,
    jac: FloatArray,
    axes_base: FloatArray,
) -> None:  # pragma: no cover - compiled
    """Write foot positions (N, L, 3), leg Jacobians and joint axes (N, L, 3, J), base frame, for serial chains.

    Leg l, joint j: placement ``place_rot[l, j]`` (3, 3), ``place_trans[l, j]`` (3,) in its parent, unit axis
    ``axes[l, j]`` (joint frame), angle θ with ``cos θ, sin θ = cos_q, sin_q[:, q_cols[l, j]]`` (numpy's vectorised
    trigonometry is faster than a scalar call per joint); the foot sits at ``foot_offset[l]`` in the last frame.
    ``axis_kind[l, j]``: bit 2 set when the placement rotation is the identity (skipped), low bits 0/1/2 for an
    axis along x/y/z (only two columns of the rotation mix), 3 for any other axis (Rodrigues). ``point_offset``
    (N, L, 3; or no rows) moves each point, base frame, off the foot origin (as :meth:`LegKinematics.shifted`).
    """
    n, legs, joints = cos_q.shape[0], q_cols.shape[0], q_cols.shape[1]
    rot = np.empty((3, 3))
    tmp = np.empty((3, 3))
    turn = np.empty((3, 3))
    trans = np.empty(3)
    origins = np.empty((joints, 3))
    for t in range(n):
        for leg in range(legs):
            for i in range(3):
                trans[i] = 0.0
                for col in range(3):
                    rot[i, col] = 1.0 if i == col else 0.0
            for j in range(joints):
                for i in range(3):
                    trans[i] += (
                        rot[i, 0] * place_trans[leg, j, 0]
                        + rot[i, 1] * place_trans[leg, j, 1]
                        + rot[i, 2] * place_trans[leg, j, 2]
                    )
                    origins[j, i] = trans[i]
                kind = axis_kind[leg, j]
                if kind < 4:  # rot ← rot · placement rotation
                    for i in range(3):
                        for col in range(3):
                            tmp[i, col] = (
                                rot[i, 0] * place_rot[leg, j, 0, col]
                                + rot[i, 1] * place_rot[leg, j, 1, col]
                                + rot[i, 2] * place_rot[leg, j, 2, col]
                            )
                    _copy3(tmp, rot)
                kind &= 3
                c, s = cos_q[t, q_cols[leg, j]], sin_q[t, q_cols[leg, j]]
                if kind < 3:  # about a coordinate axis a: columns b, e of rot turn, column a stays
                    b, e = (kind + 1) % 3, (kind + 2) % 3
                    for i in range(3):
                        axes_base[t, leg, i, j] = rot[i, kind]
                        rb, re = rot[i, b], rot[i, e]
                        rot[i, b] = c * rb + s * re
                        rot[i, e] = c * re - s * rb
                else:  # Rodrigues: R(a, θ) = c I + s [a]× + (1 − c) a aᵀ
                    ax, ay, az = axes[leg, j, 0], axes[leg, j, 1], axes[leg, j, 2]
                    v = 1.0 - c
                    turn[0, 0], turn[0, 1], turn[0, 2] = c + v * ax * ax, v * ax * ay - s * az, v * ax * az + s * ay
                    turn[1, 0], turn[1, 1], turn[1, 2] = v * ay * ax + s * az, c + v * ay * ay, v * ay * az - s * ax
                    turn[2, 0], turn[2, 1], turn[2, 2] = v * az * ax - s * ay, v * az * ay + s * ax, c + v * az * az
                    for i in range(3):
                        axes_base[t, leg, i, j] = rot[i, 0] * ax + rot[i, 1] * ay + rot[i, 2] * az
                        for col in range(3):
                            tmp[i, col] = rot[i, 0] * turn[0, col] + rot[i, 1] * turn[1, col] + rot[i, 2] * turn[2, col]
                    _copy3(tmp, rot)
            for i in range(3):
                pos[t, leg, i] = (
                    trans[i]
                    + rot[i, 0] * foot_offset[leg, 0]
                    + rot[i, 1] * foot_offset[leg, 1]
                    + rot[i, 2] * foot_offset[leg, 2]
                )
                if point_offset.shape[0] > 0:
                    pos[t, leg, i] += point_offset[t, leg, i]
            for j in range(joints):
                dx = pos[t, leg, 0] - origins[j, 0]
                dy = pos[t, leg, 1] - origins[j, 1]
                dz = pos[t, leg, 2] - origins[j, 2]
                wx, wy, wz = axes_base[t, leg, 0, j], axes_base[t, leg, 1, j], axes_base[t, leg, 2, j]
                jac[t, leg, 0, j] = wy * dz - wz * dy
                jac[t, leg, 1, j] = wz * dx - wx * dz
                jac[t, leg, 2, j] = wx * dy - wy * dx


@kernel
def _shift(pos: FloatArray, jac: FloatArray, axes: FloatArray, offset: FloatArray,
           pos_out: FloatArray, jac_out: FloatArray) -> None:  # pragma: no cover - compiled  # fmt: skip
    """Write the positions ``pos + offset`` and Jacobians ``jac + axis × offset`` of points fixed to the feet."""
    n, legs, joints = jac.shape[0], jac.shape[1], jac.shape[3]
    for t in range(n):
        for leg in range(legs):
            ox, oy, oz = offset[t, leg, 0], offset[t, leg, 1], offset[t, leg, 2]
            pos_out[t, leg, 0] = pos[t, leg, 0] + ox
            pos_out[t, leg, 1] = pos[t, leg, 1] + oy
            pos_out[t, leg, 2] = pos[t, leg, 2] + oz
            for j in range(joints):
                wx, wy, wz = axes[t, leg, 0, j], axes[t, leg, 1, j], axes[t, leg, 2, j]
                jac_out[t, leg, 0, j] = jac[t, leg, 0, j] + wy * oz - wz * oy
                jac_out[t, leg, 1, j] = jac[t, leg, 1, j] + wz * ox - wx * oz
                jac_out[t, leg, 2, j] = jac[t, leg, 2, j] + wx * oy - wy * ox


@kernel
def _foot_motion(rot: FloatArray, foot_pos: FloatArray, leg_jac: FloatArray, dq_leg: FloatArray, gyro: FloatArray,
                 rel: FloatArray, vel: FloatArray) -> None:  # pragma: no cover - compiled  # fmt: skip
    """Write ``R p`` and ``−R (ω × p + J q̇)`` per foot (N, L, 3) (see :func:`foot_measurements`)."""
    u = np.empty(3)
    for t in range(foot_pos.shape[0]):
        wx, wy, wz = gyro[t, 0], gyro[t, 1], gyro[t, 2]
        for leg in range(foot_pos.shape[1]):
            px, py, pz = foot_pos[t, leg, 0], foot_pos[t, leg, 1], foot_pos[t, leg, 2]
            u[0], u[1], u[2] = wy * pz - wz * py, wz * px - wx * pz, wx * py - wy * px
            for i in range(3):
                for k in range(leg_jac.shape[3]):
                    u[i] += leg_jac[t, leg, i, k] * dq_leg[t, leg, k]
            for i in range(3):
                rel[t, leg, i] = rot[t, i, 0] * px + rot[t, i, 1] * py + rot[t, i, 2] * pz
                vel[t, leg, i] = -(rot[t, i, 0] * u[0] + rot[t, i, 1] * u[1] + rot[t, i, 2] * u[2])


def foot_measurements(rot: FloatArray, kin: LegKinematics, dq_leg: FloatArray,
                      gyro: FloatArray) -> tuple[FloatArray, FloatArray]:  # fmt: skip
    """Return the feet relative to the base in world axes ``R p`` and the base velocity each planted foot implies,
    ``−R (ω × p + J q̇)`` (N, 4, 3 each); ``dq_leg`` (N, 4, 3) the leg joints' velocities, ``gyro`` (N, 3) base frame."""
    n = kin.foot_pos.shape[0]
    if not len(rot) == len(dq_leg) == len(gyro) == n:  # the compiled loop does not check bounds
        raise ValueError(f"foot_measurements needs N = {n} rows in every input")
    rel, vel = np.empty_like(kin.foot_pos), np.empty_like(kin.foot_pos)
    _foot_motion(np.ascontiguousarray(rot), np.ascontiguousarray(kin.foot_pos), np.ascontiguousarray(kin.leg_jac),
                 np.ascontiguousarray(dq_leg, dtype=np.float64), np.ascontiguousarray(gyro, dtype=np.float64),
                 rel, vel)  # fmt: skip
    return rel, vel


def leg_kinematics(robot: RobotModel, q: FloatArray, offset: FloatArray | None = None) -> LegKinematics:
    """Return foot positions and foot Jacobians for joint angles ``q`` (N, 12, our order), base frame.

    ``offset`` (N, 4, 3, base frame): kinematics of the points ``foot + offset`` fixed to the feet instead,
    the same as ``leg_kinematics(robot, q).shifted(offset)`` in one pass.
    """
    q = np.ascontiguousarray(q, dtype=np.float64)
    chains = {leg: _chain(robot, leg) for leg in LEGS}
    if any(c is None or len(c) != 3 for c in chains.values()):
        kin = _leg_kinematics_pinocchio(robot, q)
        return kin if offset is None else kin.shifted(offset)
    model = robot.model
    n = q.shape[0]
    cols = np.zeros((4, 3), dtype=np.int64)
    q_cols = np.zeros((4, 3), dtype=np.int64)
    place_rot, place_trans = np.zeros((4, 3, 3, 3)), np.zeros((4, 3, 3))
    axes, offsets = np.zeros((4, 3, 3)), np.zeros((4, 3))
    axis_kind = np.zeros((4, 3), dtype=np.int64)
    column_of_q = {int(robot.q_index[i]): i for i in range(len(robot.joint_names))}
    for li, leg in enumerate(LEGS):
        for k, jid in enumerate(chains[leg] or []):
            place = model.jointPlacements[jid]
            place_rot[li, k], place_trans[li, k] = place.rotation, place.translation
            axis = _joint_axis(model.joints[jid])
            assert axis is not None  # checked by _chain
            axes[li, k] = axis
            coordinate = [i for i in range(3) if axis[i] == 1.0]
            identity = np.array_equal(place.rotation, np.eye(3))
            axis_kind[li, k] = (coordinate[0] if coordinate else 3) + (4 if identity else 0)
            cols[li, k] = int(model.joints[jid].idx_v)
            q_cols[li, k] = column_of_q[int(model.joints[jid].idx_q)]
        offsets[li] = model.frames[robot.foot_frames[leg]].placement.translation
    pos, jac, axes_base = np.empty((n, 4, 3)), np.empty((n, 4, 3, 3)), np.empty((n, 4, 3, 3))
    point = np.empty((0, 4, 3)) if offset is None else np.ascontiguousarray(np.broadcast_to(offset, (n, 4, 3)),
                                                                            dtype=np.float64)  # fmt: skip
    _chain_kinematics(np.cos(q), np.sin(q), q_cols, place_rot, place_trans, axes, axis_kind, offsets, point, pos, jac,
                      axes_base)  # fmt: skip
    return LegKinematics(foot_pos=pos, leg_jac=jac, leg_cols=cols, nv=int(model.nv), leg_axes=axes_base)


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
