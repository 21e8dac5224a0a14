"""IMU mounting tilt: the fixed roll and pitch between the IMU's frame and the legs' (trunk) frame, from the log.

An IMU glued a few degrees off the trunk reads gyro and specific force in its own frame, and an attitude taken from
it (the IMU's own quaternion, or gyro + gravity) is the IMU's, not the trunk's. Gravity compensation is still right
in that frame (the specific force and the attitude are tilted together), but everything the legs measure is
rotated by the tilt when put into the world: leg odometry gets a vertical component ``θ v`` (3° at 0.5 m/s:
26 mm/s), the feet appear on a tilted plane, and the attitude handed to the dynamics tilts gravity in the trunk
frame by the same angle.

What tells the tilt apart (the estimator fits it; :mod:`rina_logs.diagnose.kinematic` judges it held out):

- **The stance feet's plane.** On flat ground the planted feet's contact points share one height, so the trunk's
  up direction is normal to every pair ``d = r_i − r_j`` of them. With ``u = R_imuᵀ e_z`` (up, IMU frame) and the
  tilt ``R_m ≈ I + [δ]×`` (trunk from IMU), flatness is ``(R_m u) · d = 0``, i.e. ``δ · (u × d) = −u · d``:
  linear in δ, one row per pair of trusted stance feet per sample, standing or walking. A trot's two diagonals give
  two directions, so roll and pitch are both observable; yaw is not (``u × d`` is horizontal) and is not fitted.
  This is the information standing periods carry (walking only adds samples); leg-vs-IMU *velocity* consistency
  would need horizontal speed to see pitch, and lateral speed for roll, so it is not used for the fit.
- **Not the accelerometer bias.** A horizontal accelerometer bias ``b`` tilts an attitude held to gravity by
  ``b / g`` (the attitude filter aligns the biased specific force with gravity), a body-fixed misalignment the
  feet's plane sees exactly like a tilt; the two differ only by ``δ × a`` in the gravity-compensated acceleration
  (3 % of the walking accelerations at 2°), below the noise. So the fitted δ is the misalignment between the
  IMU's gravity and the legs' ground plane, whatever its cause, and correcting it is right in both cases; the
  leg/IMU velocity fit (:mod:`.calibration`) then fits the remaining bias in the corrected frame.
- **Not a sloped floor** only where the robot turns: a slope is fixed in the world, a tilt in the body. The fit
  assumes flat ground, as the filter's foot-height measurement already does.

A tilt is applied only when it is large enough to matter (MIN_TILT_RAD), at least three cluster-robust standard
deviations from zero, and lowers the leave-one-window-out plane residual by MIN_CV_GAIN: each window is predicted
by the fit of the other windows (a single stretch of uneven ground does not pass). Windows are clusters because
samples within a stance are correlated. Like the gyro bias, the tilt is fitted over the whole log and the causal
filter is fed the rotated readings too: it is a fixed property of the robot's build, which a filter running on the
robot would take from an earlier calibration log, not learn online (so the causal figures are not strictly causal
in the tilt).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from rina_logs.orientation import mount_rotation
from rina_logs.run import JSONValue

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]

#: below 0.25° a tilt moves leg odometry by < 2 mm/s at 0.5 m/s and gravity by 0.04 m/s²: not worth a state
MIN_TILT_RAD = np.deg2rad(0.25)
#: the tilt must lower the leave-one-window-out residual sum of squares of the feet's plane by this share
MIN_CV_GAIN = 0.05
WINDOW_S = 2.0
__all__ = ["MIN_TILT_RAD", "MountFit", "fit_mount_tilt", "mount_rotation", "plane_rows"]
PAIRS = tuple((i, j) for i in range(4) for j in range(i + 1, 4))


@dataclass(frozen=True)
class MountFit:
    """The fitted tilt (roll, pitch; rad) with cluster-robust std, residuals, and whether it is applied."""

    tilt: FloatArray  # (2,) roll, pitch, rad: trunk-from-IMU rotation R_x(roll) R_y(pitch)
    tilt_std: FloatArray  # (2,)
    rows: int
    windows: int
    residual_rms: float  # m, feet's plane residual after the fit
    residual_rms_untilted: float  # m, with no tilt
    cv_rss: float
    cv_rss_untilted: float

    @property
    def significant(self) -> bool:
        """Return whether the tilt is large enough (MIN_TILT_RAD) and three standard deviations from zero."""
        return bool(np.hypot(*self.tilt) >= MIN_TILT_RAD and np.any(np.abs(self.tilt) > 3 * self.tilt_std))

    @property
    def predicts(self) -> bool:
        """Return whether the tilt lowers the held-out (leave-one-window-out) residual by at least MIN_CV_GAIN."""
        return bool(np.isfinite(self.cv_rss) and self.cv_rss <= (1.0 - MIN_CV_GAIN) * self.cv_rss_untilted)

    @property
    def applied(self) -> bool:
        """Return whether the estimator applies the tilt."""
        return self.significant and self.predicts

    def rotation(self) -> FloatArray:
        """Return the trunk-from-IMU rotation (3, 3) of the tilt (identity when not applied)."""
        return mount_rotation(*self.tilt) if self.applied else np.eye(3)

    def to_json(self) -> dict[str, JSONValue]:
        """Return the fit for the Run's metadata (degrees)."""
        deg = np.rad2deg
        return {"imu_tilt_deg": [round(float(v), 4) for v in deg(self.tilt)],
                "imu_tilt_std_deg": [round(float(v), 4) for v in deg(self.tilt_std)],
                "imu_tilt_applied": self.applied, "imu_tilt_rows": self.rows,
                "imu_tilt_plane_rms_m": [round(self.residual_rms_untilted, 6), round(self.residual_rms, 6)],
                "imu_tilt_cv_gain": round(1.0 - self.cv_rss / self.cv_rss_untilted, 4)
                    if np.isfinite(self.cv_rss) and self.cv_rss_untilted > 0 else None}  # fmt: skip


def plane_rows(up: FloatArray, feet: FloatArray, planted: BoolArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Return the flat-ground rows: X (M, 2) = (u × d)_{x,y}, y (M,) = −u · d per pair of planted feet, each row's
    sample (M,).

    ``up`` (N, 3) the up direction in the IMU frame, ``feet`` (N, 4, 3) contact points in the trunk frame,
    ``planted`` (N, 4) which feet are trusted on the ground.
    """
    xs, ys, at = [], [], []
    for i, j in PAIRS:
        sel = np.flatnonzero(planted[:, i] & planted[:, j])
        if sel.size == 0:
            continue
        d = feet[sel, i] - feet[sel, j]
        u = up[sel]
        xs.append(np.cross(u, d)[:, :2])
        ys.append(-np.einsum("ni,ni->n", u, d))
        at.append(sel.astype(np.float64))
    if not xs:
        return np.zeros((0, 2)), np.zeros(0), np.zeros(0)
    return np.concatenate(xs), np.concatenate(ys), np.concatenate(at)


def _solve(x: FloatArray, y: FloatArray, groups: npt.NDArray[np.int64], nwin: int) -> tuple[FloatArray, ...]:
    """Return θ (2,), its cluster-robust std (2,), and the leave-one-window-out residual sums of squares (fit, 0)."""
    a_w = np.zeros((nwin, 2, 2))
    g_w = np.zeros((nwin, 2))
    np.add.at(a_w, groups, x[:, :, None] * x[:, None, :])
    np.add.at(g_w, groups, x * y[:, None])
    yy_w = np.bincount(groups, weights=y * y, minlength=nwin).astype(np.float64)
    hess = a_w.sum(axis=0) + 1e-9 * np.eye(2)
    theta = np.linalg.solve(hess, g_w.sum(axis=0))
    u = g_w - a_w @ theta  # per-window scores
    used = int(np.count_nonzero(a_w[:, 0, 0] + a_w[:, 1, 1] > 0))
    h_inv = np.linalg.inv(hess)
    cov = h_inv @ (u.T @ u) @ h_inv * (used / max(used - 1, 1))
    std = np.sqrt(np.maximum(np.diag(cov), 0.0)) if used >= 3 else np.full(2, np.inf)
    # leave one window out: the fit of the other windows predicts it
    loo = np.linalg.solve(hess[None] - a_w, (g_w.sum(axis=0)[None] - g_w)[..., None])[..., 0]
    rss = yy_w - 2 * np.einsum("wi,wi->w", loo, g_w) + np.einsum("wi,wij,wj->w", loo, a_w, loo)
    return theta, std, np.array([float(np.sum(rss)) if used >= 3 else np.nan, float(np.sum(yy_w))])


def fit_mount_tilt(rot_imu: FloatArray, feet: FloatArray, planted: BoolArray, dt: float,
                   window_s: float = WINDOW_S) -> MountFit:  # fmt: skip
    """Return the IMU mounting tilt that puts the planted feet on one level plane (whole log, see the module).

    ``rot_imu`` (N, 3, 3) world-from-IMU attitude, ``feet`` (N, 4, 3) contact points in the trunk frame,
    ``planted`` (N, 4) trusted stance feet (not slipping). Two Gauss–Newton steps (the rows are linearised about the
    current tilt; the second step leaves < 1e-4 rad at 5°).
    """
    n = rot_imu.shape[0]
    window = max(16, round(window_s / dt))
    nwin = int((n - 1) // window) + 1
    tilt = np.zeros(2)
    up0 = rot_imu[:, 2, :]  # R_imuᵀ e_z: the third row
    x0, y0, at0 = plane_rows(up0, feet, planted)
    groups = (at0 // window).astype(np.int64)
    std = np.full(2, np.inf)
    for _ in range(2):
        up = up0 @ mount_rotation(*tilt).T  # R_m u per sample
        x, y, at = plane_rows(up, feet, planted)
        if y.size < 16:
            break
        step, std, _ = _solve(x, y, (at // window).astype(np.int64), nwin)
        tilt = tilt + step
    # held out: each window predicted by the fit of the others (rows about zero tilt) against no tilt at all
    cv = _solve(x0, y0, groups, nwin)[2] if y0.size >= 16 else np.array([np.nan, np.nan])
    up = up0 @ mount_rotation(*tilt).T
    y1 = plane_rows(up, feet, planted)[1]
    rms0 = float(np.sqrt(np.mean(y0**2))) if y0.size else float("nan")
    rms1 = float(np.sqrt(np.mean(y1**2))) if y1.size else float("nan")
    wins = int(np.unique(groups).size) if groups.size else 0
    return MountFit(tilt=tilt, tilt_std=std, rows=int(y0.size), windows=wins, residual_rms=rms1,
                    residual_rms_untilted=rms0, cv_rss=float(cv[0]), cv_rss_untilted=float(cv[1]))  # fmt: skip
