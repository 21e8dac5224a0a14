"""Whole-body impulse control (after Kim et al. 2019): prioritised task accelerations, then a relaxation QP.

Step 1 (kinematics): the stance-foot contact constraint J_c v̇ = -J̇_c v is priority 0; each further task
(body orientation, body position, swing feet) adds its commanded acceleration in the null space of all
higher-priority tasks, using the dynamically consistent pseudo-inverse J̄ = M⁻¹Jᵀ(J M⁻¹ Jᵀ)⁻¹.
Step 2 (dynamics): a QP changes only the floating-base acceleration (δ, 6) and the reaction forces f so that the
six unactuated rows of M v̇ + h = Sᵀτ + J_cᵀ f hold, staying close to the planned forces, inside the friction
pyramid and within the joint torque limits; the joint rows then give τ. δ is eliminated analytically
(δ = M_ff⁻¹(J_cfᵀ f - M_f v̇_cmd - h_f)), so the QP is dense in f only and quadprog solves it directly.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from rina_logs.replay.twin.force_qp import friction_constraints, solve_dense_qp, solve_dense_qp_t
from rina_logs.replay.twin.wbic_kernels import (
    prioritised_accelerations_kernel,
    relax_finish_kernel,
    relax_setup_kernel,
)

Mat = npt.NDArray[np.float64]


class Task(NamedTuple):
    """One acceleration task: rows J (k, nv), drift J̇v (k,) and commanded task acceleration (k,)."""

    jac: Mat
    drift: Mat
    acc: Mat


@functools.lru_cache(maxsize=4)
def _identity(n: int) -> Mat:
    """Return a cached n x n identity (read-only: callers only read it)."""
    eye = np.eye(n)
    eye.flags.writeable = False
    return eye


@dataclass(frozen=True)
class WBICResult:
    """Joint torques (12, model v order), reaction forces (n, 3), v̇ (nv,) and base relaxation δ (6,)."""

    tau: Mat
    forces: Mat
    vdot: Mat
    delta: Mat


def dyn_pinv(jac: Mat, m_inv: Mat, damping: float) -> Mat:
    """Return the dynamically consistent (M-weighted), lightly damped pseudo-inverse of ``jac`` (nv, k)."""
    mj = m_inv @ jac.T
    lam = jac @ mj
    lam.flat[:: lam.shape[0] + 1] += damping
    from scipy.linalg.lapack import dposv  # the reference path only: scipy.linalg costs a second of start-up

    _, x, info = dposv(lam, mj.T)  # LAPACK Cholesky solve: a fraction of np.linalg.solve's call overhead
    if info != 0:
        x = np.linalg.lstsq(lam, mj.T, rcond=None)[0]
    return np.asarray(x).T


def prioritised_accelerations(
    m_inv: Mat,
    jc: Mat,
    jc_drift: Mat,
    tasks: list[Task],
    damping: float = 1e-8,
) -> Mat:
    """Return the commanded v̇ (nv,) from the contact constraint then ``tasks`` in priority order."""
    nv = m_inv.shape[0]
    eye = _identity(nv)
    if jc.shape[0]:
        jc_bar = dyn_pinv(jc, m_inv, damping)
        vdot = jc_bar @ (-jc_drift)
        null = eye - jc_bar @ jc
    else:
        vdot = np.zeros(nv)
        null = eye
    last = len(tasks) - 1
    for k, task in enumerate(tasks):
        j_pre = task.jac @ null
        j_bar = dyn_pinv(j_pre, m_inv, damping)
        vdot = vdot + j_bar @ (task.acc - task.drift - task.jac @ vdot)
        if k < last:
            null = null @ (eye - j_bar @ j_pre)
    return vdot


def fast_prioritised_accelerations(
    m_inv: Mat,
    jc: Mat,
    jc_drift: Mat,
    tasks: list[Task],
    damping: float = 1e-8,
) -> Mat:
    """Return :func:`prioritised_accelerations` computed by one compiled kernel (equal to rounding).

    Falls back to the numpy reference when a task's matrix is not numerically positive definite.
    """
    if len(tasks) == 1:
        jac, drift, acc = tasks[0]
    else:
        jac = np.concatenate([t.jac for t in tasks])
        drift = np.concatenate([t.drift for t in tasks])
        acc = np.concatenate([t.acc for t in tasks])
    rows = np.array([t.jac.shape[0] for t in tasks], dtype=np.int64)
    vdot = np.empty(m_inv.shape[0])
    if prioritised_accelerations_kernel(m_inv, jc, jc_drift, jac, drift, acc, rows, damping, vdot):
        return vdot
    return prioritised_accelerations(m_inv, jc, jc_drift, tasks, damping)


def relax_and_solve(
    mass_matrix: Mat,
    bias: Mat,
    jc: Mat,
    vdot_cmd: Mat,
    f_ref: Mat,
    mu: float,
    fz_min: float,
    fz_max: float,
    tau_max: Mat,
    w_base: Mat,
    w_force: float,
) -> WBICResult:
    """Return torques from the relaxation QP over (δ, f) with friction and torque-limit constraints.

    Minimises δᵀ diag(w_base) δ + w_force |f - f_ref|². If the torque limits make it infeasible the QP is
    re-solved with friction constraints only and the torques are clipped to the limits.
    """
    n = jc.shape[0] // 3
    m_f = mass_matrix[:6]
    m_j = mass_matrix[6:]
    jc_f = jc[:, :6]
    jc_j = jc[:, 6:]
    rhs = np.empty((6, jc.shape[0] + 1))
    rhs[:, :-1] = jc_f.T
    rhs[:, -1] = -(m_f @ vdot_cmd + bias[:6])
    from scipy.linalg.lapack import dposv

    _, sol, info = dposv(mass_matrix[:6, :6], rhs)  # M_ff is the SPD base block of the mass matrix
    if info != 0:
        raise np.linalg.LinAlgError(f"base block of the mass matrix is not positive definite (LAPACK info {info})")
    a, b = sol[:, :-1], sol[:, -1]  # δ = a f + b
    t0 = m_j @ vdot_cmd + bias[6:] + m_j[:, :6] @ b
    if n == 0:
        tau = np.clip(t0, -tau_max, tau_max)
        vdot = vdot_cmd.copy()
        vdot[:6] += b
        return WBICResult(tau, np.zeros((0, 3)), vdot, b)
    t_mat = m_j[:, :6] @ a - jc_j.T  # τ = t_mat f + t0
    aw = a.T * w_base
    hess = aw @ a
    hess.flat[:: 3 * n + 1] += w_force
    grad = aw @ b - w_force * f_ref
    c_fr, d_fr = friction_constraints(n, mu, fz_min, fz_max)
    c_all = np.vstack([c_fr, -t_mat, t_mat])
    d_all = np.concatenate([d_fr, t0 - tau_max, -tau_max - t0])
    f = solve_dense_qp(hess, grad, c_all, d_all)
    if f is None:
        f = solve_dense_qp(hess, grad, c_fr, d_fr)
    if f is None:  # friction constraints alone are always feasible; keep the plan if the solver still fails
        f = f_ref.copy()
    delta = a @ f + b
    tau = np.clip(t_mat @ f + t0, -tau_max, tau_max)
    vdot = vdot_cmd.copy()
    vdot[:6] += delta
    return WBICResult(tau, f.reshape(n, 3), vdot, delta)


def fast_relax_and_solve(
    mass_matrix: Mat,
    bias: Mat,
    jc: Mat,
    vdot_cmd: Mat,
    f_ref: Mat,
    mu: float,
    fz_min: float,
    fz_max: float,
    tau_max: Mat,
    w_base: Mat,
    w_force: float,
) -> WBICResult:
    """Return :func:`relax_and_solve`'s result with the QP set up by one compiled kernel (equal to rounding)."""
    nf = jc.shape[0]
    n = nf // 3
    nj = mass_matrix.shape[0] - 6
    if n == 0:
        return relax_and_solve(mass_matrix, bias, jc, vdot_cmd, f_ref, mu, fz_min, fz_max, tau_max, w_base, w_force)
    c_fr, d_fr = friction_constraints(n, mu, fz_min, fz_max)
    a, b, t0 = np.empty((6, nf)), np.empty(6), np.empty(nj)
    t_mat, hess, grad = np.empty((nj, nf)), np.empty((nf, nf)), np.empty(nf)
    c_all_t, d_all = np.empty((nf, c_fr.shape[0] + 2 * nj)), np.empty(c_fr.shape[0] + 2 * nj)
    ok = relax_setup_kernel(
        mass_matrix, bias, jc, vdot_cmd, f_ref, w_base, w_force, tau_max, c_fr, d_fr,
        a, b, t0, t_mat, hess, grad, c_all_t, d_all,
    )  # fmt: skip
    if not ok:
        raise np.linalg.LinAlgError("base block of the mass matrix is not positive definite")
    f = solve_dense_qp_t(hess, grad, c_all_t, d_all)
    if f is None:
        f = solve_dense_qp(hess, grad, c_fr, d_fr)
    if f is None:  # friction constraints alone are always feasible; keep the plan if the solver still fails
        f = f_ref.copy()
    tau, vdot, delta = relax_finish_kernel(a, b, t_mat, t0, f, tau_max, vdot_cmd)
    return WBICResult(tau, f.reshape(n, 3), vdot, delta)
