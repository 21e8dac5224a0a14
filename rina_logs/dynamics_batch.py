"""Inverse dynamics over a whole Run: a_act, stance forces f̂, y = a_act − a_ex and r, batched over time.

The same definitions as :mod:`rina_logs.dynamics` (and tested equal to it), computed without a
per-sample Python loop:

- RNEA for all samples at once with Pinocchio's ``rneaInParallel`` (one thread), on the model with
  gravity switched off, the base placed at the origin with identity orientation, and gravity added
  to the base acceleration as ``Rᵀ (0, 0, 9.81)``. The free-flyer equations are written in the base
  frame, so this gives exactly ``M v̇ + h`` of the real pose (the same trick Featherstone's RNEA
  uses for gravity).
- Foot Jacobians from :mod:`rina_logs.estimation.kinematics` (base frame); the base columns of a
  foot's Jacobian are ``[I, −[p]×]``.
- Least squares by damped normal equations on stacks (``np.linalg.solve``): swing feet have zero
  rows, the tiny damping ``λ`` makes those (and exactly rank-deficient directions) contribute nothing.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from rina_logs.dynamics import DAMPING
from rina_logs.estimation.kinematics import LegKinematics, _skew, leg_kinematics
from rina_logs.robots.model import RobotModel

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class DynamicsResult:
    """Per-sample dynamics (N rows): torques in our joint order, forces in world axes, wrench in the base frame."""

    tau_id: FloatArray  # (N, nv) M v̇ + h (Pinocchio's v order)
    a_act: FloatArray  # (N, 12)
    fhat_world: FloatArray  # (N, 4, 3) stance-force estimates, zero in swing
    rfree: FloatArray | None  # (N, nv) r = P (M v̇ + h − Sᵀ τ_cmd), Pinocchio's v order
    res: FloatArray | None  # (N, 12) y = a_act − τ_cmd

    def rfree_joints(self, robot: RobotModel) -> FloatArray | None:
        """Return the joint rows of r (N, 12) in our joint order."""
        return None if self.rfree is None else self.rfree[:, robot.v_index]

    def rfree_base(self) -> FloatArray | None:
        """Return the base rows of r (N, 6): force then moment, base frame, about the base origin."""
        return None if self.rfree is None else self.rfree[:, :6]


def pinocchio_accelerations(
    rot: FloatArray, linvel_world: FloatArray, angvel_body: FloatArray, linacc_world: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Return the free flyer's base-frame linear velocity and v̇ linear part (N, 3) from world-frame motion.

    Pinocchio's v̇ is the derivative of the base-frame twist: ``d/dt (Rᵀ ṗ) = Rᵀ p̈ − ω × Rᵀ ṗ``.
    """
    rt = np.swapaxes(rot, -1, -2)
    v_body = np.einsum("nij,nj->ni", rt, linvel_world)
    vdot = np.einsum("nij,nj->ni", rt, linacc_world) - np.cross(angvel_body, v_body)
    return v_body, vdot


class BatchDynamics:
    """Batched inverse dynamics for one robot model (keeps the gravity-free model pool)."""

    def __init__(self, robot: RobotModel) -> None:
        self.robot = robot
        model = robot.model.copy()
        self._gravity = np.array(robot.model.gravity.linear, dtype=np.float64)
        model.gravity.linear = np.zeros(3)
        self._pool = pin.ModelPool(model, 1)
        self._q_ref = pin.neutral(robot.model)
        self._q_ref[:7] = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0)

    def inverse_dynamics(
        self, rot: FloatArray, q: FloatArray, v_base: FloatArray, dq: FloatArray,
        vdot_base: FloatArray, ddq: FloatArray,
    ) -> FloatArray:  # fmt: skip
        """Return ``M v̇ + h`` (N, nv) for base twist/acceleration (N, 6, base frame, Pinocchio's v̇) and joints."""
        robot = self.robot
        n = q.shape[0]
        nq, nv = robot.model.nq, robot.model.nv
        qs = np.empty((nq, n), order="F")
        qs[:] = self._q_ref[:, None]
        qs[robot.q_index] = q.T
        vs = np.zeros((nv, n), order="F")
        acc = np.zeros((nv, n), order="F")
        vs[:6] = v_base.T
        vs[robot.v_index] = dq.T
        acc[:6] = vdot_base.T
        acc[:3] -= np.einsum("nji,j->in", rot, self._gravity)  # + Rᵀ (0, 0, 9.81): gravity as base acceleration
        acc[robot.v_index] = ddq.T
        tau = np.zeros((nv, n), order="F")
        pin.rneaInParallel(1, self._pool, qs, vs, acc, tau)
        return np.ascontiguousarray(tau.T)

    def gravity_torques(self, rot: FloatArray, q: FloatArray) -> FloatArray:
        """Return the joint rows (N, 12) of the generalized gravity at rest, our joint order."""
        n = q.shape[0]
        zeros = np.zeros((n, 6))
        tau = self.inverse_dynamics(rot, q, zeros, np.zeros_like(q), zeros, np.zeros_like(q))
        return tau[:, self.robot.v_index]

    def imu_inverse_dynamics(
        self, rot: FloatArray, q: FloatArray, dq: FloatArray, ddq: FloatArray, gyro: FloatArray,
        specific_force: FloatArray, angacc: FloatArray,
    ) -> FloatArray:  # fmt: skip
        """Return the joint rows (N, 12, our order) of ``M v̇ + h`` from IMU-only base motion.

        Needs no base linear velocity: the bodies' accelerations, hence the joint torques, depend
        on the base's linear acceleration, angular velocity and angular acceleration only (a
        constant base velocity changes nothing). With the base linear velocity set to 0,
        Pinocchio's base acceleration minus gravity is the accelerometer's specific force
        ``Rᵀ (p̈ − g)`` (IMU at the base origin, as in go1.xml). ``specific_force`` and ``gyro``
        are base frame, ``angacc`` the gyro's derivative.
        """
        n = q.shape[0]
        lin = specific_force + np.einsum("nji,j->ni", rot, self._gravity)  # + Rᵀ g: inverse_dynamics takes it off
        v_base = np.hstack([np.zeros((n, 3)), gyro])
        tau = self.inverse_dynamics(rot, q, v_base, dq, np.hstack([lin, angacc]), ddq)
        return tau[:, self.robot.v_index]

    def solve(
        self, tau_id: FloatArray, kin: LegKinematics, contact: npt.NDArray[np.bool_], rot: FloatArray,
        tau_cmd: FloatArray | None, prior: FloatArray | None = None,
    ) -> DynamicsResult:  # fmt: skip
        """Return a_act, f̂ and (with ``tau_cmd``) r and y from ``M v̇ + h`` and the stance set.

        ``prior``: sensed stance forces (N, 4, 3, base frame), or None. The 6 base rows fix only 6
        of the 3·n_stance force components; f̂ is the force nearest the prior (least squares,
        damped) that satisfies them: ``f̂ = f₀ + A⁺ (τ_b − A f₀)``, minimum norm for ``f₀ = 0``.
        """
        robot = self.robot
        n = tau_id.shape[0]
        # base rows: τ_b = Σ_i [f_i ; p_i × f_i] =: A f, A = Bᵀ (N, 6, 12), swing columns zero
        mask = np.repeat(contact.astype(np.float64), 3, axis=1)[:, :, None]
        base = base_blocks(kin.foot_pos) * mask
        amat = np.swapaxes(base, -1, -2)
        gram = amat @ np.swapaxes(amat, -1, -2) + DAMPING * np.eye(6)
        rhs = tau_id[:, :6, None]
        f0 = None if prior is None else prior.reshape(n, 12, 1) * mask
        if f0 is not None:
            rhs = rhs - amat @ f0
        lam = np.linalg.solve(gram, rhs)
        forces_col = np.swapaxes(amat, -1, -2) @ lam
        if f0 is not None:
            forces_col += f0
        forces = forces_col[..., 0].reshape(n, 4, 3)  # base frame
        a_full = tau_id.copy()
        a_full[:, :6] -= (amat @ forces.reshape(n, 12, 1))[..., 0]
        for li in range(4):
            cols = kin.leg_cols[li]
            a_full[:, cols] -= np.einsum("nji,nj->ni", kin.leg_jac[:, li], forces[:, li])
        a_act = a_full[:, robot.v_index]
        fhat_world = np.einsum("nij,nlj->nli", rot, forces)
        if tau_cmd is None:
            return DynamicsResult(tau_id=tau_id, a_act=a_act, fhat_world=fhat_world, rfree=None, res=None)
        excess = tau_id.copy()
        excess[:, robot.v_index] -= tau_cmd
        rfree = excess - stance_projection(kin, contact, excess, base=base)
        return DynamicsResult(tau_id=tau_id, a_act=a_act, fhat_world=fhat_world, rfree=rfree, res=a_act - tau_cmd)


def solve_in_chunks(
    dyn: BatchDynamics, tau_id: FloatArray, kin: LegKinematics, contact: npt.NDArray[np.bool_], rot: FloatArray,
    tau_cmd: FloatArray | None, chunk: int = 2048, prior: FloatArray | None = None,
) -> DynamicsResult:  # fmt: skip
    """Return :meth:`BatchDynamics.solve` over blocks of ``chunk`` samples (the stacks then stay in cache: ~30 %
    faster on 60 s logs, benchmarks/estimate_speed.py)."""
    parts = []
    for a in range(0, tau_id.shape[0], chunk):
        b = a + chunk
        sub = LegKinematics(foot_pos=kin.foot_pos[a:b], leg_jac=kin.leg_jac[a:b], leg_cols=kin.leg_cols, nv=kin.nv,
                            leg_axes=kin.leg_axes[a:b])  # fmt: skip
        parts.append(dyn.solve(tau_id[a:b], sub, contact[a:b], rot[a:b], None if tau_cmd is None else tau_cmd[a:b],
                               None if prior is None else prior[a:b]))  # fmt: skip
    if not parts:
        return dyn.solve(tau_id, kin, contact, rot, tau_cmd, prior)

    def cat(name: str) -> FloatArray | None:
        arrays = [getattr(p, name) for p in parts]
        return None if arrays[0] is None else np.concatenate(arrays)

    a_act, fhat, tau = cat("a_act"), cat("fhat_world"), cat("tau_id")
    assert a_act is not None and fhat is not None and tau is not None
    return DynamicsResult(tau_id=tau, a_act=a_act, fhat_world=fhat, rfree=cat("rfree"), res=cat("res"))


def stance_projection(
    kin: LegKinematics, contact: npt.NDArray[np.bool_], gen_force: FloatArray, *, base: FloatArray | None = None
) -> FloatArray:
    """Return ``J_cᵀ (J_c J_cᵀ)⁻¹ J_c g``: the part of ``g`` (N, nv) or (N, nv, k) stance forces can produce.

    Built from the blocks of ``J_c = [B | L]`` (base columns ``B_i = [I, −[p_i]×]``, leg columns the
    3×3 leg Jacobians) so the (N, 12, nv) Jacobian is never formed; swing feet have zero rows.
    ``base``: the masked :func:`base_blocks`, when the caller has them already.
    """
    g = gen_force if gen_force.ndim == 3 else gen_force[..., None]
    n = g.shape[0]
    mask = np.repeat(contact.astype(np.float64), 3, axis=1)[:, :, None]  # (N, 12, 1)
    base = base_blocks(kin.foot_pos) * mask if base is None else base  # (N, 12, 6)
    leg = kin.leg_jac  # (N, 4, 3, 3)
    # (numpy's stacked matmul is slow on transposed views: transposed products go through einsum)
    gram = base @ np.ascontiguousarray(np.swapaxes(base, -1, -2))
    diag = np.einsum("nlik,nljk->nlij", leg, leg) * mask.reshape(n, 4, 3, 1)
    idx = np.arange(4)
    gram.reshape(n, 4, 3, 4, 3)[:, idx, :, idx, :] += np.moveaxis(diag, 1, 0)
    gram += DAMPING * np.eye(12)
    legs = g[:, kin.leg_cols]  # (N, 4, 3, k)
    rhs = base @ g[:, :6] + (leg @ legs).reshape(n, 12, -1) * mask
    w = np.linalg.solve(gram, rhs) * mask  # (N, 12, k)
    out = np.zeros_like(g)
    out[:, :6] = np.einsum("nki,nkj->nij", base, w)
    out[:, kin.leg_cols] = np.einsum("nlji,nljk->nlik", leg, w.reshape(n, 4, 3, -1))
    return out if gen_force.ndim == 3 else out[..., 0]


def base_blocks(foot_pos: FloatArray) -> FloatArray:
    """Return the base columns of the foot Jacobians (N, 12, 6): ``[I, −[p_i]×]`` stacked over the feet."""
    n = foot_pos.shape[0]
    out = np.zeros((n, 12, 6))
    for li in range(4):
        out[:, 3 * li:3 * li + 3, :3] = np.eye(3)
        out[:, 3 * li:3 * li + 3, 3:] = -_skew(foot_pos[:, li])
    return out


def actual_torques(
    robot: RobotModel, rot: FloatArray, q: FloatArray, dq: FloatArray, ddq: FloatArray,
    linvel_world: FloatArray, angvel_body: FloatArray, linacc_world: FloatArray, angacc_body: FloatArray,
    contact: npt.NDArray[np.bool_], tau_cmd: FloatArray | None = None, kin: LegKinematics | None = None,
) -> DynamicsResult:  # fmt: skip
    """Return a_act, f̂, r and y for N samples of base motion (world linear, body angular) and joints."""
    dyn = BatchDynamics(robot)
    v_body, vdot_lin = pinocchio_accelerations(rot, linvel_world, angvel_body, linacc_world)
    tau_id = dyn.inverse_dynamics(
        rot, q, np.hstack([v_body, angvel_body]), dq, np.hstack([vdot_lin, angacc_body]), ddq
    )
    kin = kin if kin is not None else leg_kinematics(robot, q)
    return dyn.solve(tau_id, kin, contact, rot, tau_cmd)
