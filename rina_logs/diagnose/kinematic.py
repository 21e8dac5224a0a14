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
Foot radius and IMU mounting tilt are not separate candidates yet: on walking data a foot-radius error moves
leg odometry almost like a scale, and a mounting tilt is absorbed by the accelerometer bias.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from rina_logs.effect_names import check_registry
from rina_logs.errors import MissingField
from rina_logs.estimation.calibration import design_rows, fit_leg_imu, leg_velocity
from rina_logs.estimation.kalman import KalmanConfig, contact_trust
from rina_logs.estimation.pipeline import GRAVITY, contact_point_offset
from rina_logs.estimation.slip import filter_weights
from rina_logs.orientation import normalize_quaternions, rotate, rotation_matrices
from rina_logs.robots.kinematics import foot_measurements, leg_kinematics
from rina_logs.robots.model import RobotModel
from rina_logs.run import JSONValue, Run

FloatArray = npt.NDArray[np.float64]
MIN_SCALE_EFFECT = 0.01  # below 1 % a leg-odometry scale changes a 0.5 m/s trot by under 5 mm/s
MIN_BIAS_EFFECT = 0.05  # m/s²
MIN_GAIN = 0.10  # share of the held-out error an effect must remove
BLOCK_S = 2.0  # time blocks: every third one held out
LEG_ODOMETRY_SCALE, ACCELEROMETER_BIAS = "leg_odometry_scale", "accelerometer_bias"
check_registry((LEG_ODOMETRY_SCALE, ACCELEROMETER_BIAS), "rina_logs.diagnose.kinematic", "diagnose", "kinematic")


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

    def to_json(self) -> dict[str, JSONValue]:
        """Return the record for results.json."""
        return {"effect": self.effect, "value": [round(v, 6) for v in self.value],
                "std": [round(v, 6) for v in self.std], "heldout_metric": self.metric,
                "heldout_before": round(self.before, 6), "heldout_after": round(self.after, 6),
                "found": self.found}  # fmt: skip


def _inputs(run: Run, robot: RobotModel, foot_radius: float) -> tuple[FloatArray, ...]:
    for group in ("est_quat", "contact", "imu_acc", "est_angvel", "q"):
        if not run.has(group):
            raise MissingField(f"kinematic diagnosis needs an estimated Run ({group} columns missing)", path=run.path)
    rot = rotation_matrices(normalize_quaternions(run.array("est_quat")))
    dq = run.array("dq")
    kin = leg_kinematics(robot, run.array("q"), contact_point_offset(rot, foot_radius))
    ours = {int(v): i for i, v in enumerate(robot.v_index)}
    cols = np.array([[ours[int(c)] for c in leg] for leg in kin.leg_cols], dtype=np.int64)
    _, foot_vel = foot_measurements(rot, kin, dq[:, cols], run.array("est_angvel"))
    dt = float(np.median(np.diff(run.t)))
    trust = contact_trust(run.array("contact") > 0.5, dt, 0.02)
    # feet weighed as the estimator's filter weighs them: a touching-down foot (sliding on impact) almost not at all
    v_leg, ok = leg_velocity(foot_vel, filter_weights(trust, KalmanConfig().swing_scale))
    acc = rotate(rot, run.array("imu_acc")) - np.array([0.0, 0.0, GRAVITY])
    return rot, v_leg, ok.astype(np.float64), acc, np.array([dt])


def _gait_mean(a: FloatArray, ok: FloatArray, width: int) -> FloatArray:
    kernel = np.ones(width)
    num = np.stack([np.convolve(a[:, i] * ok, kernel, "same") for i in range(a.shape[1])], axis=1)
    den = np.convolve(ok, kernel, "same")
    return np.asarray(num / np.maximum(den, 1e-9)[:, None], dtype=np.float64)


def diagnose_kinematics(run: Run, robot: RobotModel, foot_radius: float = 0.02) -> list[KinematicEffect]:
    """Return the kinematic / sensor candidates of an estimated Run, each judged on held-out time blocks."""
    rot, v_leg, okf, acc, dt_arr = _inputs(run, robot, foot_radius)
    dt = float(dt_arr[0])
    ok = okf > 0.5
    finite = np.isfinite(v_leg).all(axis=1) & np.isfinite(acc).all(axis=1)
    ok &= finite
    v_leg, acc = np.nan_to_num(v_leg), np.nan_to_num(acc)
    block = (np.arange(len(run)) * dt // BLOCK_S).astype(np.int64)
    test = block % 3 == 2
    fit = fit_leg_imu(acc, rot, v_leg, ok & ~test, dt, BLOCK_S)
    cons = _consistency(acc, rot, v_leg, ok, test, dt)
    out: list[KinematicEffect] = []
    width = max(1, round(0.5 / dt))
    keep = ok & test & (run.t >= 0.5)
    if run.has("gt_linvel") and np.any(keep):
        gt = _gait_mean(np.nan_to_num(run.array("gt_linvel")), okf, width)
        lo = _gait_mean(v_leg, okf, width)
        before = float(np.sqrt(np.mean(np.sum((lo[keep, :2] - gt[keep, :2]) ** 2, axis=1))))
        after = float(np.sqrt(np.mean(np.sum((fit.scale * lo[keep, :2] - gt[keep, :2]) ** 2, axis=1))))
        metric = "leg odometry vs reference (gt_linvel), gait-averaged horizontal RMSE, m/s"
    else:
        before, after = cons["scale"]
        metric = "IMU-leg consistency residual (held-out), m/s"
    big = abs(fit.scale - 1.0) >= max(MIN_SCALE_EFFECT, 3 * fit.scale_std)
    out.append(KinematicEffect(LEG_ODOMETRY_SCALE, [fit.scale], [fit.scale_std], metric, before, after,
                               bool(big and after <= (1 - MIN_GAIN) * before)))  # fmt: skip
    b_before, b_after = cons["bias"]
    norm = float(np.linalg.norm(fit.acc_bias))
    big_b = norm >= MIN_BIAS_EFFECT and np.any(np.abs(fit.acc_bias) > 3 * fit.acc_bias_std)
    out.append(KinematicEffect(ACCELEROMETER_BIAS, [float(v) for v in fit.acc_bias],
                               [float(v) for v in fit.acc_bias_std], "IMU-leg consistency residual (held-out), m/s",
                               b_before, b_after, bool(big_b and b_after <= (1 - MIN_GAIN) * b_before)))  # fmt: skip
    return out


def _consistency(acc: FloatArray, rot: FloatArray, v_leg: FloatArray, ok: npt.NDArray[np.bool_],
                 test: npt.NDArray[np.bool_], dt: float) -> dict[str, tuple[float, float]]:  # fmt: skip
    """Return, per effect, the held-out IMU–leg residual RMS (m/s) of the model fitted without it and with it.

    "Without the scale" refits the bias with the scale held at 1; "without the bias" refits the scale with no
    bias; "with" is the joint fit. All fits use the training blocks only (rows of the same normal equations as
    :func:`rina_logs.estimation.calibration.fit_leg_imu`, each window's start velocity eliminated).
    """
    window = max(16, round(BLOCK_S / dt))
    smooth = max(1, round(0.5 / dt))
    x_tr, y_tr, _ = design_rows(acc, rot, v_leg, ok & ~test, dt, window, smooth)
    x_te, y_te, _ = design_rows(acc, rot, v_leg, ok & test, dt, window, smooth)
    nan = (float("nan"), float("nan"))
    if not (y_tr.size and y_te.size):
        return {"scale": nan, "bias": nan}
    full = np.asarray(np.linalg.lstsq(x_tr, y_tr, rcond=None)[0], dtype=np.float64)
    no_scale = np.concatenate([[1.0], np.linalg.lstsq(x_tr[:, 1:], y_tr - x_tr[:, 0], rcond=None)[0]])
    no_bias = np.array([float(x_tr[:, 0] @ y_tr) / max(float(x_tr[:, 0] @ x_tr[:, 0]), 1e-12), 0.0, 0.0, 0.0])

    def rms(theta: FloatArray) -> float:
        return float(np.sqrt(np.mean((y_te - x_te @ theta) ** 2)))

    return {"scale": (rms(no_scale), rms(full)), "bias": (rms(no_bias), rms(full))}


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
    lines += [
        "",
        f"Held-out metric: {effects[0].metric}; accelerometer bias: {effects[1].metric}." if effects else "",
        "",
    ]
    return "\n".join(lines)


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
