"""The base Kalman filter and RTS smoother of :mod:`.kalman` as one banded linear solve (fast path).

For a linear-Gaussian model the RTS-smoothed means are the solution of the block-tridiagonal
normal equations ``Λ x = η`` of the whole trajectory (states ordered by time, 6 per step and axis),
a band matrix of half-bandwidth 11 that LAPACK factors in O(N) (``Λ = L Lᵀ``, banded Cholesky).
The causal filter falls out of the same factor: eliminating x_0 … x_k−1 is the filter's forward
pass, so the Schur complement ``L_kk L_kkᵀ`` minus the next transition's term ``Fᵀ Q_k+1⁻¹ F`` is
the filter's information matrix at k, and ``L_kk z_k`` (z = L⁻¹ η) minus its next-input term its
information vector. Equal to filterpy's KalmanFilter + rts_smoother (tests/estimation).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from scipy.linalg import cho_solve_banded, cholesky_banded
from scipy.linalg.lapack import dtbtrs

from rina_logs.errors import RinaLogsError
from rina_logs.estimation.kalman import FilterInputs, FilterResult, KalmanConfig, run_per_axis

FloatArray = npt.NDArray[np.float64]
NS = 6  # states per axis: p, v, four feet
BAND = 2 * NS - 1  # half-bandwidth of Λ in time order


def _normal_equations(
    f: FloatArray, b: FloatArray, h: FloatArray, q: FloatArray, r: FloatArray, y: FloatArray, u: FloatArray,
    m0: FloatArray, p0: FloatArray,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:  # fmt: skip
    """Return the lower band of Λ (BAND + 1, 6N), η (6N, k), the filter's next-step terms c (N, 6, k) and Fᵀ Q⁻¹ F."""
    n, m = r.shape
    q_inv = 1.0 / q  # (N, 6)
    r_inv = 1.0 / r  # (N, m)
    bu = b[None, :, None] * u[:, None, :]  # B u_k (N, 6, k)
    # Σ_rows w h hᵀ and Σ_states q⁻¹ F_sᵀ F_s as single matrix products (H, F are tiny and fixed)
    diag = (r_inv @ np.einsum("mi,mj->mij", h, h).reshape(m, -1)).reshape(n, NS, NS)  # Hᵀ R⁻¹ H
    diag[:, np.arange(NS), np.arange(NS)] += q_inv
    ftqf = (q_inv[1:] @ np.einsum("si,sj->sij", f, f).reshape(NS, -1)).reshape(n - 1, NS, NS)  # Fᵀ Q_k+1⁻¹ F
    diag[:-1] += ftqf
    # prior on x_0: N(F m0 + B u_0, F P0 Fᵀ + Q_0) replaces the Q_0 term of step 0
    prior_cov = f @ p0 @ f.T + np.diag(q[0])
    prior_info = np.linalg.inv(prior_cov)
    diag[0] += prior_info - np.diag(q_inv[0])
    k = y.shape[-1]
    eta = np.swapaxes(((r_inv[:, :, None] * y).swapaxes(1, 2).reshape(n * k, m) @ h).reshape(n, k, NS), 1, 2)
    eta += q_inv[:, :, None] * bu
    eta[0] += prior_info @ (f @ m0 + bu[0]) - q_inv[0][:, None] * bu[0]
    scaled = (q_inv[1:, :, None] * bu[1:]).swapaxes(1, 2).reshape((n - 1) * k, NS)
    nxt = np.swapaxes((scaled @ f).reshape(n - 1, k, NS), 1, 2)  # Fᵀ Q_k+1⁻¹ B u_k+1
    eta[:-1] -= nxt
    c = np.zeros_like(eta)
    c[:-1] = nxt
    # lower band storage: band[i − j, j] = Λ[i, j] for i ≥ j
    band = np.zeros((BAND + 1, NS * n))
    rows, cols = np.tril_indices(NS)
    for a, bcol in zip(rows, cols, strict=True):
        band[a - bcol, bcol::NS] = diag[:, a, bcol]
    off = -(q_inv[1:, :, None] * f[None])  # Λ[k, k−1] = −Q_k⁻¹ F (N−1, 6, 6)
    for i in range(NS):
        for j in range(NS):
            band[NS + i - j, j:NS * (n - 1):NS] = off[:, i, j]
    return band, eta.reshape(NS * n, -1), c, ftqf


def _filter_and_smooth(
    f: FloatArray, b: FloatArray, h: FloatArray, q: FloatArray, r: FloatArray, y: FloatArray, u: FloatArray,
    m0: FloatArray, p0: FloatArray,
) -> tuple[FloatArray, FloatArray]:  # fmt: skip
    """Return filtered and smoothed means (N, 6, k) for k axes sharing one model."""
    n = q.shape[0]
    band, eta, c, ftqf = _normal_equations(f, b, h, q, r, y, u, m0, p0)
    try:
        chol = cholesky_banded(band, lower=True)
    except np.linalg.LinAlgError as err:
        raise RinaLogsError(f"Kalman normal equations are not positive definite: {err}") from err
    smoothed = cho_solve_banded((chol, True), eta).reshape(n, NS, -1)
    z, info = dtbtrs(chol, eta, uplo="L")
    if info != 0:
        raise RinaLogsError(f"banded triangular solve failed (LAPACK info {info})")
    lkk = np.zeros((n, NS, NS))
    rows, cols = np.tril_indices(NS)
    for a, bcol in zip(rows, cols, strict=True):
        lkk[:, a, bcol] = chol[a - bcol, bcol::NS]
    rho = lkk @ z.reshape(n, NS, -1) + c
    y_info = lkk @ np.swapaxes(lkk, -1, -2)
    y_info[:-1] -= ftqf
    filtered = np.linalg.solve(y_info, rho)
    return filtered, smoothed


def run_banded(inp: FilterInputs, cfg: KalmanConfig) -> FilterResult:
    """Return the same filter and smoother states as :func:`.kalman.run_filterpy`, by one banded solve."""
    return run_per_axis(inp, cfg, _filter_and_smooth)
