"""Inverse dynamics over a whole Run: a_act, stance forces f̂, y = a_act − a_ex and r, batched over time.

The same definitions as :mod:`rina_logs.dynamics` (and tested equal to it), computed without a
per-sample Python loop:

- RNEA for all samples at once with Pinocchio's ``rneaInParallel`` (one thread), on the model with
  gravity switched off, the base placed at the origin with identity orientation, and gravity added
  to the base acceleration as ``Rᵀ (0, 0, 9.81)``. The free-flyer equations are written in the base
  frame, so this gives exactly ``M v̇ + h`` of the real pose (the same trick Featherstone's RNEA
  uses for gravity).
- Foot Jacobians from :mod:`rina_logs.robots.kinematics` (base frame); the base columns of a
  foot's Jacobian are ``[I, −[p]×]``.
- Least squares by damped normal equations, ``(A Aᵀ + λ I) x = b`` with the tiny damping ``λ``
  (exactly rank-deficient directions contribute nothing): per sample in one compiled loop over
  the stance feet only (:func:`_stance_solve`; 6×6 and at most 12×12 Cholesky solves), and for
  stacks of generalized forces by ``np.linalg.solve`` with zero rows for swing feet
  (:func:`stance_projection`, used by :mod:`rina_logs.dynamics_wrench`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from rina_logs.dynamics import DAMPING
from rina_logs.errors import ModelError
from rina_logs.jit import kernel
from rina_logs.orientation import rotate
from rina_logs.robots.kinematics import LegKinematics, _skew, leg_kinematics
from rina_logs.robots.model import RobotModel

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]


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
    v_body = rotate(rot, linvel_world, inverse=True)
    vdot = rotate(rot, linacc_world, inverse=True) - np.cross(angvel_body, v_body)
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
        n, nv = tau_id.shape
        has_cmd, has_prior = tau_cmd is not None, prior is not None
        sizes = {len(a) for a in (kin.foot_pos, kin.leg_jac, contact, rot, tau_cmd, prior) if a is not None}
        if sizes != {n}:  # the compiled loop does not check bounds
            raise ValueError(f"solve needs N = {n} rows in every input, got row counts {sorted(sizes)}")
        a_act, fhat_world = np.empty((n, len(robot.v_index))), np.empty((n, 4, 3))
        rfree = np.empty((n, nv)) if has_cmd else np.empty((0, nv))
        failed = int(_stance_solve(
            np.ascontiguousarray(tau_id), np.ascontiguousarray(kin.foot_pos), np.ascontiguousarray(kin.leg_jac),
            np.ascontiguousarray(kin.leg_cols, dtype=np.int64), np.ascontiguousarray(contact, dtype=np.bool_),
            np.ascontiguousarray(rot), np.asarray(robot.v_index, dtype=np.int64),
            np.ascontiguousarray(tau_cmd, dtype=np.float64) if has_cmd else np.empty((0, 0)),
            np.ascontiguousarray(prior, dtype=np.float64) if has_prior else np.empty((0, 4, 3)),
            DAMPING, a_act, fhat_world, rfree,
        ))  # fmt: skip
        if failed:
            raise ModelError(f"stance normal equations are not positive definite at sample {failed - 1}")
        if tau_cmd is None:
            return DynamicsResult(tau_id=tau_id, a_act=a_act, fhat_world=fhat_world, rfree=None, res=None)
        return DynamicsResult(tau_id=tau_id, a_act=a_act, fhat_world=fhat_world, rfree=rfree, res=a_act - tau_cmd)


@kernel
def _cholesky_solve(a: FloatArray, b: FloatArray, size: int) -> bool:  # pragma: no cover - compiled
    """Return whether ``a[:size, :size]`` (SPD) could be factored; then ``b[:size]`` holds ``a⁻¹ b`` (both in place;
    ``a`` is left with its Cholesky factor below the diagonal, its reciprocal diagonal on it)."""
    for j in range(size):  # the diagonal holds 1 / L_jj: products, not divisions, in the solves
        s = a[j, j]
        for p in range(j):
            s -= a[j, p] * a[j, p]
        if not s > 0.0:
            return False
        inv = 1.0 / np.sqrt(s)
        a[j, j] = inv
        for i in range(j + 1, size):
            s = a[i, j]
            for p in range(j):
                s -= a[i, p] * a[j, p]
            a[i, j] = s * inv
    for i in range(size):
        s = b[i]
        for p in range(i):
            s -= a[i, p] * b[p]
        b[i] = s * a[i, i]
    for i in range(size - 1, -1, -1):
        s = b[i]
        for p in range(i + 1, size):
            s -= a[p, i] * b[p]
        b[i] = s * a[i, i]
    return True


@kernel
def _subtract_wrench(
    w: FloatArray, px: float, py: float, pz: float, fx: float, fy: float, fz: float
) -> None:  # pragma: no cover - compiled
    """Subtract the base wrench [f; p × f] of a force f at p from w[0:6] (in place)."""
    w[0] -= fx
    w[1] -= fy
    w[2] -= fz
    w[3] -= py * fz - pz * fy
    w[4] -= pz * fx - px * fz
    w[5] -= px * fy - py * fx


@kernel
def _stance_solve(
    tau_id: FloatArray,
    foot_pos: FloatArray,
    leg_jac: FloatArray,
    leg_cols: IntArray,
    contact: npt.NDArray[np.bool_],
    rot: FloatArray,
    v_index: IntArray,
    tau_cmd: FloatArray,
    prior: FloatArray,
    damping: float,
    a_act: FloatArray,
    fhat_world: FloatArray,
    rfree: FloatArray,
) -> int:  # pragma: no cover - compiled
    """Return 0 after writing a_act (N, 12), f̂ (N, 4, 3, world) and, when ``tau_cmd`` has rows, r (N, nv);
    else 1 + the failing sample.

    Stance foot i adds ``A_i = [I; [p_i]×]`` to the base rows (``τ_b = Σ A_i f_i``) and its leg Jacobian
    ``L_i`` to the joint rows; f̂ is the damped least-squares ``f₀ + Aᵀ (A Aᵀ + λ I)⁻¹ (τ_b − A f₀)`` (f₀ from
    ``prior`` (N, 4, 3, base frame) when it has rows, else 0), and ``r = g − J_cᵀ (J_c J_cᵀ + λ I)⁻¹ J_c g``
    with ``g = τ_id − Sᵀ τ_cmd``, ``J_c = [B | L]``, ``B_i = A_iᵀ = [I, −[p_i]×]``. Swing feet take no part
    (the batched numpy form gives them zero rows, which the damping decouples: the same solution).
    """
    n, nv = tau_id.shape
    with_cmd, with_prior = tau_cmd.shape[0] > 0, prior.shape[0] > 0
    legs = np.empty(4, dtype=np.int64)
    gram = np.empty((6, 6))
    rhs = np.empty(6)
    force = np.zeros((4, 3))
    full = np.empty(nv)
    big = np.empty((12, 12))
    w = np.empty(12)
    for t in range(n):
        ns = 0
        for leg in range(4):
            if contact[t, leg]:
                legs[ns] = leg
                ns += 1
        # base rows: Σ_i A_i A_iᵀ = Σ_i [[I, −[p]×], [[p]×, −[p]×²]] (lower triangle) and τ_b − A f₀
        for i in range(6):  # (element loops: numba compiles slice assignments into much larger code)
            for j in range(6):
                gram[i, j] = damping if i == j else 0.0
            rhs[i] = tau_id[t, i]
        for e in range(ns):
            px, py, pz = foot_pos[t, legs[e], 0], foot_pos[t, legs[e], 1], foot_pos[t, legs[e], 2]
            gram[0, 0] += 1.0
            gram[1, 1] += 1.0
            gram[2, 2] += 1.0
            gram[3, 1] -= pz  # [p]× = [[0, −pz, py], [pz, 0, −px], [−py, px, 0]]
            gram[3, 2] += py
            gram[4, 0] += pz
            gram[4, 2] -= px
            gram[5, 0] -= py
            gram[5, 1] += px
            sq = px * px + py * py + pz * pz  # −[p]×² = |p|² I − p pᵀ
            gram[3, 3] += sq - px * px
            gram[4, 4] += sq - py * py
            gram[5, 5] += sq - pz * pz
            gram[4, 3] -= py * px
            gram[5, 3] -= pz * px
            gram[5, 4] -= pz * py
            if with_prior:
                _subtract_wrench(rhs, px, py, pz, prior[t, legs[e], 0], prior[t, legs[e], 1], prior[t, legs[e], 2])
        if not _cholesky_solve(gram, rhs, 6):
            return t + 1
        for j in range(nv):
            full[j] = tau_id[t, j]
        for leg in range(4):
            for c in range(3):
                force[leg, c] = 0.0
        for e in range(ns):
            leg = legs[e]
            px, py, pz = foot_pos[t, leg, 0], foot_pos[t, leg, 1], foot_pos[t, leg, 2]
            mx, my, mz = rhs[3], rhs[4], rhs[5]
            force[leg, 0] = rhs[0] - (py * mz - pz * my)  # f_i = λ_f − p_i × λ_m (+ f₀)
            force[leg, 1] = rhs[1] - (pz * mx - px * mz)
            force[leg, 2] = rhs[2] - (px * my - py * mx)
            if with_prior:
                for c in range(3):
                    force[leg, c] += prior[t, leg, c]
            fx, fy, fz = force[leg, 0], force[leg, 1], force[leg, 2]
            _subtract_wrench(full, px, py, pz, fx, fy, fz)
            for k in range(3):
                col = leg_cols[leg, k]
                full[col] -= leg_jac[t, leg, 0, k] * fx + leg_jac[t, leg, 1, k] * fy + leg_jac[t, leg, 2, k] * fz
        for j in range(v_index.shape[0]):
            a_act[t, j] = full[v_index[j]]
        for leg in range(4):
            for i in range(3):
                fhat_world[t, leg, i] = (
                    rot[t, i, 0] * force[leg, 0] + rot[t, i, 1] * force[leg, 1] + rot[t, i, 2] * force[leg, 2]
                )
        if not with_cmd:
            continue
        for j in range(nv):
            full[j] = tau_id[t, j]
        for j in range(v_index.shape[0]):
            full[v_index[j]] -= tau_cmd[t, j]
        # J_c J_cᵀ + λ I over the stance rows: B_a B_bᵀ = I − [p_a]× [p_b]× = (1 + p_a·p_b) I − p_b p_aᵀ, + L_a L_aᵀ
        for ea in range(ns):
            la = legs[ea]
            ax, ay, az = foot_pos[t, la, 0], foot_pos[t, la, 1], foot_pos[t, la, 2]
            for eb in range(ea + 1):
                lb = legs[eb]
                dot = ax * foot_pos[t, lb, 0] + ay * foot_pos[t, lb, 1] + az * foot_pos[t, lb, 2]
                for i in range(3):
                    for j in range(3):
                        v = -foot_pos[t, lb, i] * foot_pos[t, la, j]
                        if i == j:
                            v += dot + 1.0
                        if ea == eb:
                            for k in range(3):
                                v += leg_jac[t, la, i, k] * leg_jac[t, la, j, k]
                        big[3 * ea + i, 3 * eb + j] = v
            for i in range(3):
                big[3 * ea + i, 3 * ea + i] += damping
            gx, gy, gz, gmx, gmy, gmz = full[0], full[1], full[2], full[3], full[4], full[5]
            w[3 * ea] = gx - (ay * gmz - az * gmy)  # J_c g rows of foot a: g_f − p_a × g_m + L_a g_leg
            w[3 * ea + 1] = gy - (az * gmx - ax * gmz)
            w[3 * ea + 2] = gz - (ax * gmy - ay * gmx)
            for i in range(3):
                s = 0.0
                for k in range(3):
                    s += leg_jac[t, la, i, k] * full[leg_cols[la, k]]
                w[3 * ea + i] += s
        if not _cholesky_solve(big, w, 3 * ns):
            return t + 1
        for j in range(nv):
            rfree[t, j] = full[j]
        for ea in range(ns):  # r = g − J_cᵀ w: B_aᵀ w_a = [w_a; p_a × w_a], L_aᵀ w_a on the leg's columns
            la = legs[ea]
            ax, ay, az = foot_pos[t, la, 0], foot_pos[t, la, 1], foot_pos[t, la, 2]
            wx, wy, wz = w[3 * ea], w[3 * ea + 1], w[3 * ea + 2]
            rfree[t, 0] -= wx
            rfree[t, 1] -= wy
            rfree[t, 2] -= wz
            rfree[t, 3] -= ay * wz - az * wy
            rfree[t, 4] -= az * wx - ax * wz
            rfree[t, 5] -= ax * wy - ay * wx
            for k in range(3):
                rfree[t, leg_cols[la, k]] -= (
                    leg_jac[t, la, 0, k] * wx + leg_jac[t, la, 1, k] * wy + leg_jac[t, la, 2, k] * wz
                )
    return 0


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
        out[:, 3 * li : 3 * li + 3, :3] = np.eye(3)
        out[:, 3 * li : 3 * li + 3, 3:] = -_skew(foot_pos[:, li])
    return out


def actual_torques(
    robot: RobotModel, rot: FloatArray, q: FloatArray, dq: FloatArray, ddq: FloatArray,
    linvel_world: FloatArray, angvel_body: FloatArray, linacc_world: FloatArray, angacc_body: FloatArray,
    contact: npt.NDArray[np.bool_], tau_cmd: FloatArray | None = None, kin: LegKinematics | None = None,
) -> DynamicsResult:  # fmt: skip
    """Return a_act, f̂, r and y for N samples of base motion (world linear, body angular) and joints."""
    dyn = BatchDynamics(robot)
    v_body, vdot_lin = pinocchio_accelerations(rot, linvel_world, angvel_body, linacc_world)
    tau_id = dyn.inverse_dynamics(rot, q, np.hstack([v_body, angvel_body]), dq, np.hstack([vdot_lin, angacc_body]), ddq)
    kin = kin if kin is not None else leg_kinematics(robot, q)
    return dyn.solve(tau_id, kin, contact, rot, tau_cmd)
