"""Base position and velocity: the linear Kalman filter of the MIT Cheetah, its RTS smoother.

State (world frame) ``x = [p, v, p_FR, p_FL, p_RR, p_RL]`` (18). Process: ``p += v dt + ½ a dt²``,
``v += a dt`` with the input ``a = R f_imu + g`` (IMU specific force rotated to world, gravity
added back); feet do not move, with a small random walk in stance and a huge one in swing.
Measurements per foot (world axes): the leg-kinematics foot position relative to the base
``p_foot − p``, the base velocity a planted foot implies ``v = −R (ω × r + J q̇)``, and the foot
height ``p_foot,z = 0`` (flat ground; can be switched off). Swing feet get huge measurement
covariance; a foot that touches down is trusted gradually over ``trust_ramp_s``
(formulation: Bledt et al., "MIT Cheetah 3", IROS 2018, and the open-source Cheetah-Software
PositionVelocityEstimator; the numbers below are this project's own defaults for a Go1 at
500 Hz, checked on the twin in tests/estimation/test_acceptance.py, not copied from that code).

Three implementations of the same equations, equal to 1e-7 (tests/estimation/test_units.py):
:func:`run_filterpy` (filterpy ``KalmanFilter`` and ``rts_smoother``, the reference, per-step
Python), :func:`run_scan` (the filter as a parallel prefix scan over time, Särkkä &
García-Fernández, IEEE TAC 2021, vectorised with numpy) and
:func:`rina_logs.estimation.kalman_banded.run_banded` (one banded solve; the default). The model is
isotropic across x, y, z except for the height measurement, so the fast paths run one 6-state
filter per axis (x and y share one covariance recursion).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from rina_logs.errors import ConfigError

FloatArray = npt.NDArray[np.float64]
GRAVITY = 9.81


@dataclass(frozen=True)
class KalmanConfig:
    """Noise parameters of the base filter (standard deviations; SI units).

    accel_noise: IMU acceleration noise, m/s² (process noise on v, per sample: (σ dt)²).
    pos_noise: base position random walk, m/√s.
    foot_noise_stance / foot_noise_swing: foot position random walk in stance / swing, m/√s.
    foot_pos_noise: leg-kinematics foot position measurement, m.
    foot_vel_noise: velocity implied by a planted foot, m/s.
    foot_height_noise: flat-ground foot height measurement, m (``use_foot_height`` switches it).
    swing_scale: variance multiplier of a swing foot's measurements ("huge covariance").
    trust_ramp_s: time over which a touching-down foot goes from untrusted to trusted, s.
    init_vel_std / init_pos_std: prior spread of base velocity / foot positions, m/s and m.
    """

    accel_noise: float = 0.5
    pos_noise: float = 0.001
    foot_noise_stance: float = 0.01
    foot_noise_swing: float = 10.0
    foot_pos_noise: float = 0.005
    foot_vel_noise: float = 0.1
    foot_height_noise: float = 0.01
    use_foot_height: bool = True
    swing_scale: float = 1e6
    trust_ramp_s: float = 0.02
    init_vel_std: float = 0.5
    init_pos_std: float = 0.05

    def __post_init__(self) -> None:
        for name in ("accel_noise", "pos_noise", "foot_noise_stance", "foot_noise_swing", "foot_pos_noise",
                     "foot_vel_noise", "foot_height_noise", "init_vel_std", "init_pos_std"):  # fmt: skip
            value = getattr(self, name)
            if not (isinstance(value, int | float) and np.isfinite(value) and value > 0):
                raise ConfigError(f"kalman.{name} must be a positive number, got {value!r}")
        if not (np.isfinite(self.swing_scale) and self.swing_scale >= 1):
            raise ConfigError(f"kalman.swing_scale must be >= 1, got {self.swing_scale!r}")
        if not (np.isfinite(self.trust_ramp_s) and self.trust_ramp_s >= 0):
            raise ConfigError(f"kalman.trust_ramp_s must be >= 0, got {self.trust_ramp_s!r}")


@dataclass(frozen=True)
class FilterInputs:
    """One segment's inputs, world frame: dt (s), acc (N, 3), foot_rel (N, 4, 3), foot_vel (N, 4, 3), trust (N, 4)."""

    dt: float
    acc: FloatArray
    foot_rel: FloatArray
    foot_vel: FloatArray
    trust: FloatArray


@dataclass(frozen=True)
class FilterResult:
    """Causal filter and smoother states (N, 18): [p, v, feet]."""

    filtered: FloatArray
    smoothed: FloatArray


def contact_trust(contact: npt.NDArray[np.bool_], dt: float, ramp_s: float) -> FloatArray:
    """Return per-foot trust in [0, 1] (N, 4): 0 in swing, ramping to 1 over ``ramp_s`` after touchdown."""
    n = contact.shape[0]
    if ramp_s <= 0:
        return contact.astype(np.float64)
    idx = np.arange(n)[:, None]
    # index of the latest touchdown at or before each sample (causal)
    start = np.where(contact & ~np.vstack([np.zeros((1, 4), bool), contact[:-1]]), idx, -1)
    start = np.maximum.accumulate(start, axis=0)
    since = (idx - start) * dt
    return np.where(contact, np.clip((since + dt) / ramp_s, 0.0, 1.0), 0.0)


def _axis_model(cfg: KalmanConfig, dt: float, with_height: bool) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Return F (6, 6), B (6,), H (m, 6) of the per-axis filter, state [p, v, f1..f4]."""
    f = np.eye(6)
    f[0, 1] = dt
    b = np.zeros(6)
    b[0], b[1] = 0.5 * dt * dt, dt
    rows = [np.eye(6)[2 + i] - np.eye(6)[0] for i in range(4)] + [np.eye(6)[1]] * 4
    if with_height:
        rows += [np.eye(6)[2 + i] for i in range(4)]
    return f, b, np.asarray(rows)


def _axis_noise(cfg: KalmanConfig, inp: FilterInputs, with_height: bool) -> tuple[FloatArray, FloatArray]:
    """Return the per-step diagonal process noise (N, 6) and measurement noise (N, m)."""
    dt, trust = inp.dt, inp.trust
    n = trust.shape[0]
    q = np.empty((n, 6))
    q[:, 0] = cfg.pos_noise**2 * dt
    q[:, 1] = (cfg.accel_noise * dt) ** 2
    q[:, 2:] = np.where(trust > 0, cfg.foot_noise_stance**2, cfg.foot_noise_swing**2) * dt
    scale = 1.0 + (1.0 - trust) * (cfg.swing_scale - 1.0)
    r = np.empty((n, 12 if with_height else 8))
    np.multiply(cfg.foot_pos_noise**2, scale, out=r[:, :4])
    np.multiply(cfg.foot_vel_noise**2, scale, out=r[:, 4:8])
    if with_height:
        np.multiply(cfg.foot_height_noise**2, scale, out=r[:, 8:])
    return q, r


def _axis_measurements(inp: FilterInputs, axis: int, with_height: bool) -> FloatArray:
    """Return the per-axis measurement vectors (N, m)."""
    return _measurements(inp, [axis], with_height)[:, :, 0]


def _measurements(inp: FilterInputs, axes: list[int], with_height: bool) -> FloatArray:
    """Return the measurement vectors (N, m, k) of the k axes ``axes`` (consecutive): feet positions, velocities, 0."""
    n = inp.foot_rel.shape[0]
    sl = slice(axes[0], axes[-1] + 1)
    y = np.empty((n, 12 if with_height else 8, len(axes)))
    y[:, :4] = inp.foot_rel[:, :, sl]
    y[:, 4:8] = inp.foot_vel[:, :, sl]
    if with_height:
        y[:, 8:] = 0.0
    return y


def initial_state(inp: FilterInputs, cfg: KalmanConfig) -> tuple[FloatArray, FloatArray]:
    """Return the prior mean (18,) and diagonal covariance (18,): base over its feet, at rest, at the origin in x, y.

    ``cfg`` gives the spreads; without the foot-height measurement the height stays as this start made it.
    """
    rel = inp.foot_rel[0]
    p0 = np.array([0.0, 0.0, -float(np.mean(rel[:, 2]))])  # feet on the z = 0 plane at the start
    x0 = np.concatenate([p0, np.zeros(3), (p0 + rel).ravel()])
    var = np.concatenate([np.full(3, cfg.init_pos_std**2), np.full(3, cfg.init_vel_std**2),
                          np.full(12, cfg.init_pos_std**2)])  # fmt: skip
    return x0, var


def _axis_states(axis: int) -> npt.NDArray[np.int64]:
    return np.array([axis, 3 + axis, 6 + axis, 9 + axis, 12 + axis, 15 + axis])


# --- reference: filterpy ------------------------------------------------------------


def run_filterpy(inp: FilterInputs, cfg: KalmanConfig) -> FilterResult:
    """Return filter and RTS-smoother states computed with filterpy (reference implementation)."""
    from filterpy.kalman import KalmanFilter

    n = inp.acc.shape[0]
    models = [(_axis_model(cfg, inp.dt, cfg.use_foot_height and a == 2), cfg.use_foot_height and a == 2)
              for a in range(3)]  # fmt: skip
    m_total = sum(h.shape[0] for (_, _, h), _ in models)
    big_f, big_b, big_h = np.zeros((18, 18)), np.zeros((18, 3)), np.zeros((m_total, 18))
    q_all, r_all, z_all = np.zeros((n, 18)), np.zeros((n, m_total)), np.zeros((n, m_total))
    row = 0
    for a, ((f, b, h), with_h) in enumerate(models):
        idx = _axis_states(a)
        big_f[np.ix_(idx, idx)] = f
        big_b[idx, a] = b
        m = h.shape[0]
        big_h[row : row + m][:, idx] = h
        q, r = _axis_noise(cfg, inp, with_h)
        q_all[:, idx] = q
        r_all[:, row : row + m] = r
        z_all[:, row : row + m] = _axis_measurements(inp, a, with_h)
        row += m
    kf = KalmanFilter(dim_x=18, dim_z=m_total, dim_u=3)
    kf.F, kf.B, kf.H = big_f, big_b, big_h
    x0, var0 = initial_state(inp, cfg)
    kf.x, kf.P = x0.copy(), np.diag(var0)
    xs, ps = np.zeros((n, 18)), np.zeros((n, 18, 18))
    for k in range(n):
        kf.predict(u=inp.acc[k], Q=np.diag(q_all[k]))
        kf.update(z_all[k], R=np.diag(r_all[k]))
        xs[k], ps[k] = kf.x, kf.P
    # filterpy's rts_smoother has no control input: smooth x − d, where d_{k+1} = F d_k + B u_{k+1}
    # is the deterministic response to the input, and add d back (the smoother is shift-equivariant).
    d = np.zeros((n, 18))
    for k in range(1, n):
        d[k] = big_f @ d[k - 1] + big_b @ inp.acc[k]
    qs = np.stack([np.diag(q) for q in q_all])
    smoothed, *_ = kf.rts_smoother(xs - d, ps, Fs=[big_f] * n, Qs=qs)
    return FilterResult(filtered=xs, smoothed=np.asarray(smoothed) + d)


# --- fast path: the same filter as a parallel prefix scan ---------------------------

Elements = tuple[FloatArray, ...]


def _scan(elems: Elements, combine: Callable[[Elements, Elements], Elements]) -> Elements:
    """Return the inclusive prefix scan of ``elems`` (arrays sharing the leading axis) under ``combine``."""
    n = elems[0].shape[0]
    if n == 1:
        return elems
    half = n // 2
    pairs = combine(tuple(e[0 : 2 * half : 2] for e in elems), tuple(e[1 : 2 * half : 2] for e in elems))
    sub = _scan(pairs, combine)
    out = tuple(np.empty_like(e) for e in elems)
    for o, s, e in zip(out, sub, elems, strict=True):
        o[1 : 2 * half : 2] = s
        o[0] = e[0]
    rest = (n - 1) // 2  # even positions 2, 4, … below n
    if rest:
        tail = combine(tuple(s[:rest] for s in sub), tuple(e[2 : 2 * rest + 1 : 2] for e in elems))
        for o, t in zip(out, tail, strict=True):
            o[2 : 2 * rest + 1 : 2] = t
    return out


def _combine_filter(ei: Elements, ej: Elements) -> Elements:
    a_i, b_i, c_i, eta_i, j_i = ei
    a_j, b_j, c_j, eta_j, j_j = ej
    eye = np.eye(a_i.shape[-1])
    t = np.linalg.inv(eye + c_i @ j_j)  # (I + C_i J_j)^-1; (I + J_j C_i)^-1 is its transpose
    at = a_j @ t
    a = at @ a_i
    b = at @ (b_i + c_i @ eta_j) + b_j
    c = at @ c_i @ np.swapaxes(a_j, -1, -2) + c_j
    ait = np.swapaxes(a_i, -1, -2) @ np.swapaxes(t, -1, -2)
    eta = ait @ (eta_j - j_j @ b_i) + eta_i
    jj = ait @ j_j @ a_i + j_i
    return a, b, c, eta, jj


def _combine_affine_backward(ei: Elements, ej: Elements) -> Elements:
    # ei covers later times (applied first), ej the earlier: x_k = E_j (E_i x + g_i) + g_j
    e_i, g_i = ei
    e_j, g_j = ej
    return e_j @ e_i, e_j @ g_i + g_j


def _filter_axes(
    f: FloatArray, b: FloatArray, h: FloatArray, q: FloatArray, r: FloatArray, y: FloatArray,
    u: FloatArray, x0: FloatArray, p0: FloatArray,
) -> tuple[FloatArray, FloatArray]:  # fmt: skip
    """Return filtered means (N, 6, k) and covariances (N, 6, 6) for k axes sharing one covariance recursion.

    q (N, 6) and r (N, m) are diagonal noises; y (N, m, k) measurements; u (N, k) inputs; x0 (6, k).
    """
    # Information form (Q and R diagonal): W = Q⁻¹ + Hᵀ R⁻¹ H, C = W⁻¹, K = C Hᵀ R⁻¹, I − K H = C Q⁻¹,
    # Hᵀ S⁻¹ = Q⁻¹ K; only one 6×6 inverse per step instead of the m×m innovation inverse.
    q_inv = 1.0 / q
    r_inv = 1.0 / r
    info = np.einsum("mi,nm,mj->nij", h, r_inv, h)  # G = Hᵀ R⁻¹ H (N, 6, 6)
    w = info.copy()
    w[:, np.arange(6), np.arange(6)] += q_inv
    c = np.linalg.inv(w)
    bu = b[None, :, None] * u[:, None, :]  # (N, 6, k)
    innov = y - h[None] @ bu  # (N, m, k)
    kinnov = c @ (h.T[None] @ (innov * r_inv[:, :, None]))  # K (y − H B u)
    a = (c * q_inv[:, None, :]) @ f  # (I − K H) F = C Q⁻¹ F
    bb = bu + kinnov
    eta = f.T[None] @ (q_inv[:, :, None] * kinnov)  # Fᵀ Hᵀ S⁻¹ (y − H B u)
    jm = f.T[None] @ (q_inv[:, :, None] * (c @ info)) @ f  # Fᵀ Hᵀ S⁻¹ H F
    # first element from the prior
    pm = f @ p0 @ f.T + np.diag(q[0])
    mm = f @ x0 + bu[0]
    s0 = h @ pm @ h.T + np.diag(r[0])
    k0 = pm @ h.T @ np.linalg.inv(s0)
    a[0], bb[0], c[0], eta[0], jm[0] = 0.0, mm + k0 @ (y[0] - h @ mm), pm - k0 @ s0 @ k0.T, 0.0, 0.0
    _, means, covs, _, _ = _scan((a, bb, c, eta, jm), _combine_filter)
    return means, covs


def _smooth_axes(f: FloatArray, b: FloatArray, q: FloatArray, u: FloatArray,
                 means: FloatArray, covs: FloatArray) -> FloatArray:  # fmt: skip
    """Return RTS-smoothed means (N, 6, k) from filtered means and covariances."""
    n = means.shape[0]
    pred = f @ covs[:-1] @ f.T + q[1:, :, None] * np.eye(6)
    gain = covs[:-1] @ f.T @ np.linalg.inv(pred)  # E_k = P_k Fᵀ (F P_k Fᵀ + Q_{k+1})⁻¹
    e = np.zeros((n, 6, 6))
    g = means.copy()
    e[:-1] = gain
    g[:-1] = means[:-1] - gain @ (f @ means[:-1] + b[None, :, None] * u[1:, None, :])
    _, out = _scan((e[::-1].copy(), g[::-1].copy()), _combine_affine_backward)
    return out[::-1].copy()


AxisSolver = Callable[..., tuple[FloatArray, FloatArray]]


def run_per_axis(inp: FilterInputs, cfg: KalmanConfig, solve: AxisSolver) -> FilterResult:
    """Return filter and smoother states, solving each decoupled axis group with ``solve``.

    ``solve(f, b, h, q, r, y, u, x0, p0) -> (filtered, smoothed)``, each (n, 6, k) for the k axes of a group.
    """
    n = inp.acc.shape[0]
    x0, var0 = initial_state(inp, cfg)
    filtered, smoothed = np.empty((n, 18)), np.empty((n, 18))
    groups = [[0, 1, 2]] if not cfg.use_foot_height else [[0, 1], [2]]
    for axes in groups:
        with_h = cfg.use_foot_height and axes == [2]
        f, b, h = _axis_model(cfg, inp.dt, with_h)
        q, r = _axis_noise(cfg, inp, with_h)
        idx = np.stack([_axis_states(a) for a in axes], axis=-1)  # (6, k)
        p0 = np.diag(var0[_axis_states(axes[0])])
        filt, smooth = solve(f, b, h, q, r, _measurements(inp, axes, with_h), inp.acc[:, axes], x0[idx], p0)
        sl = slice(axes[0], axes[-1] + 1)  # state 3 s + axis: the (n, 6, 3) view puts the axis last
        filtered.reshape(n, 6, 3)[:, :, sl] = filt
        smoothed.reshape(n, 6, 3)[:, :, sl] = smooth
    return FilterResult(filtered=filtered, smoothed=smoothed)


def _scan_axes(
    f: FloatArray,
    b: FloatArray,
    h: FloatArray,
    q: FloatArray,
    r: FloatArray,
    y: FloatArray,
    u: FloatArray,
    x0: FloatArray,
    p0: FloatArray,
) -> tuple[FloatArray, FloatArray]:
    means, covs = _filter_axes(f, b, h, q, r, y, u, x0, p0)
    return means, _smooth_axes(f, b, q, u, means, covs)


def run_scan(inp: FilterInputs, cfg: KalmanConfig) -> FilterResult:
    """Return the same filter and smoother states as :func:`run_filterpy`, vectorised over time."""
    return run_per_axis(inp, cfg, _scan_axes)
