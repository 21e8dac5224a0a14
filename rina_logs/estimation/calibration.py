"""Sensor and kinematic calibration learned from the log itself: leg-odometry scale, accelerometer and gyro biases.

Leg odometry on a real robot under- or over-reads: feet roll, calves are not the model's length, feet slip. The IMU
sees the same base velocity through another path: its gravity-compensated specific force integrates to the
velocity *changes*, independently of the legs. So over a window of the log, with a per-window unknown start
velocity ``c``, a leg-odometry velocity scale ``s`` and a body-frame accelerometer bias ``b``::

    s · v_leg(t) = c + ∫ (R (f − b) − g) dt           (world frame, every stance sample t of the window)

Written with ``k = 1/s`` and ``β = k b`` this is linear, ``v_leg = c + k V(t) − B(t) β`` with ``V = ∫ (R f − g)``
and ``B = ∫ R``, and it puts the noisy leg odometry on the left (a noisy regressor would bias ``k`` toward zero).
Eliminating ``c`` per window and axis (demeaning) leaves a least-squares problem in four unknowns over the whole
log; the starts, stops, reversals and turns of a log are what make it well-posed (on a constant-speed straight
line only the prior speaks). Uncertainty: a cluster-robust (per-window sandwich) covariance, since samples within a
window are correlated through the gait. The causal filter gets the same states from the same normal equations
accumulated over the windows completed so far (recursive least squares), starting from the prior.

Why one global scale and not one per leg: in a trot the diagonal legs are in stance together, so the base velocity
the IMU can check is always a pair's joint reading; per-leg scales inside a pair are not separable from the IMU,
and the two pairs' scales (the same on a robot with four equal legs) only weakly. A global scale is what the data
tell apart; :mod:`rina_logs.diagnose.kinematic` reports a per-pair fit as a check.

Which samples speak: each foot counts as the filter weighs it (:func:`rina_logs.estimation.slip.filter_weights`:
a touching-down foot almost not at all) and slipping stance feet not at all. When a scale is applied: it must be a
real effect (MIN_SCALE_EFFECT, 3 cluster-robust std) and predict windows it was not fitted on (leave-one-window-out
residual at least MIN_CV_GAIN below the fit with the scale held at 1), so a scale that only explains the log on
average does not pass. The causal track chooses among nominal, bias-only and scale + bias by the same kind of
evidence, causally (each window predicted by the fit of the windows before it).

Accelerometer scale is not fitted here: at the accelerations of walking (< 2 m/s²) it is indistinguishable from the
bias on the gravity axis and below the noise on the others. The gravity-axis gain (scale and z offset together) is
fitted before this fit from the mean vertical specific force (:mod:`.accscale`) and divided out when it passes its
held-out test, so the bias fitted here is what remains. Gyro bias: the mean rate over standing still (all feet down,
joints still), else the difference between the gyro and the IMU's own orientation over short windows.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from rina_logs.run import JSONValue

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]
GRAVITY = 9.81

#: prior of the fit: leg scale 1 ± PRIOR_SCALE_STD, accelerometer bias 0 ± PRIOR_BIAS_STD (m/s²)
PRIOR_SCALE_STD = 0.1
PRIOR_BIAS_STD = 0.5
#: the fit is applied only where it is a real effect: a scale at least this far from 1 and 3 std from it (below
#: 1 % a 0.5 m/s trot changes by < 5 mm/s, the noise of the fit itself), a bias component at least this large
#: and 3 std from 0; otherwise the nominal value stays (a clean log is estimated as without the states)
MIN_SCALE_EFFECT = 0.01
MIN_BIAS_EFFECT = 0.02  # m/s²
#: ... and only where it predicts windows it was not fitted on: the leave-one-window-out residual sum of squares
#: with the scale must be at least this share below the one with the scale held at 1
MIN_CV_GAIN = 0.05
#: ... and not before this many windows with data (a cluster-robust spread needs several clusters)
MIN_CAUSAL_WINDOWS = 3
#: ... and a causal model is taken up only after it has predicted this many windows better than the simpler ones
MIN_PREDICTED_WINDOWS = 2
#: the causal filter takes the fit up once its scale / bias standard deviations are below these
CAUSAL_SCALE_STD = 0.005
CAUSAL_BIAS_STD = 0.02
#: disagreement of gait-averaged leg odometry and IMU velocity the normal equations are weighted with, m/s; each
#: gait-averaged sample counts as dt / smooth_s of an independent one (they overlap), which sets the prior's weight
LEG_NOISE = 0.02


@dataclass
class LegImuFit:
    """Leg-odometry scale and accelerometer bias (body frame) with their standard deviations, and the causal track."""

    scale: float
    scale_std: float
    acc_bias: FloatArray  # (3,)
    acc_bias_std: FloatArray  # (3,)
    windows: int
    residual_rms: float  # m/s, leg odometry minus the fitted IMU velocity, after the fit
    residual_rms_unscaled: float  # m/s, the same with scale 1 and no bias (start velocities refitted)
    cv_rss: float = float("nan")  # leave-one-window-out residual sum of squares, joint fit
    cv_rss_unscaled: float = float("nan")  # the same with the scale held at 1
    causal_scale: FloatArray = field(default_factory=lambda: np.ones(0))  # (N,) the value known at each sample
    causal_bias: FloatArray = field(default_factory=lambda: np.zeros((0, 3)))  # (N, 3)

    @property
    def applied_scale(self) -> float:
        """Return the scale the filter uses: the fit where significant (see MIN_SCALE_EFFECT), else 1."""
        big = abs(self.scale - 1.0) >= max(MIN_SCALE_EFFECT, 3 * self.scale_std)
        return self.scale if big and self.scale_predicts else 1.0

    @property
    def scale_predicts(self) -> bool:
        """Return whether the scale lowers the held-out (leave-one-window-out) residual by at least MIN_CV_GAIN."""
        return bool(self.cv_rss <= (1.0 - MIN_CV_GAIN) * self.cv_rss_unscaled)

    @property
    def applied_bias(self) -> FloatArray:
        """Return the accelerometer bias the filter uses: significant components (see MIN_BIAS_EFFECT), else 0."""
        keep = np.abs(self.acc_bias) >= np.maximum(MIN_BIAS_EFFECT, 3 * self.acc_bias_std)
        return np.where(keep, self.acc_bias, 0.0)

    def applied_causal(self) -> tuple[FloatArray, FloatArray]:
        """Return the causal scale (N,) and bias (N, 3) with the same significance rule on their magnitude."""
        s = np.where(np.abs(self.causal_scale - 1.0) >= MIN_SCALE_EFFECT, self.causal_scale, 1.0)
        b = np.where(np.abs(self.causal_bias) >= MIN_BIAS_EFFECT, self.causal_bias, 0.0)
        return s, b

    def to_json(self) -> dict[str, JSONValue]:
        """Return the fit for the Run's metadata."""
        return {"leg_scale": round(self.scale, 6), "leg_scale_std": round(self.scale_std, 6),
                "leg_scale_applied": round(self.applied_scale, 6),
                "acc_bias_applied": [round(float(v), 6) for v in self.applied_bias],
                "acc_bias": [round(float(v), 6) for v in self.acc_bias],
                "acc_bias_std": [round(float(v), 6) for v in self.acc_bias_std], "windows": self.windows,
                "leg_imu_residual_rms": round(self.residual_rms, 6),
                "leg_imu_residual_rms_uncalibrated": round(self.residual_rms_unscaled, 6),
                "leg_scale_cv_gain": round(1.0 - self.cv_rss / self.cv_rss_unscaled, 4)
                    if np.isfinite(self.cv_rss) and self.cv_rss_unscaled > 0 else None,
                "causal_final_leg_scale":
                    round(float(self.causal_scale[-1]), 6) if self.causal_scale.size else None}  # fmt: skip


def leg_velocity(foot_vel: FloatArray, trust: FloatArray) -> tuple[FloatArray, BoolArray]:
    """Return the trust-weighted base velocity the planted feet imply (N, 3) and where any foot is trusted (N,)."""
    wsum = trust.sum(axis=1)
    ok = wsum > 0.5
    v = np.einsum("nl,nla->na", trust, foot_vel) / np.where(ok, wsum, 1.0)[:, None]
    return np.asarray(v, dtype=np.float64), ok


def _moving_mean(a: FloatArray, weight: FloatArray, width: int) -> tuple[FloatArray, FloatArray]:
    """Return the centred ``width``-sample moving mean of ``a`` (N, ...) weighted by ``weight`` (N,), and the mean
    weight."""
    flat = a.reshape(a.shape[0], -1) * weight[:, None]
    pad = width // 2
    csum = np.cumsum(np.vstack([np.zeros((1, flat.shape[1])), flat]), axis=0)
    wsum = np.cumsum(np.concatenate([[0.0], weight]))
    n = a.shape[0]
    lo, hi = np.clip(np.arange(n) - pad, 0, n), np.clip(np.arange(n) + pad + 1, 0, n)
    wmean = (wsum[hi] - wsum[lo]) / (hi - lo)
    mean = (csum[hi] - csum[lo]) / np.maximum(wsum[hi] - wsum[lo], 1e-12)[:, None]
    return mean.reshape(a.shape), wmean


def design_rows(acc_world: FloatArray, rot: FloatArray, v_leg: FloatArray, ok: BoolArray, dt: float,
            window: int, smooth: int) -> tuple[FloatArray, FloatArray, npt.NDArray[np.int64]]:  # fmt: skip
    """Return X (M, 4), y (M,) demeaned per window and axis over the stance samples, and each row's window.

    Both sides are first averaged over ``smooth`` samples (about a gait cycle) over the stance samples: the
    fit is then about the velocity changes of starts, stops and turns, not about the stride's own ripple,
    where leg odometry and the IMU differ for reasons a scale does not describe (touchdown transients).
    """
    n = acc_world.shape[0]
    weight = ok.astype(np.float64)
    vel, _ = _moving_mean(np.cumsum(acc_world, axis=0) * dt, weight, smooth)  # V(t)
    brot, _ = _moving_mean(np.cumsum(rot, axis=0) * dt, weight, smooth)  # B(t) = ∫ R dt, (N, 3, 3)
    v_leg, cover = _moving_mean(v_leg, weight, smooth)
    ok = ok & (cover > 0.5)
    win = np.arange(n) // window
    nwin = int(win[-1]) + 1
    counts = np.bincount(win[ok], minlength=nwin).astype(np.float64)
    good = counts >= max(8, 0.2 * window)
    keep = ok & good[win]
    cols = np.concatenate([vel[:, :, None], -brot], axis=2)  # (N, 3 axes, 4 unknowns)
    ys = v_leg

    def demean(a: FloatArray) -> FloatArray:
        flat = a.reshape(n, -1)
        sums = np.zeros((nwin, flat.shape[1]))
        np.add.at(sums, win[keep], flat[keep])
        return (flat - sums[win] / np.maximum(counts, 1)[win][:, None]).reshape(a.shape)

    x = demean(cols)[keep].reshape(-1, 4)
    y = demean(ys)[keep].reshape(-1)
    rows_win = np.repeat(win[keep], 3)
    return x, y, rows_win


def fit_leg_imu(acc_world: FloatArray, rot: FloatArray, v_leg: FloatArray, ok: BoolArray, dt: float,
                window_s: float, smooth_s: float = 0.5) -> LegImuFit:  # fmt: skip
    """Return the leg-odometry scale and accelerometer bias that make leg odometry and the IMU agree (whole log),
    and the causal estimates (what the windows completed before each sample give)."""
    n = acc_world.shape[0]
    window = max(16, round(window_s / dt))
    x, y, rows_win = design_rows(acc_world, rot, v_leg, ok, dt, window, max(1, round(smooth_s / dt)))
    # in units of the unweighted normal equations: data weight (dt / smooth_s) / LEG_NOISE², prior 1 / std²
    prior_prec = np.diag([1.0 / PRIOR_SCALE_STD**2, *([1.0 / PRIOR_BIAS_STD**2] * 3)]) * LEG_NOISE**2 * smooth_s / dt
    prior_mean = np.array([1.0, 0.0, 0.0, 0.0])
    nwin = int((n - 1) // window) + 1
    a_w = np.zeros((nwin, 4, 4))
    g_w = np.zeros((nwin, 4))
    np.add.at(a_w, rows_win, x[:, :, None] * x[:, None, :])
    np.add.at(g_w, rows_win, x * y[:, None])
    yy_w = np.bincount(rows_win, weights=y * y, minlength=nwin).astype(np.float64)
    cv, cv_unscaled = _cross_validated(a_w, g_w, yy_w, prior_prec, prior_mean)
    hess = a_w.sum(axis=0) + prior_prec
    theta = np.linalg.solve(hess, g_w.sum(axis=0) + prior_prec @ prior_mean)
    resid = y - x @ theta
    u_w = np.zeros((nwin, 4))
    np.add.at(u_w, rows_win, x * resid[:, None])
    h_inv = np.linalg.inv(hess)
    # the prior's own contribution keeps the covariance finite when the log cannot speak (no windows)
    cov = h_inv @ (u_w.T @ u_w + prior_prec * (dt / smooth_s) * float(np.mean(resid**2) if resid.size
                   else LEG_NOISE**2) / LEG_NOISE**2) @ h_inv  # fmt: skip
    k = float(theta[0])
    scale = 1.0 / k
    bias = theta[1:] / k
    # delta method: s = 1/k, b = β/k
    jac = np.zeros((4, 4))
    jac[0, 0] = -1.0 / k**2
    jac[1:, 0] = -theta[1:] / k**2
    jac[1:, 1:] = np.eye(3) / k
    cov_sb = jac @ cov @ jac.T
    ones = np.array([1.0, 0.0, 0.0, 0.0])
    unscaled = float(np.sqrt(np.mean((y - x @ ones) ** 2))) if y.size else float("nan")
    causal_k, causal_beta = _causal(a_w, g_w, yy_w, prior_prec, prior_mean, LEG_NOISE**2 * dt / smooth_s)
    per_sample = np.clip(np.arange(n) // window - 1, -1, None)  # last window completed before each sample
    ck = np.where(per_sample >= 0, causal_k[np.maximum(per_sample, 0)], prior_mean[0])
    cb = np.where(per_sample[:, None] >= 0, causal_beta[np.maximum(per_sample, 0)], 0.0)
    return LegImuFit(scale=scale, scale_std=float(np.sqrt(max(cov_sb[0, 0], 0.0))), acc_bias=bias,
                     acc_bias_std=np.sqrt(np.maximum(np.diag(cov_sb)[1:], 0.0)), windows=int(np.sum(a_w[:, 0, 0] > 0)),
                     residual_rms=float(np.sqrt(np.mean(resid**2))) if resid.size else float("nan"),
                     residual_rms_unscaled=unscaled, cv_rss=cv, cv_rss_unscaled=cv_unscaled,
                     causal_scale=1.0 / ck, causal_bias=cb / ck[:, None])  # fmt: skip


def _window_rss(theta: FloatArray, a: FloatArray, g: FloatArray, yy: FloatArray) -> FloatArray:
    """Return the residual sum of squares (W,) of each window's rows at ``theta`` (W, p) from its normal equations."""
    return np.asarray(yy - 2 * np.einsum("wi,wi->w", theta, g) + np.einsum("wi,wij,wj->w", theta, a, theta),
                      dtype=np.float64)  # fmt: skip


def _cross_validated(a_w: FloatArray, g_w: FloatArray, yy_w: FloatArray, prior_prec: FloatArray,
                     prior_mean: FloatArray) -> tuple[float, float]:  # fmt: skip
    """Return the leave-one-window-out residual sum of squares of the joint fit and of the fit with the scale held at 1.

    Each window is predicted by the fit of all the others: a scale that only explains the log on average (a few
    windows' touchdown transients, a slip) and not each start, stop and turn on its own does not lower it.
    """
    if not np.any(a_w[:, 0, 0] > 0):
        return float("nan"), float("nan")
    hess = a_w.sum(axis=0)[None] + prior_prec - a_w
    rhs = g_w.sum(axis=0)[None] + prior_prec @ prior_mean - g_w
    theta = np.linalg.solve(hess, rhs[..., None])[..., 0]
    # scale held at 1 (k = 1): the target becomes y − x₀, the unknowns β alone
    a1, g1 = a_w[:, 1:, 1:], g_w[:, 1:] - a_w[:, 1:, 0]
    yy1 = yy_w - 2 * g_w[:, 0] + a_w[:, 0, 0]
    hess1 = a1.sum(axis=0)[None] + prior_prec[1:, 1:] - a1
    beta = np.linalg.solve(hess1, (g1.sum(axis=0)[None] - g1)[..., None])[..., 0]
    return float(np.sum(_window_rss(theta, a_w, g_w, yy_w))), float(np.sum(_window_rss(beta, a1, g1, yy1)))


def _causal(a_w: FloatArray, g_w: FloatArray, yy_w: FloatArray, prior_prec: FloatArray, prior_mean: FloatArray,
            noise_var: float) -> tuple[FloatArray, FloatArray]:  # fmt: skip
    """Return k and β (per window) the causal filter uses after each window: a prequential choice among models.

    Three models are fitted on the windows up to and including each one: nominal (k = 1, β = 0), bias only
    (k = 1) and the joint scale + bias fit. Each window is first predicted by every model as fitted on the windows
    before it; the causal filter then uses the model whose accumulated one-window-ahead residual is lowest, a
    richer model only where it beats the simpler by MIN_CV_GAIN (Dawid's prequential test: a state that does not
    predict the next stretch of the log better is not taken up, however small its formal standard deviation).
    A fitted model is used only once it is settled (standard deviation of the scale below CAUSAL_SCALE_STD and of
    each bias below CAUSAL_BIAS_STD); until then the prior holds: a causal filter fed a half-learned bias does
    worse than one fed none.
    """
    nwin = a_w.shape[0]
    hess = np.cumsum(a_w, axis=0) + prior_prec
    theta = np.asarray(
        np.linalg.solve(hess, (np.cumsum(g_w, axis=0) + prior_prec @ prior_mean)[..., None])[..., 0], np.float64
    )
    std = np.maximum(_running_sandwich_std(a_w, g_w, hess, theta), np.sqrt(np.diagonal(np.linalg.inv(hess),
                     axis1=1, axis2=2) * noise_var))  # fmt: skip
    settled = (std[:, 0] < CAUSAL_SCALE_STD) & np.all(std[:, 1:] < CAUSAL_BIAS_STD, axis=1)
    # the offline rule too: a scale that is not a real effect (MIN_SCALE_EFFECT, 3 std) is no candidate
    settled &= np.abs(theta[:, 0] - 1.0) >= np.maximum(MIN_SCALE_EFFECT, 3 * std[:, 0])
    full = np.where(settled[:, None], theta, prior_mean)
    # bias only: k = 1, the target y − x₀
    a1, g1 = a_w[:, 1:, 1:], g_w[:, 1:] - a_w[:, 1:, 0]
    hess1 = np.cumsum(a1, axis=0) + prior_prec[1:, 1:]
    beta = np.asarray(np.linalg.solve(hess1, np.cumsum(g1, axis=0)[..., None])[..., 0], np.float64)
    std1 = np.maximum(_running_sandwich_std(a1, g1, hess1, beta), np.sqrt(np.diagonal(np.linalg.inv(hess1),
                      axis1=1, axis2=2) * noise_var))  # fmt: skip
    settled1 = np.all(std1 < CAUSAL_BIAS_STD, axis=1)
    settled1 &= np.any(np.abs(beta) >= np.maximum(MIN_BIAS_EFFECT, 3 * std1), axis=1)
    bias_only = np.concatenate([np.ones((nwin, 1)), np.where(settled1[:, None], beta, 0.0)], axis=1)
    models = np.stack([np.broadcast_to(prior_mean, (nwin, 4)), bias_only, full])  # (3, W, 4)
    # window w predicted by each model as known after window w − 1 (the prior for the first)
    before = np.concatenate([models[:, :1] * 0 + prior_mean, models[:, :-1]], axis=1)
    pred = np.stack([_window_rss(before[m], a_w, g_w, yy_w) for m in range(3)])  # (3, W)
    # a model is judged on the windows it predicted as a settled fit, against each simpler model on those windows
    active = np.stack([np.ones(nwin, bool), np.concatenate([[False], settled1[:-1]]),
                       np.concatenate([[False], settled[:-1]])])  # fmt: skip
    pick = np.zeros(nwin, dtype=np.int64)
    for m in (1, 2):
        own = np.cumsum(np.where(active[m], pred[m], 0.0))
        beats = np.cumsum(active[m]) >= MIN_PREDICTED_WINDOWS
        for simpler in range(m):
            beats &= own <= (1.0 - MIN_CV_GAIN) * np.cumsum(np.where(active[m], pred[simpler], 0.0))
        pick = np.where(beats & settled if m == 2 else beats & settled1, m, pick)
    out = models[pick, np.arange(nwin)]
    return out[:, 0], out[:, 1:]


def _running_sandwich_std(a_w: FloatArray, g_w: FloatArray, hess: FloatArray, theta: FloatArray) -> FloatArray:
    """Return the cluster-robust standard deviations (W, p) of the fits over windows 0..w (``hess``, ``theta`` per w).

    The naive ``H⁻¹ σ²`` trusts every gait-averaged sample as independent; two windows of steady trot then "settle"
    a scale the next start contradicts. Fewer than MIN_CAUSAL_WINDOWS informative windows are never settled.
    """
    nwin, p = g_w.shape
    out = np.full((nwin, p), np.inf)
    informative = np.cumsum(a_w[:, 0, 0] > 0)
    h_inv = np.linalg.inv(hess)
    for w in range(nwin):
        m = int(informative[w])
        if m < MIN_CAUSAL_WINDOWS:
            continue
        u = g_w[: w + 1] - np.einsum("wij,j->wi", a_w[: w + 1], theta[w])  # per-window scores
        cov = h_inv[w] @ (u.T @ u) @ h_inv[w] * m / (m - 1)
        out[w] = np.sqrt(np.maximum(np.diag(cov), 0.0))
    return out


def standing(contact: BoolArray, dq: FloatArray, dt: float, *, still_rad_s: float = 0.1,
             min_s: float = 0.3) -> BoolArray:  # fmt: skip
    """Return where the robot stands still (N,): all feet down and every joint slower than ``still_rad_s`` for at
    least ``min_s``."""
    still = np.all(contact, axis=1) & np.all(np.abs(dq) < still_rad_s, axis=1)
    n = still.size
    edges = np.diff(np.concatenate([[0], still.astype(np.int8), [0]]))
    starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    out = np.zeros(n, dtype=bool)
    need = round(min_s / dt)
    for a, b in zip(starts, stops, strict=True):
        if b - a >= need:
            out[a + need // 3 : b - need // 3] = True  # away from the ends (settling, the first step)
    return out


def gyro_bias(gyro: FloatArray, still: BoolArray, foot_pos: FloatArray, foot_rate: FloatArray, trust: FloatArray,
              dt: float) -> tuple[FloatArray, FloatArray, str]:  # fmt: skip
    """Return the gyro bias (3,), its standard deviation (3,) and where it came from ("standing", "legs", "none").

    Standing still (at least 0.3 s): the mean rate there. Otherwise the legs, for the yaw axis: two planted feet
    i, j stay a fixed world distance apart, so in the base frame ``d/dt (p_i − p_j) = −ω × (p_i − p_j)`` — the body
    rate from kinematics alone, independent of any leg-odometry scale (it cancels) and of the IMU; least squares
    over all pairs of trusted feet and the whole log. Feet are nearly level with each other, so this pins the rate
    about the vertical well and roll/pitch rates poorly: those are left at 0 here (the attitude filter holds roll
    and pitch to gravity, and the accelerometer-bias fit absorbs the small tilt a roll/pitch gyro bias leaves).
    ``foot_pos`` (N, 4, 3) base-frame feet, ``foot_rate`` (N, 4, 3) their velocity ``J q̇``.
    """
    if np.count_nonzero(still) >= round(0.3 / dt):
        g = gyro[still]
        # samples within a standing stretch are nearly independent (white sensor noise): std of the mean
        return g.mean(axis=0), g.std(axis=0) / np.sqrt(len(g)) + 1e-5, "standing"
    hess, rhs, count, rows = np.zeros((3, 3)), np.zeros(3), 0, []
    for i in range(4):
        for j in range(i + 1, 4):
            w = np.minimum(trust[:, i], trust[:, j])
            sel = w >= 1.0
            if not np.any(sel):
                continue
            dp = foot_pos[sel, i] - foot_pos[sel, j]
            dv = foot_rate[sel, i] - foot_rate[sel, j]
            # (gyro − b) × dp = −dv  ⇔  −[dp]× b = dv + gyro × dp
            a = -_skew(dp)
            y = dv + np.cross(gyro[sel], dp)
            hess += np.einsum("nji,njk->ik", a, a)
            rhs += np.einsum("nji,nj->i", a, y)
            rows.append((a, y))
            count += int(np.count_nonzero(sel))
    if count < round(1.0 / dt) or np.linalg.cond(hess) > 1e8:
        return np.zeros(3), np.full(3, np.nan), "none"
    full = np.linalg.solve(hess, rhs)
    resid = np.concatenate([(y - a @ full).ravel() for a, y in rows])
    # kinematic rate noise is strongly correlated over a stance: count one independent sample per 0.1 s
    sigma2 = float(np.mean(resid**2)) * max(1.0, 0.1 / dt)
    std = np.sqrt(np.diag(np.linalg.inv(hess)) * sigma2)
    return np.array([0.0, 0.0, full[2]]), np.array([np.nan, np.nan, std[2]]), "legs (yaw axis)"


def _skew(v: FloatArray) -> FloatArray:
    out = np.zeros((*v.shape[:-1], 3, 3))
    out[..., 0, 1], out[..., 0, 2], out[..., 1, 2] = -v[..., 2], v[..., 1], -v[..., 0]
    out[..., 1, 0], out[..., 2, 0], out[..., 2, 1] = v[..., 2], -v[..., 1], v[..., 0]
    return out
