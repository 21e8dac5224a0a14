"""Algorithm 2 over a whole log at once: the same law as ``OnlineAdapter``, vectorised over time.

M is piecewise constant over K-step blocks, so all M* solves are independent and run as
one batch (a small Cholesky solve vectorised over blocks), the Frobenius clip is one
vector operation, and the β blend M_k = β M*_k + (1 − β) M_{k−1} is a linear recurrence,
evaluated in sub-blocks of L steps as a lower-triangular Toeplitz product (one BLAS call)
plus a carry. Work is chunked so the arrays stay in cache. ``adapt_batch`` equals
``adaptation.adapt_reference`` to rounding (the tests hold it to 1e-9).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from rina_logs.errors import ConfigError, SchemaError
from rina_logs.models.adaptation import AdaptationConfig, FloatArray, adapt_kalman, solve_mstar_one

CHUNK_BLOCKS = 1024  # M updates per chunk: keeps every intermediate array in L2 cache
SUB = 32  # sub-block length of the Toeplitz form of the β recurrence
CHOL_MAX = 8  # systems up to this size use the vectorised Cholesky, larger ones LAPACK


@dataclass
class AdaptationResult:
    """What a replay of the adaptation law produced over a log."""

    yhat: FloatArray  # (N, J) predicted residual, zero before the first update
    active: np.ndarray  # (N,) bool: an M was in use at this step
    n_updates: int = 0
    n_clipped: int = 0
    method: dict[str, object] = field(default_factory=dict)


def spd_solve_batch(G: FloatArray, R: FloatArray) -> FloatArray:
    """Return X with G[n] X[n] = R[n] for a batch of symmetric positive definite G (n, d, d), R (n, d, J)."""
    d = G.shape[1]
    if d > CHOL_MAX:
        try:
            return np.asarray(np.linalg.solve(G, R), dtype=np.float64)
        except np.linalg.LinAlgError as err:
            raise ConfigError(f"M* solve singular ({d}x{d} system); use ridge > 0") from err
    # Batch on the last axis: each operation below is one pass over contiguous vectors.
    Gt = np.ascontiguousarray(G.transpose(1, 2, 0))
    Rt = np.ascontiguousarray(R.transpose(1, 2, 0))
    L: list[list[FloatArray]] = [[] for _ in range(d)]
    inv_diag: list[FloatArray] = []
    for i in range(d):
        for j in range(i + 1):
            s = Gt[i, j].copy()
            for k in range(j):
                s -= L[i][k] * L[j][k]
            if i == j:
                if not np.all(s > 0):
                    raise ConfigError(f"M* solve singular ({d}x{d} system not positive definite); use ridge > 0")
                inv_diag.append(1.0 / np.sqrt(s))
                L[i].append(1.0 / inv_diag[i])
            else:
                L[i].append(s * inv_diag[j])
    w: list[FloatArray] = []
    for i in range(d):
        acc = Rt[i].copy()
        for k in range(i):
            acc -= L[i][k] * w[k]
        w.append(acc * inv_diag[i])
    x: list[FloatArray] = [w[0]] * d
    for i in reversed(range(d)):
        acc = w[i].copy()
        for k in range(i + 1, d):
            acc -= L[k][i] * x[k]
        x[i] = acc * inv_diag[i]
    return np.ascontiguousarray(np.stack(x).transpose(2, 0, 1))


def solve_mstar_batch(Zw: FloatArray, Yw: FloatArray, ridge: float, out: FloatArray | None = None) -> FloatArray:
    """Return M* (n, B, J) for windows Zw (n, W, B), Yw (n, W, J); dual form when W < B (into ``out`` if given)."""
    n, W, B = Zw.shape
    if W < B:
        G = Zw @ Zw.transpose(0, 2, 1)
        if ridge:
            G[:, np.arange(W), np.arange(W)] += ridge
        target = np.empty((n, B, Yw.shape[2])) if out is None else out
        return np.matmul(Zw.transpose(0, 2, 1), spd_solve_batch(G, Yw), out=target)
    Zt = Zw.transpose(0, 2, 1)
    G = Zt @ Zw
    if ridge:
        G[:, np.arange(B), np.arange(B)] += ridge
    return spd_solve_batch(G, Zt @ Yw)


def clip_frobenius_batch(M: FloatArray, gamma: float) -> int:
    """Rescale each M[n] in place to Frobenius norm γ where it exceeds γ; return how many were."""
    if not np.isfinite(gamma):
        return 0
    norm = np.sqrt(np.einsum("nbj,nbj->n", M, M))
    over = norm > gamma
    if over.any():
        M[over] *= (gamma / norm[over])[:, None, None]
    return int(np.count_nonzero(over))


def _lower_toeplitz(n: int, scale: float, a: float, shift: int) -> FloatArray:
    """Return the (n, n) matrix scale·a^(i−j−shift) for i − j ≥ shift, else 0."""
    i = np.arange(n)
    lag = i[:, None] - i[None, :] - shift
    return np.where(lag >= 0, scale * a ** np.clip(lag, 0, None), 0.0)


def blend_recurrence(X: FloatArray, beta: float, prev: FloatArray | None, work: FloatArray | None = None) -> FloatArray:
    """Return M_k = β X_k + (1 − β) M_{k−1} for k = 0..n−1 (X: (n, D)); M_{−1} = prev, or X_0 when None."""
    n, D = X.shape
    if prev is None:
        prev = X[0]  # the first update takes M = M*: (1 − β)·M* + β·M* = M*
    if beta == 1.0:
        return X.copy()
    a = 1.0 - beta
    m = -(-n // SUB)
    if n == m * SUB:
        Xp = X
    else:
        Xp = np.zeros((m * SUB, D))
        Xp[:n] = X
    # inside each sub-block of SUB steps: the zero-carry solution, one Toeplitz product
    local = np.matmul(_lower_toeplitz(SUB, beta, a, 0), Xp.reshape(m, SUB, D),
                      out=None if work is None else work[: m * SUB].reshape(m, SUB, D))  # fmt: skip
    # the carry into sub-block s: a^(SUB·s)·prev + Σ_{u<s} a^(SUB·(s−1−u))·(end of sub-block u)
    aL = a**SUB
    carries = _lower_toeplitz(m, 1.0, aL, 1) @ local[:, -1, :] + (aL ** np.arange(m))[:, None] * prev[None, :]
    local += (a ** np.arange(1, SUB + 1))[None, :, None] * carries[:, None, :]
    return local.reshape(m * SUB, D)[:n]


def adapt_batch(
    Z: FloatArray, Y: FloatArray, config: AdaptationConfig, m0: FloatArray | None = None
) -> AdaptationResult:
    """Return Algorithm 2's ŷ over a whole log (Z: (N, B) basis, Y: (N, J) residuals), causal and vectorised."""
    Z = np.ascontiguousarray(Z, dtype=np.float64)
    Y = np.ascontiguousarray(Y, dtype=np.float64)
    if Z.ndim != 2 or Y.ndim != 2 or Z.shape[0] != Y.shape[0]:
        raise SchemaError(f"adaptation needs Z (N, B) and Y (N, J) of equal N, got {Z.shape} and {Y.shape}")
    N, B = Z.shape
    J = Y.shape[1]
    config.check_solvable(B)
    method: dict[str, object] = dict(config.describe(B))
    if config.law == "kalman":
        yhat = adapt_kalman(Z, Y, config, m0)
        active = np.zeros(N, dtype=bool)
        active[config.K :] = True
        if m0 is not None:
            active[:] = True
        return AdaptationResult(yhat, active, n_updates=max(0, (N - 1) // config.K), method=method)
    K, W = config.K, config.W
    n_up = max(0, (N - 1) // K)  # updates happen at t = K, 2K, … ≤ N − 1
    yhat = np.zeros((N, J))
    active = np.zeros(N, dtype=bool)
    if m0 is not None:
        m0a = np.array(m0, dtype=np.float64).reshape(B, J)
        yhat[:K] = Z[:K] @ m0a
        active[:] = True
    if n_up == 0:
        return AdaptationResult(yhat, active, method=method)
    active[K:] = True
    prev: FloatArray | None = None if m0 is None else m0a.reshape(-1)
    n_clipped = 0
    # work buffers reused by every chunk: fresh large temporaries would each be page-faulted in again
    work_mstar = np.empty((CHUNK_BLOCKS, B, J))
    work_blend = np.empty((-(-CHUNK_BLOCKS // SUB) * SUB, B * J))
    for s in range(0, n_up, CHUNK_BLOCKS):
        e = min(n_up, s + CHUNK_BLOCKS)
        m_star = _solve_chunk(Z, Y, s, e, K, W, config.ridge, work_mstar[: e - s])
        n_clipped += clip_frobenius_batch(m_star, config.gamma)
        M = blend_recurrence(m_star.reshape(e - s, B * J), config.beta, prev, work_blend)
        prev = M[-1].copy()  # M lives in the reused work buffer
        Mb = M.reshape(e - s, B, J)
        lo = (s + 1) * K
        hi = min(N, (e + 1) * K)
        full = (hi - lo) // K
        rows = Z[lo : lo + full * K].reshape(full, K, B)
        np.matmul(rows, Mb[:full], out=yhat[lo : lo + full * K].reshape(full, K, J))
        if lo + full * K < hi:  # the log ends inside the last block
            yhat[lo + full * K : hi] = Z[lo + full * K : hi] @ Mb[full]
    return AdaptationResult(yhat, active, n_updates=n_up, n_clipped=n_clipped, method=method)


def _solve_chunk(
    Z: FloatArray, Y: FloatArray, s: int, e: int, K: int, W: int, ridge: float, out: FloatArray
) -> FloatArray:
    """Return M* of updates s..e−1; the first few, whose window reaches before t = 0, are solved one by one."""
    first_full = -(-W // K) - 1  # update index from which the window t−W..t−1 starts at t ≥ 0
    lo = max(s, min(e, first_full))
    parts = [solve_mstar_one(Z[: (k + 1) * K], Y[: (k + 1) * K], ridge)[None] for k in range(s, lo)]
    if not parts:
        Zw, Yw = _windows(Z, Y, s, e, K, W)
        return solve_mstar_batch(Zw, Yw, ridge, out if Z.shape[1] > W else None)
    if lo < e:
        Zw, Yw = _windows(Z, Y, lo, e, K, W)
        parts.append(solve_mstar_batch(Zw, Yw, ridge))
    return np.concatenate(parts)


def _windows(Z: FloatArray, Y: FloatArray, s: int, e: int, K: int, W: int) -> tuple[FloatArray, FloatArray]:
    """Return the solve windows of updates s..e−1 (update k at t = (k+1)K uses rows t−W..t−1)."""
    if W == K:
        return Z[s * K : e * K].reshape(e - s, K, -1), Y[s * K : e * K].reshape(e - s, K, -1)
    idx = ((np.arange(s, e) + 1) * K - W)[:, None] + np.arange(W)[None, :]
    return Z[idx], Y[idx]
