"""Kinematic and sensor effects the estimation model lacks: leg-odometry scale and accelerometer bias, judged held out.

The dynamic effects (:mod:`.effects`) explain the torque residual; these explain why leg odometry and the IMU
disagree. Both are fitted on the training time blocks and judged on held-out blocks, like the dynamic ones:

- ``leg_odometry_scale`` (an effective leg length: calves not the model's length, rolling feet) — with a reference
  in the Run (``gt_linvel``: motion capture or twin ground truth), the held-out error of gait-averaged leg
  odometry against it with scale 1 and with the fitted scale; without one, the held-out IMU–leg consistency
  residual (see :mod:`rina_logs.estimation.calibration`) before and after.
- ``accelerometer_bias`` — the held-out IMU–leg consistency residual with and without the fitted bias (the
  reference does not see it directly).

An effect is reported as found when it is both large enough to matter (a scale off 1 by at least
MIN_SCALE_EFFECT, a bias of at least MIN_BIAS_EFFECT m/s²), at least three standard deviations from zero effect,
and it lowers the held-out error by at least MIN_GAIN; otherwise "no significant effect".
- ``foot_radius`` (the feet's radius off the model's by Δr): a planted round foot rolls, so its contact point is
  the bottom of the sphere, and leg odometry with the wrong radius misses ``Δr · ∂v_leg/∂r`` (the calf's and the
  base's rotation carrying the sole; along the direction of travel, proportional to the shank's pitch rate, not
  to the speed as a scale is). Fitted on the training blocks with the bias, the scale held at 1, judged on the
  held-out blocks like the scale.

The scale and the foot radius are both fitted and both judged; when both pass, the one whose held-out error is
lower by at least MIN_GAIN of the error before is named and the other is not; otherwise both stay found with a
note that the log cannot tell them apart (on a steady trot the shank's pitch rate nearly follows the speed).
- ``imu_mount_tilt`` (the IMU's frame rolled / pitched against the trunk's): fitted on the training blocks from the
  stance feet's plane (:mod:`rina_logs.estimation.mount`; the feet of a robot on level ground share one height in
  the trunk's true attitude), judged on the held-out blocks: with a reference attitude in the Run (``gt_quat``:
  motion capture or twin ground truth), the RMS angle between the trunk's up direction and the reference's taking
  the IMU's attitude as the trunk's (before) and the fitted tilt out of it (after); without one, the held-out
  feet's-plane residual (the IMU's gravity against the legs' ground plane: m). Value: roll, pitch in degrees. The
  estimator may already have rotated its attitude by a tilt (its stage records it); the candidate starts from the
  IMU's own attitude again, so it reports the whole tilt, not what the estimator left. A horizontal accelerometer
  bias misaligns an attitude held to gravity in the same way (``b / g``), so the report says the two are not
  separable from roll and pitch.
- ``accelerometer_scale`` (the gravity-axis gain, :mod:`rina_logs.estimation.accscale`): fitted on the training
  blocks from each block's mean vertical specific force, judged on the held-out blocks by the RMS of
  ``mean((R f)_z) − s g − Δv_z / T`` per block with ``s`` = 1 (before) and the fit (after), ``Δv_z`` the vertical
  velocity change over the block from the reference (``gt_linvel``) when the Run has one, else from gait-averaged
  leg odometry (the IMU–leg consistency). A z offset reads the same (``1 + b / g``), the note says so; x / y scales
  are not fitted (not observable without large roll / pitch). When found, the bias candidate is fitted on the
  scale-corrected readings, so one gravity-axis error is not named twice.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import numpy.typing as npt

from rina_logs.effect_names import check_registry
from rina_logs.errors import MissingField
from rina_logs.estimation.accscale import fit_acc_scale
from rina_logs.estimation.calibration import design_rows, fit_leg_imu, leg_velocity
from rina_logs.estimation.kalman import KalmanConfig, contact_trust
from rina_logs.estimation.mount import MIN_TILT_RAD, fit_mount_tilt, mount_rotation, plane_rows
from rina_logs.estimation.pipeline import GRAVITY, contact_point_offset
from rina_logs.estimation.slip import filter_weights
from rina_logs.orientation import normalize_quaternions, rotate, rotation_matrices
from rina_logs.robots.kinematics import foot_measurements, leg_kinematics
from rina_logs.robots.model import RobotModel
from rina_logs.run import JSONValue, Run

FloatArray = npt.NDArray[np.float64]
MIN_SCALE_EFFECT = 0.01  # below 1 % a leg-odometry scale changes a 0.5 m/s trot by under 5 mm/s
MIN_BIAS_EFFECT = 0.05  # m/s²
MIN_RADIUS_EFFECT = 0.003  # m: at a shank pitch rate of 3 rad/s, 3 mm rolls 9 mm/s, the fit's own noise
MIN_GAIN = 0.10  # share of the held-out error an effect must remove
BLOCK_S = 2.0  # time blocks: every third one held out
LEG_ODOMETRY_SCALE, ACCELEROMETER_BIAS, FOOT_RADIUS = "leg_odometry_scale", "accelerometer_bias", "foot_radius"
IMU_MOUNT_TILT, ACCELEROMETER_SCALE = "imu_mount_tilt", "accelerometer_scale"
MIN_ACC_SCALE_EFFECT = 0.005  # below 0.5 % the gravity-axis gain moves gravity by < 0.05 m/s² (MIN_BIAS_EFFECT)
TILT_NOTE = ("roll, pitch in degrees (trunk from IMU); a horizontal accelerometer bias b misaligns a gravity-held "
             "attitude the same way (by b / g), so the two are not separable from roll and pitch")  # fmt: skip
check_registry((LEG_ODOMETRY_SCALE, ACCELEROMETER_BIAS, FOOT_RADIUS, IMU_MOUNT_TILT, ACCELEROMETER_SCALE),
               "rina_logs.diagnose.kinematic", "diagnose", "kinematic")  # fmt: skip


@dataclass(frozen=True)
class KinematicEffect:
    """One candidate: its value ± std, the held-out error before/after (and of what), and whether it was found."""

    effect: str
    value: list[float]
    std: list[float]
    metric: str
    before: float
    after: float
    found: bool
    note: str = ""

    def to_json(self) -> dict[str, JSONValue]:
        """Return the record for results.json."""
        return {"effect": self.effect, "value": [round(v, 6) for v in self.value],
                "std": [round(v, 6) for v in self.std], "heldout_metric": self.metric,
                "heldout_before": round(self.before, 6), "heldout_after": round(self.after, 6),
                "found": self.found, "note": self.note}  # fmt: skip


def _inputs(run: Run, robot: RobotModel, foot_radius: float) -> tuple[FloatArray, ...]:
    """Return rotations, leg-odometry velocity, where it speaks, gravity-free world acceleration, its derivative
    with respect to the foot radius (N, 3) and the sample period."""
    for group in ("est_quat", "contact", "imu_acc", "est_angvel", "q"):
        if not run.has(group):
            raise MissingField(f"kinematic diagnosis needs an estimated Run ({group} columns missing)", path=run.path)
    rot = rotation_matrices(normalize_quaternions(run.array("est_quat")))
    dq = run.array("dq")
    base = leg_kinematics(robot, run.array("q"))
    ours = {int(v): i for i, v in enumerate(robot.v_index)}
    cols = np.array([[ours[int(c)] for c in leg] for leg in base.leg_cols], dtype=np.int64)
    dt = float(np.median(np.diff(run.t)))
    trust = contact_trust(run.array("contact") > 0.5, dt, 0.02)
    # feet weighed as the estimator's filter weighs them: a touching-down foot (sliding on impact) almost not at all
    weights = filter_weights(trust, KalmanConfig().swing_scale)

    def odometry(radius: float) -> tuple[FloatArray, npt.NDArray[np.bool_]]:
        offset = contact_point_offset(rot, radius)
        kin = base if offset is None else base.shifted(offset)
        _, foot_vel = foot_measurements(rot, kin, dq[:, cols], run.array("est_angvel"))
        return leg_velocity(foot_vel, weights)

    v_leg, ok = odometry(foot_radius)
    # leg odometry is linear in the radius (the contact point is −r e_z from the centre): one step is exact
    step = 0.01
    d_radius = (odometry(foot_radius + step)[0] - v_leg) / step
    # imu_acc is in the IMU's frame: rotate it by the IMU's attitude (the estimate's, before any tilt it took out)
    acc = rotate(imu_attitude(run, rot), run.array("imu_acc")) - np.array([0.0, 0.0, GRAVITY])
    return rot, v_leg, ok.astype(np.float64), acc, d_radius, np.array([dt])


def applied_mounts(run: Run) -> FloatArray:
    """Return the trunk-from-IMU rotation (N, 3, 3) the estimator applied per row (identity where none)."""
    out = np.broadcast_to(np.eye(3), (len(run), 3, 3)).copy()
    est = run.meta.stage("estimate")
    records = est.params.get("calibration", []) if est is not None else []
    for rec in records if isinstance(records, list) else []:
        if not (isinstance(rec, dict) and rec.get("imu_tilt_applied")):
            continue
        rows, tilt = rec.get("rows"), rec.get("imu_tilt_deg")
        if isinstance(rows, list) and len(rows) == 2 and isinstance(tilt, list) and len(tilt) == 2:
            a, b = (int(v) for v in rows)  # type: ignore[arg-type]
            out[a:b] = mount_rotation(*np.deg2rad([float(v) for v in tilt]))  # type: ignore[arg-type]
    return out


def imu_attitude(run: Run, rot: FloatArray) -> FloatArray:
    """Return the IMU's world-from-IMU attitude (N, 3, 3) from the estimated trunk attitude ``rot`` (``R_b R_m``)."""
    return np.asarray(rot @ applied_mounts(run), dtype=np.float64)


def _gait_mean(a: FloatArray, ok: FloatArray, width: int) -> FloatArray:
    kernel = np.ones(width)
    num = np.stack([np.convolve(a[:, i] * ok, kernel, "same") for i in range(a.shape[1])], axis=1)
    den = np.convolve(ok, kernel, "same")
    return np.asarray(num / np.maximum(den, 1e-9)[:, None], dtype=np.float64)


def diagnose_kinematics(run: Run, robot: RobotModel, foot_radius: float = 0.02) -> list[KinematicEffect]:
    """Return the kinematic / sensor candidates of an estimated Run, each judged on held-out time blocks.

    ``foot_radius``: the radius (m) the estimator used; the ``foot_radius`` candidate is the change Δr from it.
    """
    rot, v_leg, okf, acc, d_radius, dt_arr = _inputs(run, robot, foot_radius)
    dt = float(dt_arr[0])
    ok = okf > 0.5
    block = (np.arange(len(run)) * dt // BLOCK_S).astype(np.int64)
    test = block % 3 == 2
    acc_scale = _acc_scale_candidate(run, rot, v_leg, okf, block, test)
    if acc_scale.found:  # the other candidates see the readings with the gravity-axis gain taken out
        f_imu = run.array("imu_acc") / np.array([1.0, 1.0, acc_scale.value[0]])
        acc = rotate(imu_attitude(run, rot), f_imu) - np.array([0.0, 0.0, GRAVITY])
    finite = np.isfinite(v_leg).all(axis=1) & np.isfinite(acc).all(axis=1) & np.isfinite(d_radius).all(axis=1)
    ok &= finite
    v_leg, acc, d_radius = np.nan_to_num(v_leg), np.nan_to_num(acc), np.nan_to_num(d_radius)
    fit = fit_leg_imu(acc, rot, v_leg, ok & ~test, dt, BLOCK_S)
    cons, (d_r, d_r_std) = _consistency(acc, rot, v_leg, d_radius, ok, test, dt)
    width = max(1, round(0.5 / dt))
    keep = ok & test & (run.t >= 0.5)
    if run.has("gt_linvel") and np.any(keep):
        gt = _gait_mean(np.nan_to_num(run.array("gt_linvel")), okf, width)[keep, :2]
        lo = _gait_mean(v_leg, okf, width)[keep, :2]
        rolled = _gait_mean(d_radius, okf, width)[keep, :2]

        def err(v: FloatArray) -> float:
            return float(np.sqrt(np.mean(np.sum((v - gt) ** 2, axis=1))))

        before = err(lo)
        after, r_after = err(fit.scale * lo), err(lo + d_r * rolled)
        r_before = before
        metric = "leg odometry vs reference (gt_linvel), gait-averaged horizontal RMSE, m/s"
    else:
        (before, after), (r_before, r_after) = cons["scale"], cons["radius"]
        metric = "IMU-leg consistency residual (held-out), m/s"
    big = abs(fit.scale - 1.0) >= max(MIN_SCALE_EFFECT, 3 * fit.scale_std)
    scale = KinematicEffect(LEG_ODOMETRY_SCALE, [fit.scale], [fit.scale_std], metric, before, after,
                            bool(big and after <= (1 - MIN_GAIN) * before))  # fmt: skip
    big_r = abs(d_r) >= max(MIN_RADIUS_EFFECT, 3 * d_r_std)
    radius = KinematicEffect(FOOT_RADIUS, [d_r], [d_r_std], metric, r_before, r_after,
                             bool(big_r and r_after <= (1 - MIN_GAIN) * r_before))  # fmt: skip
    scale, radius = _choose(scale, radius)
    b_before, b_after = cons["bias"]
    norm = float(np.linalg.norm(fit.acc_bias))
    big_b = norm >= MIN_BIAS_EFFECT and np.any(np.abs(fit.acc_bias) > 3 * fit.acc_bias_std)
    bias = KinematicEffect(ACCELEROMETER_BIAS, [float(v) for v in fit.acc_bias], [float(v) for v in fit.acc_bias_std],
                           "IMU-leg consistency residual (held-out), m/s", b_before, b_after,
                           bool(big_b and b_after <= (1 - MIN_GAIN) * b_before))  # fmt: skip
    tilt = _tilt_candidate(run, robot, foot_radius, rot, okf, test)
    return [scale, bias, radius, *([tilt] if tilt is not None else []), acc_scale]


def _acc_scale_candidate(run: Run, rot: FloatArray, v_leg: FloatArray, okf: FloatArray,
                         block: npt.NDArray[np.int64], test: npt.NDArray[np.bool_]) -> KinematicEffect:  # fmt: skip
    """Return the ``accelerometer_scale`` (z) candidate fitted on the training blocks, judged on the held-out ones."""
    rot_imu = imu_attitude(run, rot)
    f_imu = run.array("imu_acc")
    dt = float(np.median(np.diff(run.t)))
    finite = np.isfinite(f_imu).all(axis=1) & np.isfinite(rot_imu).all(axis=(1, 2))
    fit = fit_acc_scale(np.nan_to_num(rot_imu), np.nan_to_num(f_imu), dt, BLOCK_S, finite & ~test)
    fz = np.einsum("nj,nj->n", np.nan_to_num(rot_imu)[:, 2, :], np.nan_to_num(f_imu))
    if run.has("gt_linvel"):
        vz, metric = run.array("gt_linvel")[:, 2], "vertical specific force vs g + reference Δv_z/T (gt_linvel)"
    else:
        vz = _gait_mean(np.nan_to_num(v_leg), okf, max(1, round(0.5 / dt)))[:, 2]
        metric = "vertical specific force vs g + leg-odometry Δv_z/T (IMU-leg consistency)"
    residual: list[tuple[float, float]] = []  # per held-out block: (mean f_z − Δv_z/T, samples)
    for b in np.unique(block[test]):
        rows = np.flatnonzero((block == b) & finite)
        ends = rows[np.isfinite(vz[rows])]
        if rows.size < 16 or ends.size < 2:
            continue
        span = float(run.t[ends[-1]] - run.t[ends[0]])
        residual.append((float(np.mean(fz[rows])) - float(vz[ends[-1]] - vz[ends[0]]) / max(span, dt), rows.size))
    if not residual:
        return KinematicEffect(ACCELEROMETER_SCALE, [fit.scale_z], [fit.scale_z_std], metric, float("nan"),
                               float("nan"), False, fit.note())  # fmt: skip
    m, w = (np.array(c) for c in zip(*residual, strict=True))

    def rms(s: float) -> float:
        return float(np.sqrt(np.sum(w * (m - s * GRAVITY) ** 2) / np.sum(w)))

    before, after = rms(1.0), rms(fit.scale_z)
    big = abs(fit.scale_z - 1.0) >= max(MIN_ACC_SCALE_EFFECT, 3 * fit.scale_z_std)
    return KinematicEffect(ACCELEROMETER_SCALE, [fit.scale_z], [fit.scale_z_std], f"{metric}, held-out RMS, m/s²",
                           before, after, bool(big and after <= (1 - MIN_GAIN) * before), fit.note())  # fmt: skip


def _tilt_candidate(run: Run, robot: RobotModel, foot_radius: float, rot: FloatArray, okf: FloatArray,
                    test: npt.NDArray[np.bool_]) -> KinematicEffect | None:  # fmt: skip
    """Return the ``imu_mount_tilt`` candidate fitted on the training blocks and judged on the held-out ones."""
    rot_imu = imu_attitude(run, rot)
    offset = contact_point_offset(rot, foot_radius)
    base = leg_kinematics(robot, run.array("q"))
    feet = (base if offset is None else base.shifted(offset)).foot_pos
    dt = float(np.median(np.diff(run.t)))
    planted = np.asarray(contact_trust(run.array("contact") > 0.5, dt, 0.02) >= 1.0) & np.isfinite(feet).all(axis=2)
    finite_rot = np.asarray(np.isfinite(rot_imu).all(axis=(1, 2)), dtype=bool)
    planted &= finite_rot[:, None]
    feet, rot_imu = np.nan_to_num(feet), np.nan_to_num(rot_imu)
    fit = fit_mount_tilt(rot_imu, feet, planted & ~test[:, None], dt, BLOCK_S)
    if fit.rows < 16:
        return None
    mount = mount_rotation(*fit.tilt)
    keep = test & (okf > 0.5) & finite_rot
    if run.has("gt_quat") and np.any(keep & np.isfinite(run.array("gt_quat")).all(axis=1)):
        keep &= np.isfinite(run.array("gt_quat")).all(axis=1)
        up_ref = rotation_matrices(normalize_quaternions(run.array("gt_quat")[keep]))[:, 2, :]

        def err(r: FloatArray) -> float:  # RMS angle between the trunk's up directions, degrees
            cross = np.linalg.norm(np.cross(r[:, 2, :], up_ref), axis=1)
            return float(np.rad2deg(np.sqrt(np.mean(np.arcsin(np.clip(cross, 0.0, 1.0)) ** 2))))

        before, after = err(rot_imu[keep]), err(rot_imu[keep] @ mount.T)
        metric = "trunk roll/pitch vs reference (gt_quat), held-out RMS angle, deg"
    else:
        up = rot_imu[:, 2, :]
        held = planted & test[:, None]
        y0 = plane_rows(up, feet, held)[1]
        y1 = plane_rows(up @ mount.T, feet, held)[1]
        if not y0.size:
            return None
        before, after = float(np.sqrt(np.mean(y0**2))), float(np.sqrt(np.mean(y1**2)))
        metric = "stance feet's plane vs the IMU's gravity (held-out residual RMS), m"
    big = bool(np.hypot(*fit.tilt) >= MIN_TILT_RAD and np.any(np.abs(fit.tilt) > 3 * fit.tilt_std))
    found = bool(big and after <= (1 - MIN_GAIN) * before)
    note = TILT_NOTE if found else ""
    value, std = [float(v) for v in np.rad2deg(fit.tilt)], [float(v) for v in np.rad2deg(fit.tilt_std)]
    return KinematicEffect(IMU_MOUNT_TILT, value, std, metric, before, after, found, note)


def _choose(scale: KinematicEffect, radius: KinematicEffect) -> tuple[KinematicEffect, KinematicEffect]:
    """Return the scale and radius candidates with only the better one found when the held-out data tell them
    apart (its error lower by at least MIN_GAIN of the error before), or both found with a note saying the log
    cannot."""
    if not (scale.found and radius.found):
        return scale, radius
    best, other = (scale, radius) if scale.after <= radius.after else (radius, scale)
    figures = f"held-out {best.effect} {best.after:.4f}, {other.effect} {other.after:.4f}"
    # told apart only when the better one removes at least MIN_GAIN more of the error before either
    if other.after - best.after >= MIN_GAIN * best.before:
        other = replace(other, found=False, note=f"{best.effect} explains the held-out data better ({figures})")
        best = replace(best, note=f"preferred to {other.effect} ({figures})")
    else:
        note = f"{LEG_ODOMETRY_SCALE} and {FOOT_RADIUS} cannot be told apart on this log ({figures})"
        best, other = replace(best, note=note), replace(other, note=note)
    return (best, other) if best.effect == LEG_ODOMETRY_SCALE else (other, best)


def _cluster_ols(x: FloatArray, y: FloatArray, groups: npt.NDArray[np.int64]) -> tuple[FloatArray, FloatArray]:
    """Return the least-squares coefficients of ``y ≈ x θ`` and their cluster-robust (per ``groups``) std."""
    theta = np.asarray(np.linalg.lstsq(x, y, rcond=None)[0], dtype=np.float64)
    resid = y - x @ theta
    h_inv = np.linalg.pinv(x.T @ x)
    nclus = int(groups.max()) + 1 if groups.size else 0
    u = np.zeros((nclus, x.shape[1]))
    np.add.at(u, groups, x * resid[:, None])
    cov = h_inv @ (u.T @ u) @ h_inv
    return theta, np.sqrt(np.maximum(np.diag(cov), 0.0))


def _consistency(acc: FloatArray, rot: FloatArray, v_leg: FloatArray, d_radius: FloatArray,
                 ok: npt.NDArray[np.bool_], test: npt.NDArray[np.bool_],
                 dt: float) -> tuple[dict[str, tuple[float, float]], tuple[float, float]]:  # fmt: skip
    """Return, per effect, the held-out IMU–leg residual RMS (m/s) of the model fitted without it and with it, and
    the foot-radius change Δr ± std (m) fitted on the training blocks.

    "Without the scale" refits the bias with the scale held at 1; "without the bias" refits the scale with no
    bias; "with" is the joint fit; the radius model is the bias and Δr with the scale held at 1 (its "without" is
    the bias alone). All fits use the training blocks only (rows of the same normal equations as
    :func:`rina_logs.estimation.calibration.fit_leg_imu`, each window's start velocity eliminated).
    """
    window = max(16, round(BLOCK_S / dt))
    smooth = max(1, round(0.5 / dt))
    x_tr, y_tr, win_tr = design_rows(acc, rot, v_leg, ok & ~test, dt, window, smooth)
    x_te, y_te, _ = design_rows(acc, rot, v_leg, ok & test, dt, window, smooth)
    nan = (float("nan"), float("nan"))
    if not (y_tr.size and y_te.size):
        return {"scale": nan, "bias": nan, "radius": nan}, (0.0, float("nan"))
    # the radius term: v_leg + Δr ∂v_leg/∂r, demeaned and smoothed on the same rows as v_leg
    u_tr = design_rows(acc, rot, d_radius, ok & ~test, dt, window, smooth)[1]
    u_te = design_rows(acc, rot, d_radius, ok & test, dt, window, smooth)[1]
    full = np.asarray(np.linalg.lstsq(x_tr, y_tr, rcond=None)[0], dtype=np.float64)
    no_scale = np.concatenate([[1.0], np.linalg.lstsq(x_tr[:, 1:], y_tr - x_tr[:, 0], rcond=None)[0]])
    no_bias = np.array([float(x_tr[:, 0] @ y_tr) / max(float(x_tr[:, 0] @ x_tr[:, 0]), 1e-12), 0.0, 0.0, 0.0])
    theta_r, std_r = _cluster_ols(np.column_stack([x_tr[:, 1:], -u_tr]), y_tr - x_tr[:, 0], win_tr)

    def rms(theta: FloatArray) -> float:
        return float(np.sqrt(np.mean((y_te - x_te @ theta) ** 2)))

    with_radius = float(np.sqrt(np.mean((y_te - x_te[:, 0] - x_te[:, 1:] @ theta_r[:3] + theta_r[3] * u_te) ** 2)))
    out = {
        "scale": (rms(no_scale), rms(full)),
        "bias": (rms(no_bias), rms(full)),
        "radius": (rms(no_scale), with_radius),
    }
    return out, (float(theta_r[3]), float(std_r[3]))


def kinematic_section(effects: list[KinematicEffect]) -> str:
    """Return the markdown section of the kinematic / sensor candidates."""
    lines = ["### Estimation effects (kinematic and sensor)", ""]
    found = [e for e in effects if e.found]
    if not found:
        lines += ["**No significant effect** among the kinematic and sensor candidates.", ""]
    lines += ["| effect | value ± std | held-out before | after | found |", "|---|---|---|---|---|"]
    for e in effects:
        value = ", ".join(f"{v:.4f} ± {s:.4f}" for v, s in zip(e.value, e.std, strict=True))
        lines.append(f"| {e.effect} | {value} | {e.before:.4f} | {e.after:.4f} | {'yes' if e.found else 'no'} |")
    lines += [f"- {e.effect}: {e.note}" for e in effects if e.note]
    lines += [
        "",
        "foot_radius is the change Δr (m) from the estimator's foot radius." if effects else "",
        f"Held-out metric: {effects[0].metric}; accelerometer bias: {effects[1].metric}." if effects else "",
        *(f"{e.effect}: {e.metric}." for e in effects if e.effect in (IMU_MOUNT_TILT, ACCELEROMETER_SCALE)),
        "",
    ]
    return "\n".join(lines)


NO_TORQUE = (
    "the Run has no commanded torques (tau_cmd_*): the dynamic effects (payload, link masses, friction, "
    "springs, motors, command delay) need them and were not fitted; only the estimation effects were judged"
)


def estimation_only(effects: list[KinematicEffect], *, name: str, source: str) -> dict[str, Any] | None:
    """Return the diagnosis summary (``record``, ``section``, ``line``) of a Run without commanded torques: its
    estimation effects alone, with the warning that the dynamic ones were not fitted; None without candidates."""
    if not effects:
        return None
    found = ", ".join(e.effect for e in effects if e.found) or "no significant effect"
    record = {"run": source, "significant": False, "effects": [], "dynamic_effects": "not fitted (no tau_cmd)",
              "files": {}, "confidence": "low", "warnings": [NO_TORQUE],
              "estimation_effects": [e.to_json() for e in effects]}  # fmt: skip
    section = "\n".join([f"## {name}", "", f"Run: `{source}`", "", f"**Warning (confidence lowered):** {NO_TORQUE}.",
                         "", kinematic_section(effects)])  # fmt: skip
    return {"record": record, "section": section, "line": f"{source}: estimation effects only (no tau_cmd): {found}"}


def observability_warnings(run: Run) -> list[str]:
    """Return warnings about what the Run cannot tell the dynamic diagnosis (empty when nothing is missing)."""
    est = run.meta.stage("estimate")
    counts = est is not None and est.params.get("foot_force_unit") == "counts"
    if run.has("foot_force") and not counts:
        return []
    why = "its foot sensors are raw counts, not newtons" if counts else "the Run has no foot-force channel"
    source = est.params.get("contact_source", "?") if est is not None else "?"
    return [
        f"contacts not measured: {why}; they were inferred from {source}, so every stance was widened for the "
        "diagnosis (a foot wrongly taken as in swing would put its ground force into the residual as phantom "
        "link masses; taken as in stance it only costs information): effects on the legs near touchdown and "
        "lift-off are less observable, found effects need confirming on a log with foot forces"
    ]
