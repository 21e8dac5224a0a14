"""Metrics for replays: residual prediction RMSE, the share of the residual removed, recovery time."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from rina_logs.errors import ConfigError
from rina_logs.models.adaptation import FloatArray
from rina_logs.run import JSONValue


def rmse(a: FloatArray, axis: int | None = 0) -> FloatArray:
    """Return the root mean square of ``a`` along ``axis`` (all entries when None)."""
    return np.asarray(np.sqrt(np.mean(np.square(a), axis=axis)), dtype=np.float64)


def residual_metrics(y: FloatArray, yhat: FloatArray, joints: Sequence[str]) -> dict[str, JSONValue]:
    """Return per-joint and overall RMSE of y − ŷ, and the share removed 1 − RMSE(y − ŷ)/RMSE(y)."""
    err = y - yhat
    per_joint = rmse(err)
    base = rmse(y)
    total, total_base = float(rmse(err, None)), float(rmse(y, None))
    share = [float(1.0 - e / b) if b > 0 else 0.0 for e, b in zip(per_joint, base, strict=True)]
    return {
        "rmse": total,
        "rmse_zero": total_base,
        "share_removed": float(1.0 - total / total_base) if total_base > 0 else 0.0,
        "rmse_per_joint": {j: float(v) for j, v in zip(joints, per_joint, strict=True)},
        "share_removed_per_joint": dict(zip(joints, share, strict=True)),
    }


def rolling_rmse(err: FloatArray, window: int) -> FloatArray:
    """Return the trailing RMSE over ``window`` samples of the row norms of ``err`` (N, J), per sample."""
    if window < 1:
        raise ConfigError(f"rolling window must be >= 1 sample, got {window}")
    sq = np.sum(np.square(err), axis=1) / err.shape[1]
    c = np.concatenate([[0.0], np.cumsum(sq)])
    idx = np.arange(1, len(sq) + 1)
    lo = np.maximum(0, idx - window)
    return np.asarray(np.sqrt((c[idx] - c[lo]) / (idx - lo)), dtype=np.float64)


def recovery_time(
    t: FloatArray,
    err: FloatArray,
    t_change: float,
    *,
    window_s: float = 0.1,
    tol: float = 0.2,
    steady_s: float = 1.0,
) -> dict[str, JSONValue]:
    """Return the time after ``t_change`` until the rolling error stays within (1 + tol)× its steady state.

    The steady state is the mean rolling RMSE over the last ``steady_s`` seconds of the log;
    the recovery instant is the last time the rolling error was above the bound (so it stays
    inside afterwards). None when the log ends before it settles.
    """
    dt = float(np.median(np.diff(t)))
    roll = rolling_rmse(err, max(1, round(window_s / dt)))
    tail = t >= t[-1] - steady_s
    after = t >= t_change
    if not after.any() or tail.sum() < 2 or t[-1] - steady_s <= t_change:
        raise ConfigError(f"the log ({t[-1]:.2f} s) leaves no steady state after the change at {t_change:.2f} s")
    steady = float(np.mean(roll[tail]))
    bound = (1.0 + tol) * steady
    peak = float(np.max(roll[after]))
    outside = np.flatnonzero(after & ~tail & (roll > bound))
    recovered = 0.0 if outside.size == 0 else float(t[outside[-1]] + dt - t_change)
    return {"recovery_s": recovered, "steady_rmse": steady, "peak_rmse": peak, "bound": bound,
            "window_s": window_s, "tol": tol}  # fmt: skip
