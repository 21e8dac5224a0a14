"""Compiled kernels of the whole-body step (rina_logs.replay.twin.wbic): task priorities and the QP's set-up.

The same algebra as :func:`~rina_logs.replay.twin.wbic.prioritised_accelerations` and
:func:`~rina_logs.replay.twin.wbic.relax_and_solve`, written as plain loops (numba, no BLAS: the matrices are at
most 18 x 18, where a call into BLAS or LAPACK from numpy costs more than the arithmetic). The sums run in another
order than numpy's, so results agree with the numpy reference to rounding (tests/twin/test_fast_controller.py),
not bit for bit. A Cholesky factorisation that fails (a matrix that is not numerically positive definite) is
reported through the return value, so that the caller can take the reference path (LAPACK's least squares).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from rina_logs.jit import kernel

Mat = npt.NDArray[np.float64]


@kernel
def _cholesky_solve(lam: Mat, rhs: Mat) -> bool:
    """Return whether ``lam`` (k, k) is positive definite; if so ``rhs`` (k, m) is overwritten by lam⁻¹ rhs.

    ``lam`` is overwritten by its Cholesky factor (lower triangle).
    """
    k = lam.shape[0]
    m = rhs.shape[1]
    for j in range(k):
        s = lam[j, j]
        for p in range(j):
            s -= lam[j, p] * lam[j, p]
        if not s > 0.0:
            return False
        d = np.sqrt(s)
        lam[j, j] = d
        for i in range(j + 1, k):
            s = lam[i, j]
            for p in range(j):
                s -= lam[i, p] * lam[j, p]
            lam[i, j] = s / d
    for c in range(m):  # forward then back substitution, one right-hand side at a time
        for i in range(k):
            s = rhs[i, c]
            for p in range(i):
                s -= lam[i, p] * rhs[p, c]
            rhs[i, c] = s / lam[i, i]
        for i in range(k - 1, -1, -1):
            s = rhs[i, c]
            for p in range(i + 1, k):
                s -= lam[p, i] * rhs[p, c]
            rhs[i, c] = s / lam[i, i]
    return True


@kernel
def _dyn_pinv(jac: Mat, m_inv: Mat, damping: float, out: Mat) -> bool:
    """Return whether the solve succeeded; ``out`` (nv, k) = M⁻¹Jᵀ(J M⁻¹ Jᵀ + damping I)⁻¹."""
    k, nv = jac.shape
    mj_t = np.zeros((k, nv))  # (M⁻¹ Jᵀ)ᵀ, the right-hand side of the solve
    for r in range(k):
        for c in range(nv):
            s = 0.0
            for p in range(nv):
                s += m_inv[c, p] * jac[r, p]
            mj_t[r, c] = s
    lam = np.zeros((k, k))
    for r in range(k):
        for c in range(k):
            s = 0.0
            for p in range(nv):
                s += jac[r, p] * mj_t[c, p]
            lam[r, c] = s
        lam[r, r] += damping
    if not _cholesky_solve(lam, mj_t):
        return False
    for r in range(nv):
        for c in range(k):
            out[r, c] = mj_t[c, r]
    return True


@kernel
def prioritised_accelerations_kernel(
    m_inv: Mat,
    jc: Mat,
    jc_drift: Mat,
    task_jac: Mat,
    task_drift: Mat,
    task_acc: Mat,
    task_rows: npt.NDArray[np.int64],
    damping: float,
    vdot: Mat,
) -> bool:
    """Return whether every solve succeeded; ``vdot`` (nv,) = the prioritised commanded accelerations.

    The tasks' rows are stacked in ``task_jac`` / ``task_drift`` / ``task_acc``; task i has ``task_rows[i]`` rows.
    """
    nv = m_inv.shape[0]
    null = np.eye(nv)
    vdot[:] = 0.0
    nc = jc.shape[0]
    if nc:
        jc_bar = np.empty((nv, nc))
        if not _dyn_pinv(jc, m_inv, damping, jc_bar):
            return False
        for r in range(nv):
            s = 0.0
            for p in range(nc):
                s -= jc_bar[r, p] * jc_drift[p]
            vdot[r] = s
            for c in range(nv):
                s = 0.0
                for p in range(nc):
                    s += jc_bar[r, p] * jc[p, c]
                null[r, c] -= s
    n_tasks = task_rows.shape[0]
    start = 0
    for t in range(n_tasks):
        k = task_rows[t]
        jac = task_jac[start : start + k]
        j_pre = np.zeros((k, nv))
        for r in range(k):
            for c in range(nv):
                s = 0.0
                for p in range(nv):
                    s += jac[r, p] * null[p, c]
                j_pre[r, c] = s
        j_bar = np.empty((nv, k))
        if not _dyn_pinv(j_pre, m_inv, damping, j_bar):
            return False
        err = np.empty(k)
        for r in range(k):
            s = 0.0
            for p in range(nv):
                s += jac[r, p] * vdot[p]
            err[r] = task_acc[start + r] - task_drift[start + r] - s
        for r in range(nv):
            s = 0.0
            for p in range(k):
                s += j_bar[r, p] * err[p]
            vdot[r] += s
        if t < n_tasks - 1:  # null <- null (I - j_bar j_pre)
            proj = np.eye(nv)
            for r in range(nv):
                for c in range(nv):
                    s = 0.0
                    for p in range(k):
                        s += j_bar[r, p] * j_pre[p, c]
                    proj[r, c] -= s
            new = np.zeros((nv, nv))
            for r in range(nv):
                for c in range(nv):
                    s = 0.0
                    for p in range(nv):
                        s += null[r, p] * proj[p, c]
                    new[r, c] = s
            null = new
        start += k
    return True


@kernel
def relax_setup_kernel(
    mass_matrix: Mat,
    bias: Mat,
    jc: Mat,
    vdot_cmd: Mat,
    f_ref: Mat,
    w_base: Mat,
    w_force: float,
    tau_max: Mat,
    c_fr: Mat,
    d_fr: Mat,
    a: Mat,
    b: Mat,
    t0: Mat,
    t_mat: Mat,
    hess: Mat,
    grad: Mat,
    c_all_t: Mat,
    d_all: Mat,
) -> bool:
    """Return whether the base block M_ff is positive definite; fill the relaxation QP's arrays (see ``wbic``).

    δ = a f + b (a: (6, 3n), b: (6,)); τ = t_mat f + t0; the QP is ½ fᵀ hess f + gradᵀ f subject to
    c_all_tᵀ f >= d_all (c_all_t: (3n, 6n + 2·n_joints), the transpose of ``relax_and_solve``'s c_all).
    """
    nf = jc.shape[0]
    nv = mass_matrix.shape[0]
    nj = nv - 6
    m_ff = np.empty((6, 6))
    rhs = np.empty((6, nf + 1))
    for r in range(6):
        for c in range(6):
            m_ff[r, c] = mass_matrix[r, c]
        for c in range(nf):
            rhs[r, c] = jc[c, r]
        s = 0.0
        for p in range(nv):
            s += mass_matrix[r, p] * vdot_cmd[p]
        rhs[r, nf] = -(s + bias[r])
    if not _cholesky_solve(m_ff, rhs):
        return False
    for r in range(6):
        for c in range(nf):
            a[r, c] = rhs[r, c]
        b[r] = rhs[r, nf]
    for r in range(nj):
        s = 0.0
        for p in range(nv):
            s += mass_matrix[6 + r, p] * vdot_cmd[p]
        s += bias[6 + r]
        for p in range(6):
            s += mass_matrix[6 + r, p] * b[p]
        t0[r] = s
        for c in range(nf):
            s = 0.0
            for p in range(6):
                s += mass_matrix[6 + r, p] * a[p, c]
            t_mat[r, c] = s - jc[c, 6 + r]
    for r in range(nf):
        for c in range(nf):
            s = 0.0
            for p in range(6):
                s += a[p, r] * w_base[p] * a[p, c]
            hess[r, c] = s
        hess[r, r] += w_force
        s = 0.0
        for p in range(6):
            s += a[p, r] * w_base[p] * b[p]
        grad[r] = s - w_force * f_ref[r]
    n_fr = c_fr.shape[0]
    for i in range(n_fr):
        for r in range(nf):
            c_all_t[r, i] = c_fr[i, r]
        d_all[i] = d_fr[i]
    for j in range(nj):
        for r in range(nf):
            c_all_t[r, n_fr + j] = -t_mat[j, r]
            c_all_t[r, n_fr + nj + j] = t_mat[j, r]
        d_all[n_fr + j] = t0[j] - tau_max[j]
        d_all[n_fr + nj + j] = -tau_max[j] - t0[j]
    return True


@kernel
def relax_finish_kernel(
    a: Mat, b: Mat, t_mat: Mat, t0: Mat, f: Mat, tau_max: Mat, vdot_cmd: Mat
) -> tuple[Mat, Mat, Mat]:
    """Return (τ clipped to ±tau_max, v̇ = v̇_cmd + (δ, 0), δ = a f + b) for the QP's forces ``f``."""
    nj, nf = t_mat.shape
    delta = np.empty(6)
    for r in range(6):
        s = b[r]
        for c in range(nf):
            s += a[r, c] * f[c]
        delta[r] = s
    tau = np.empty(nj)
    for r in range(nj):
        s = t0[r]
        for c in range(nf):
            s += t_mat[r, c] * f[c]
        tau[r] = min(max(s, -tau_max[r]), tau_max[r])
    vdot = vdot_cmd.copy()
    for r in range(6):
        vdot[r] += delta[r]
    return tau, vdot, delta
