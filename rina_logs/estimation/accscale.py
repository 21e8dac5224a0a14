"""Accelerometer scale from gravity: the gravity-axis gain the log itself shows, and why x / y are not fitted.

A walking robot's trunk stays near level and returns to where it started vertically, so over a window of ``T``
seconds the world-vertical specific force the IMU reports averages to ``s_z g + Δv_z / T`` (``Δv_z`` the vertical
velocity change over the window, a few mm/s, so ≈ 0 for windows of seconds). The z (gravity-axis) scale ``s_z`` is
therefore observable from every window, standing or walking: ``s_z = mean((R f)_z) / g`` per window, combined over
the windows with a cluster-robust spread (samples inside a window are correlated through the gait).

What it cannot tell apart, and what it does not fit:

- **A z offset reads the same.** ``s_z g + b_z`` is all gravity sees; separating the two needs vertical
  accelerations of the order of g (``(s_z − 1) a_z`` against ``b_z``): a trot's bounce (< 2 m/s²) leaves the
  difference below the noise. The fitted value is the gravity-axis gain, ``1 + b_z / g`` for a pure offset; the
  Run's metadata and the diagnosis say so. Correcting either is the same correction for the velocity.
- **x / y scales need the trunk's x / y axes to see gravity** (roll or pitch of tens of degrees) or sustained
  horizontal accelerations known from elsewhere. They are reported as not observable when the gravity direction in
  the IMU frame varies by less than MIN_XY_SPREAD on that axis (a walking robot: a few degrees), never as a value.

Applied (the estimator divides the z reading by it) only when it is large enough to matter (MIN_SCALE_EFFECT),
three standard deviations from 1, and predicts held-out windows: each window's mean predicted by the fit of the
other windows lowers the leave-one-window-out residual sum of squares by MIN_CV_GAIN against ``s_z = 1``. The
smoother gets the corrected readings; the causal filter keeps the recorded ones and its own causal bias track
learns the gravity-axis offset online (a whole-log scale would be knowledge from the future).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from rina_logs.run import JSONValue

FloatArray = npt.NDArray[np.float64]
GRAVITY = 9.81
#: below 0.2 % the gravity-axis gain moves gravity by 0.02 m/s², the accelerometer-bias floor of the filter
MIN_SCALE_EFFECT = 0.002
MIN_CV_GAIN = 0.05
#: an x / y scale is observable only where gravity's share on that IMU axis spreads by at least this (std of u_x)
MIN_XY_SPREAD = 0.2
WINDOW_S = 2.0
__all__ = ["AccScaleFit", "fit_acc_scale", "window_means"]


@dataclass(frozen=True)
class AccScaleFit:
    """The gravity-axis accelerometer scale with its cluster-robust std, the held-out test, and the x / y note."""

    scale_z: float
    scale_z_std: float
    windows: int
    cv_rss: float  # leave-one-window-out residual sum of squares of the window means (m/s²)², fitted
    cv_rss_nominal: float  # the same with s_z = 1
    xy_spread: tuple[float, float]  # std of gravity's share on the IMU's x, y axes

    @property
    def significant(self) -> bool:
        """Return whether the scale is off 1 by at least MIN_SCALE_EFFECT and three standard deviations."""
        return bool(abs(self.scale_z - 1.0) >= max(MIN_SCALE_EFFECT, 3 * self.scale_z_std))

    @property
    def predicts(self) -> bool:
        """Return whether the scale lowers the held-out window residual by at least MIN_CV_GAIN."""
        return bool(np.isfinite(self.cv_rss) and self.cv_rss <= (1.0 - MIN_CV_GAIN) * self.cv_rss_nominal)

    @property
    def applied(self) -> float:
        """Return the z scale the estimator divides by: the fit where significant and predictive, else 1."""
        return self.scale_z if self.significant and self.predicts else 1.0

    def note(self) -> str:
        """Return what the fit can and cannot tell (the z offset ambiguity, the x / y observability)."""
        xy = [f"{a} {'observable, not implemented' if s >= MIN_XY_SPREAD else 'not observable'} "
              f"(gravity share std {s:.3f})"
              for a, s in zip("xy", self.xy_spread, strict=True)]  # fmt: skip
        return ("z: gravity-axis gain from the mean vertical specific force (a z offset b reads as 1 + b/g); "
                f"x/y scales not fitted: {', '.join(xy)}")  # fmt: skip

    def to_json(self) -> dict[str, JSONValue]:
        """Return the fit for the Run's metadata."""
        return {"acc_scale_z": round(self.scale_z, 6), "acc_scale_z_std":
                    round(self.scale_z_std, 6) if np.isfinite(self.scale_z_std) else None,
                "acc_scale_z_applied": round(self.applied, 6), "acc_scale_windows": self.windows,
                "acc_scale_cv_gain": round(1.0 - self.cv_rss / self.cv_rss_nominal, 4)
                    if np.isfinite(self.cv_rss) and self.cv_rss_nominal > 0 else None,
                "acc_scale_note": self.note()}  # fmt: skip


def window_means(rot: FloatArray, f_imu: FloatArray, dt: float, window_s: float = WINDOW_S,
                 keep: npt.NDArray[np.bool_] | None = None) -> tuple[FloatArray, FloatArray]:  # fmt: skip
    """Return per window the mean world-vertical specific force (W,) and its sample count (W,).

    ``rot`` (N, 3, 3) world-from-IMU attitude, ``f_imu`` (N, 3) specific force in the IMU frame; ``keep`` (N,)
    the samples that count (all by default). Windows with no sample have count 0.
    """
    n = f_imu.shape[0]
    fz = np.einsum("nj,nj->n", rot[:, 2, :], f_imu)
    ok = np.isfinite(fz) & (np.ones(n, dtype=bool) if keep is None else keep)
    width = max(16, round(window_s / dt))
    group = np.arange(n) // width
    count = np.bincount(group[ok], minlength=int(group[-1]) + 1 if n else 0).astype(np.float64)
    total = np.bincount(group[ok], weights=fz[ok], minlength=count.size)
    return np.asarray(total / np.maximum(count, 1.0), dtype=np.float64), count


def fit_acc_scale(rot: FloatArray, f_imu: FloatArray, dt: float, window_s: float = WINDOW_S,
                  keep: npt.NDArray[np.bool_] | None = None) -> AccScaleFit:  # fmt: skip
    """Return the gravity-axis scale that makes each window's mean vertical specific force g (see the module)."""
    means, count = window_means(rot, f_imu, dt, window_s, keep)
    # short windows (the log's last partial one) speak less: weights by their samples, relative to the full width
    w = count / max(float(count.max(initial=0.0)), 1.0)
    used = w > 0.25
    m, w = means[used], w[used]
    ratio = m / GRAVITY
    nwin = int(m.size)
    if nwin < 3:
        return AccScaleFit(1.0, float("inf"), nwin, float("nan"), float("nan"), (0.0, 0.0))
    s = float(np.sum(w * ratio) / np.sum(w))
    # cluster-robust (one cluster per window) spread of the weighted mean
    std = float(np.sqrt(np.sum(w**2 * (ratio - s) ** 2) / np.sum(w) ** 2 * nwin / (nwin - 1)))
    loo = (np.sum(w * ratio) - w * ratio) / (np.sum(w) - w)  # each window predicted by the others
    cv = float(np.sum(w * (m - loo * GRAVITY) ** 2))
    cv0 = float(np.sum(w * (m - GRAVITY) ** 2))
    up = rot[:, 2, :]  # gravity's direction in the IMU frame
    spread = tuple(float(np.nanstd(up[:, i])) for i in range(2))
    return AccScaleFit(s, std, nwin, cv, cv0, (spread[0], spread[1]))
