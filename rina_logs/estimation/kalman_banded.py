"""The base Kalman filter and RTS smoother of :mod:`.kalman` as one banded linear solve (fast path).

For a linear-Gaussian model the RTS-smoothed means are the solution of the block-tridiagonal
normal equations ``Λ x = η`` of the whole trajectory (states ordered by time, 6 per step and axis):
diagonal blocks ``D_t = Hᵀ R_t⁻¹ H + Q_t⁻¹ + Fᵀ Q_t+1⁻¹ F`` (the prior replaces ``Q_0⁻¹``), lower
blocks ``Λ[t, t−1] = −Q_t⁻¹ F``. One compiled pass forward over time eliminates ``x_0, x_1, …`` in
turn (block Gaussian elimination, O(N) with 6×6 blocks: :func:`_eliminate`): the Schur complement
``S_t = D_t − Q_t⁻¹ F S_t−1⁻¹ Fᵀ Q_t⁻¹`` and reduced vector ``η̃_t``, whose solution leaves
``x_t = S_t⁻¹ η̃_t + G_t x_t+1`` with the gain ``G_t = S_t⁻¹ Fᵀ Q_t+1⁻¹``; one pass back applies it.
The causal filter falls out of the same pass: before the next transition's terms ``Fᵀ Q_t+1⁻¹ F``
and ``Fᵀ Q_t+1⁻¹ B u_t+1`` are added, ``S_t`` and ``η̃_t`` are the filter's information matrix and
vector at t. Equal to filterpy's KalmanFilter + rts_smoother (tests/estimation/test_units.py).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from rina_logs.errors import RinaLogsError
from rina_logs.estimation.kalman import FilterInputs, FilterResult, KalmanConfig, run_per_axis
from rina_logs.jit import kernel

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
NS = 6  # states per axis: p, v, four feet


@kernel
def _cholesky_into(a: FloatArray, out: FloatArray, inv_diag: FloatArray) -> bool:  # pragma: no cover - compiled
    """Return whether the SPD block ``a`` (NS, NS) has a lower Cholesky factor; written to ``out`` (and 1/diagonal).

    Reciprocals of the diagonal are kept because divisions, not products, bound these tiny solves.
    """
    for j in range(NS):
        s = a[j, j]
        for p in range(j):
            s -= out[j, p] * out[j, p]
        if not s > 0.0:
            return False
        d = np.sqrt(s)
        inv = 1.0 / d
        out[j, j] = d
        inv_diag[j] = inv
        for i in range(j + 1, NS):
            s = a[i, j]
            for p in range(j):
                s -= out[i, p] * out[j, p]
            out[i, j] = s * inv
    return True


@kernel
def _cholesky_solve_into(fac: FloatArray, inv_diag: FloatArray, rhs: FloatArray,
                         out: FloatArray) -> None:  # pragma: no cover - compiled  # fmt: skip
    """Write ``(fac facᵀ)⁻¹ rhs`` (NS,) into ``out`` (may be ``rhs``), ``fac`` from :func:`_cholesky_into`."""
    for i in range(NS):
        s = rhs[i]
        for p in range(i):
            s -= fac[i, p] * out[p]
        out[i] = s * inv_diag[i]
    for i in range(NS - 1, -1, -1):
        s = out[i]
        for p in range(i + 1, NS):
            s -= fac[p, i] * out[p]
        out[i] = s * inv_diag[i]


@kernel
def _eliminate(
    f_ptr: IntArray,
    f_col: IntArray,
    f_val: FloatArray,
    h_ptr: IntArray,
    h_col: IntArray,
    h_val: FloatArray,
    b: FloatArray,
    q: FloatArray,
    r: FloatArray,
    y: FloatArray,
    u: FloatArray,
    prior_info: FloatArray,
    prior_eta: FloatArray,
    filtered: FloatArray,
    smoothed: FloatArray,
) -> int:  # pragma: no cover - compiled
    """Return 0 after writing filtered and smoothed means (N, NS, k), else 1 + the step whose block is not SPD.

    F (NS, NS) and H (m, NS) come as CSR rows (``ptr``, ``col``, ``val``: both are mostly zeros and ±1); ``b``
    (NS,) the input column; ``q`` (N, NS), ``r`` (N, m) diagonal noises; ``y`` (N, m, k) measurements; ``u``
    (N, k) inputs; ``prior_info`` (NS, NS), ``prior_eta`` (NS, k): the prior on x_0, information form.
    (Element loops throughout: numba compiles slice assignments into much larger code.)
    """
    n, m = r.shape
    k = y.shape[2]
    gain = np.empty((n, NS, NS))  # G_t = S_t⁻¹ Fᵀ Q_t+1⁻¹
    d = np.empty((NS, NS))
    fac = np.empty((NS, NS))
    fac_inv = np.empty(NS)
    rho = np.empty((NS, k))
    fg = np.empty((NS, NS))
    vec = np.empty(NS)
    qi = np.empty(NS)  # 1 / q_t
    qn = np.empty(NS)  # 1 / q_t+1
    for t in range(n):
        for i in range(NS):
            qi[i] = 1.0 / q[t, i]
            qn[i] = 1.0 / q[t + 1, i] if t < n - 1 else 0.0
        # information of step t: Hᵀ R⁻¹ H + Q⁻¹ (the prior at t = 0), and Hᵀ R⁻¹ y + Q⁻¹ B u
        for i in range(NS):
            for j in range(NS):
                d[i, j] = prior_info[i, j] if t == 0 else 0.0
            if t > 0:
                d[i, i] = qi[i]
            for a in range(k):
                rho[i, a] = prior_eta[i, a] if t == 0 else qi[i] * b[i] * u[t, a]
        for row in range(m):
            w = 1.0 / r[t, row]
            for e in range(h_ptr[row], h_ptr[row + 1]):
                i, hv = h_col[e], h_val[e] * w
                for e2 in range(h_ptr[row], h_ptr[row + 1]):
                    d[i, h_col[e2]] += hv * h_val[e2]
                for a in range(k):
                    rho[i, a] += hv * y[t, row, a]
        if t > 0:  # eliminate x_t−1: S_t −= Q_t⁻¹ F G_t−1, η̃_t += Q_t⁻¹ F c_t−1 (c_t−1 waits in smoothed[t − 1])
            for i in range(NS):
                for j in range(NS):
                    fg[i, j] = 0.0
                for e in range(f_ptr[i], f_ptr[i + 1]):
                    p, fv = f_col[e], f_val[e]
                    for j in range(NS):
                        fg[i, j] += fv * gain[t - 1, p, j]
                    for a in range(k):
                        rho[i, a] += qi[i] * fv * smoothed[t - 1, p, a]
            for i in range(NS):
                for j in range(i + 1):
                    d[i, j] -= qi[i] * fg[i, j]
        for i in range(NS):  # (symmetric: the lower triangle is the one computed)
            for j in range(i):
                d[j, i] = d[i, j]
        if not _cholesky_into(d, fac, fac_inv):  # the filter's information at t
            return t + 1
        for a in range(k):
            for i in range(NS):
                vec[i] = rho[i, a]
            _cholesky_solve_into(fac, fac_inv, vec, vec)
            for i in range(NS):
                filtered[t, i, a] = vec[i]
        if t < n - 1:  # the next transition's terms Fᵀ Q_t+1⁻¹ F and −Fᵀ Q_t+1⁻¹ B u_t+1
            for p in range(NS):
                w = qn[p]
                for e in range(f_ptr[p], f_ptr[p + 1]):
                    i, fv = f_col[e], f_val[e] * w
                    for e2 in range(f_ptr[p], f_ptr[p + 1]):
                        d[i, f_col[e2]] += fv * f_val[e2]
                    for a in range(k):
                        rho[i, a] -= fv * b[p] * u[t + 1, a]
            if not _cholesky_into(d, fac, fac_inv):
                return t + 1
            for j in range(NS):  # G_t column j: S_t⁻¹ (row j of F)ᵀ / q_t+1,j
                for i in range(NS):
                    vec[i] = 0.0
                for e in range(f_ptr[j], f_ptr[j + 1]):
                    vec[f_col[e]] = f_val[e] * qn[j]
                _cholesky_solve_into(fac, fac_inv, vec, vec)
                for i in range(NS):
                    gain[t, i, j] = vec[i]
        for a in range(k):  # c_t = S_t⁻¹ η̃_t
            for i in range(NS):
                vec[i] = rho[i, a]
            _cholesky_solve_into(fac, fac_inv, vec, vec)
            for i in range(NS):
                smoothed[t, i, a] = vec[i]
    for t in range(n - 2, -1, -1):  # back substitution x_t = c_t + G_t x_t+1
        for a in range(k):
            for i in range(NS):
                s = smoothed[t, i, a]
                for j in range(NS):
                    s += gain[t, i, j] * smoothed[t + 1, j, a]
                smoothed[t, i, a] = s
    return 0


def _csr(a: FloatArray) -> tuple[IntArray, IntArray, FloatArray]:
    """Return the CSR rows (row pointers, column indices, values) of a small dense matrix."""
    rows, cols = np.nonzero(a)
    ptr = np.searchsorted(rows, np.arange(a.shape[0] + 1)).astype(np.int64)
    return ptr, cols.astype(np.int64), np.ascontiguousarray(a[rows, cols], dtype=np.float64)


def _contiguous(a: npt.ArrayLike) -> FloatArray:
    """Return ``a`` as a C-ordered float64 array (one compiled signature for every caller)."""
    return np.ascontiguousarray(a, dtype=np.float64)


def _filter_and_smooth(
    f: FloatArray, b: FloatArray, h: FloatArray, q: FloatArray, r: FloatArray, y: FloatArray, u: FloatArray,
    m0: FloatArray, p0: FloatArray,
) -> tuple[FloatArray, FloatArray]:  # fmt: skip
    """Return filtered and smoothed means (N, 6, k) for k axes sharing one model."""
    n, k = u.shape
    # prior on x_0: N(F m0 + B u_0, F P0 Fᵀ + Q_0) in information form
    prior_info = np.linalg.inv(f @ p0 @ f.T + np.diag(q[0]))
    prior_eta = prior_info @ (f @ m0 + b[:, None] * u[0][None, :])
    filtered, smoothed = np.empty((n, NS, k)), np.empty((n, NS, k))
    c = _contiguous
    failed = int(_eliminate(*_csr(f), *_csr(h), c(b), c(q), c(r), c(y), c(u), c(prior_info), c(prior_eta), filtered,
                            smoothed))  # fmt: skip
    if failed:
        raise RinaLogsError(f"Kalman normal equations are not positive definite at step {failed - 1}")
    return filtered, smoothed


def run_banded(inp: FilterInputs, cfg: KalmanConfig) -> FilterResult:
    """Return the same filter and smoother states as :func:`.kalman.run_filterpy`, by one banded solve."""
    return run_per_axis(inp, cfg, _filter_and_smooth)
