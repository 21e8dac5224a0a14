"""The estimation stage: a raw Run in, the same Run with base state, contacts and accelerations out.

Per segment (the Run is split at non-finite rows and at time gaps; each segment is estimated on
its own, rows between segments stay NaN and are flagged):

1. orientation from the IMU quaternion, or integrated from the gyro (roll/pitch from the first
   accelerometer sample, yaw 0) when the log has none;
2. joint velocities from the log, or Savitzky–Golay derivatives of q; joint accelerations from the
   log, or Savitzky–Golay derivatives of dq;
3. leg kinematics; contacts from foot forces, else from the force the torques imply beyond the
   legs' own inverse dynamics, else from foot heights (hysteresis in each case);
4. base position and velocity by the Kalman filter and RTS smoother (:mod:`.kalman`);
5. base linear and angular acceleration by differentiating the smoothed velocity and the gyro.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from rina_logs.dynamics_batch import BatchDynamics
from rina_logs.errors import ConfigError, MissingField, SchemaError
from rina_logs.estimation import contacts as ct
from rina_logs.estimation.accscale import fit_acc_scale
from rina_logs.estimation.calibration import LegImuFit, fit_leg_imu, gyro_bias, leg_velocity, standing
from rina_logs.estimation.config import EstimateConfig
from rina_logs.estimation.derivatives import differentiate
from rina_logs.estimation.kalman import FilterInputs, FilterResult, KalmanConfig, contact_trust, run_filterpy, run_scan
from rina_logs.estimation.kalman_banded import run_banded
from rina_logs.estimation.mount import fit_mount_tilt
from rina_logs.estimation.sensors import detect_held, judge_foot_force, mahony
from rina_logs.estimation.slip import filter_weights, slipping
from rina_logs.estimation.stamps import back_to_rows, judge_stamps, resample_table, uniform_grid
from rina_logs.orientation import (
    normalize_quaternions,
    reframe_quaternions,
    rotate,
    rotation_matrices,
    tilt_from_gravity,
)
from rina_logs.robots.kinematics import LegKinematics, foot_measurements, leg_kinematics
from rina_logs.robots.model import RobotModel
from rina_logs.run import JSONValue, Run, StageInfo, columns

FloatArray = npt.NDArray[np.float64]
GRAVITY = 9.81

#: The three implementations of the same filter and smoother (equal to 1e-8; tests/estimation/test_units.py):
#: banded normal equations (default, fastest), parallel prefix scan, and filterpy (the reference).
KALMAN_IMPLEMENTATIONS: dict[str, Callable[[FilterInputs, KalmanConfig], FilterResult]] = {
    "banded": run_banded, "scan": run_scan, "filterpy": run_filterpy,
}  # fmt: skip

#: Groups the estimator writes, (N, k) each.
OUTPUT_GROUPS = ("est_pos", "est_linvel", "est_linvel_causal", "est_quat", "est_angvel", "est_linacc", "est_angacc",
                 "contact")  # fmt: skip


@dataclass
class Estimate:
    """Arrays of the estimated state over the whole Run (NaN outside segments) and what was done."""

    groups: dict[str, FloatArray]
    segments: list[tuple[int, int]]
    notes: list[str] = field(default_factory=list)
    params: dict[str, JSONValue] = field(default_factory=dict)


def _nominal_dt(run: Run) -> float:
    if run.meta.sample_rate_hz > 0:
        return 1.0 / run.meta.sample_rate_hz
    steps = np.diff(run.t)
    if steps.size == 0:
        raise SchemaError("the Run has a single sample; nothing to estimate", path=run.path)
    return float(np.median(steps))


def segments(run: Run, required: list[str], dt: float, gap_factor: float, min_len: int) -> list[tuple[int, int]]:
    """Return [start, stop) row ranges with finite required columns and no time step over ``gap_factor · dt``."""
    ok = np.isfinite(run.table[required].to_numpy(dtype=np.float64)).all(axis=1)
    t = run.t
    breaks = np.zeros(len(t), dtype=bool)
    breaks[1:] = np.diff(t) > gap_factor * dt
    t_ns = run.t_ns
    for gap in run.meta.gaps:  # importer-declared gaps: nothing inside is used, the next row starts afresh
        ok &= ~((t_ns > gap.start_t_ns) & (t_ns < gap.end_t_ns))
        after = np.flatnonzero(t_ns >= gap.end_t_ns)
        if after.size:
            breaks[after[0]] = True
    out: list[tuple[int, int]] = []
    start: int | None = None
    for i in np.flatnonzero(np.diff(np.concatenate([[0], ok.astype(np.int8), [0]])) != 0):
        if start is None:
            start = int(i)
        else:
            out.extend(_split(start, int(i), breaks))
            start = None
    return [(a, b) for a, b in out if b - a >= min_len]


def _split(start: int, stop: int, breaks: npt.NDArray[np.bool_]) -> list[tuple[int, int]]:
    cuts = [start, *(int(i) for i in np.flatnonzero(breaks[start + 1 : stop]) + start + 1), stop]
    return list(itertools.pairwise(cuts))


def contact_point_offset(rot: FloatArray, foot_radius: float) -> FloatArray | None:
    """Return the offset (N, 4, 3, base frame) from each round foot's centre to its ground-contact point,
    ``foot_radius`` world-vertically below it (``−r Rᵀ e_z``), or None for point feet."""
    if foot_radius == 0:
        return None
    down = -foot_radius * rot[:, 2, :]
    return np.ascontiguousarray(np.broadcast_to(down[:, None, :], (rot.shape[0], 4, 3)))


def contact_points(kin: LegKinematics, rot: FloatArray, foot_radius: float) -> LegKinematics:
    """Return the kinematics of the ground-contact points: ``foot_radius`` below each foot centre, world-vertically."""
    offset = contact_point_offset(rot, foot_radius)
    return kin if offset is None else kin.shifted(offset)


class Estimator:
    """Runs the estimation stage on Runs of one robot with one configuration."""

    def __init__(self, robot: RobotModel, config: EstimateConfig | None = None, *, kalman: str = "banded") -> None:
        self.robot = robot
        self.config = config or EstimateConfig()
        self.dynamics = BatchDynamics(robot)
        if kalman not in KALMAN_IMPLEMENTATIONS:
            raise ConfigError(f"kalman implementation {kalman!r} unknown; use one of {sorted(KALMAN_IMPLEMENTATIONS)}")
        self.kalman = kalman

    def estimate(self, run: Run) -> Estimate:
        """Return the estimated state of every segment of ``run``."""
        cfg = self.config
        for group in ("q", "imu_gyro", "imu_acc"):
            if not run.has(group):
                raise MissingField(f"the Run has no {group} columns ({columns(group)[0]}…); the estimator needs them",
                                   path=run.path)  # fmt: skip
        dt = _nominal_dt(run)
        rate = 1.0 / dt
        notes: list[str] = []
        has = {g: run.has(g) for g in ("imu_quat", "dq", "ddq", "foot_force", "tau_cmd", "tau_meas")}
        required = [c for g in ("q", "imu_gyro", "imu_acc") for c in columns(g)]
        required += [c for g in ("imu_quat", "dq") if has[g] for c in columns(g)]
        min_len = max(cfg.window(cfg.sg_window_s, rate), cfg.window(cfg.acc_window_s, rate), 8)
        segs = segments(run, required, dt, cfg.gap_factor, min_len)
        if not segs:
            raise SchemaError(f"no stretch of at least {min_len} finite samples to estimate", path=run.path)
        if len(segs) > 1 or segs[0] != (0, len(run)):
            covered = sum(b - a for a, b in segs)
            notes.append(f"estimated {len(segs)} segment(s) separately; {len(run) - covered} row(s) left NaN")
        if not has["imu_quat"]:
            notes.append(
                "no IMU orientation: gyro + gravity complementary filter (roll/pitch held to the "
                "accelerometer; yaw from the gyro alone, starts at 0)"
            )
        if not has["dq"]:
            notes.append("no joint velocities: differentiated q (Savitzky-Golay)")
        source = "foot_force" if has["foot_force"] else "torque" if has["tau_cmd"] or has["tau_meas"] else "kinematics"
        if source == "kinematics":
            notes.append("no foot forces nor torques: contacts from foot heights (weak on rough ground)")
        groups = {g: np.full((len(run), 4 if g in ("est_quat", "contact") else 3), np.nan) for g in OUTPUT_GROUPS}
        if not has["dq"]:
            groups["dq"] = np.full((len(run), 12), np.nan)
        if not has["ddq"]:
            groups["ddq"] = np.full((len(run), 12), np.nan)
        infos = [self._stamped_segment(run, a, b, dt, has, source, groups) for a, b in segs]
        notes.extend(_sensor_notes(infos))
        params: dict[str, JSONValue] = {**self.config.params(), "contact_source": source, "kalman_impl": self.kalman,
                                     "dt_s": dt, "segments": [[a, b] for a, b in segs],
                                     "orientation": "imu_quat" if has["imu_quat"] else "mahony(gyro, acc)",
                                     "dq": "log" if has["dq"] else "savgol(q)",
                                     "ddq": "log" if has["ddq"] else "savgol(dq)",
                                     "calibration": list(infos)}  # fmt: skip
        if any(i.get("foot_force_unit") == "counts" for i in infos):
            params["foot_force_unit"] = "counts"
            # counts are not converted to newtons: a per-leg gain fitted to m (g + a_z) is not separable within a
            # trot's diagonal pair (the pair always shares the load), and wrong newtons would bias the force split
            params["foot_force_use"] = "contacts only (raw counts; dynamics and diagnosis do not read them as newtons)"
        return Estimate(groups=groups, segments=segs, notes=notes, params=params)

    def _stamped_segment(self, run: Run, a: int, b: int, dt: float, has: dict[str, bool], source: str,
                         groups: dict[str, FloatArray]) -> dict[str, JSONValue]:  # fmt: skip
        """Estimate rows [a, b) into ``groups``: on the rows when their stamps are regular, else on a uniform grid
        (:mod:`.stamps`); return the segment's record."""
        t = run.t[a:b]
        stamps = judge_stamps(t)
        if not stamps.irregular:
            return {**self._segment(run, a, b, dt, has, source, groups), **stamps.to_json()}
        grid = uniform_grid(t, stamps.period_s)
        held = [[*columns("imu_gyro"), *columns("imu_acc")], columns("q")]
        table = resample_table(run.table.iloc[a:b], t, grid, held, [columns("imu_quat")] if has["imu_quat"] else [])
        on_grid = {g: np.full((grid.size, arr.shape[1]), np.nan) for g, arr in groups.items()}
        info = self._segment(Run(table=table, meta=run.meta, path=run.path), 0, grid.size, stamps.period_s, has,
                             source, on_grid)  # fmt: skip
        for g, arr in on_grid.items():
            groups[g][a:b] = back_to_rows(grid, arr, t, "quat" if g == "est_quat" else "flag" if g == "contact" else "")
        # the sensors' hold as the log has it (the grid was filled from fresh rows only)
        imu = np.hstack([run.array("imu_gyro")[a:b], run.array("imu_acc")[a:b]])
        _, imu_held = detect_held(t, imu)
        info["imu_held_share"], info["imu_rate_hz"] = round(imu_held.share, 4), round(imu_held.rate_hz, 3)
        info["imu_held_interpolated"] = imu_held.filled
        info["q_held_share"] = round(detect_held(t, run.array("q")[a:b])[1].share, 4)
        info.update(rows=[a, b], grid_rows=int(grid.size), stamps_note=stamps.note(a, b))
        return {**info, **stamps.to_json()}

    def _segment(self, run: Run, a: int, b: int, dt: float, has: dict[str, bool], source: str,
                 groups: dict[str, FloatArray]) -> dict[str, JSONValue]:  # fmt: skip
        """Estimate rows [a, b) into ``groups``; return what was learned there (sensor handling, calibration)."""
        cfg = self.config
        rate = 1.0 / dt
        sl = slice(a, b)
        info: dict[str, JSONValue] = {"rows": [a, b]}
        t = run.t[sl]
        q, imu = run.array("q")[sl], np.hstack([run.array("imu_gyro")[sl], run.array("imu_acc")[sl]])
        # sample-and-held rows (a slower IMU, or encoders, repeated on the log clock) are not new measurements
        imu, imu_held = detect_held(t, imu)
        q, q_held = detect_held(t, q)
        info["imu_held_share"], info["imu_rate_hz"] = round(imu_held.share, 4), round(imu_held.rate_hz, 3)
        info["imu_held_interpolated"], info["q_held_share"] = imu_held.filled, round(q_held.share, 4)
        gyro, f_imu = imu[:, :3], imu[:, 3:]
        win = cfg.window(cfg.sg_window_s, rate)
        start = tilt_from_gravity(np.mean(f_imu[: max(1, min(len(f_imu), int(0.05 * rate)))], axis=0))
        imu_quat = normalize_quaternions(run.array("imu_quat")[sl]) if has["imu_quat"] else None
        quat = imu_quat if imu_quat is not None else mahony(gyro, f_imu, dt, start, cfg.attitude_time_constant_s)
        rot = rotation_matrices(quat)
        dq = run.array("dq")[sl] if has["dq"] else differentiate(q, dt, win, cfg.sg_order)
        ddq = run.array("ddq")[sl] if has["ddq"] else differentiate(dq, dt, win, cfg.sg_order)
        kin = leg_kinematics(self.robot, q, contact_point_offset(rot, cfg.foot_radius_m))
        motion = {"dq": dq, "ddq": ddq, "gyro": gyro, "f_imu": f_imu}
        contact = self._contacts(run, sl, source, rot, q, kin, motion, dt, info)
        bias_g, bias_g_std, bias_src = np.zeros(3), np.zeros(3), "off"
        f_causal: FloatArray | None = None  # the causal filter's accelerometer readings where they differ
        trust = contact_trust(contact, dt, cfg.kalman.trust_ramp_s)
        dq_leg = dq[:, self._leg_joint_columns(kin)]
        if cfg.calibrate:
            foot_rate = np.einsum("nlij,nlj->nli", kin.leg_jac, dq_leg)
            still = standing(contact, dq, dt)
            bias_g, bias_g_std, bias_src = gyro_bias(gyro, still, kin.foot_pos, foot_rate, trust, dt)
            info["gyro_bias_fit"] = [round(float(v), 6) for v in bias_g]
            # only what is distinguishable from zero is taken out (a clean gyro stays as it was)
            bias_g = np.where(np.abs(bias_g) > np.nan_to_num(3 * bias_g_std, nan=np.inf), bias_g, 0.0)
            gyro = gyro - bias_g
            if imu_quat is None:
                quat = mahony(gyro, f_imu, dt, start, cfg.attitude_time_constant_s)
                rot = rotation_matrices(quat)
                kin = leg_kinematics(self.robot, q, contact_point_offset(rot, cfg.foot_radius_m))
        if cfg.calibrate and cfg.imu_tilt:
            # the IMU's frame against the legs' (a tilted mount): the stance feet must lie on one level plane
            tilt = fit_mount_tilt(rot, kin.foot_pos, trust >= 1.0, dt)
            info.update(tilt.to_json())
            if tilt.applied:
                mount = tilt.rotation()
                gyro, f_imu = gyro @ mount.T, f_imu @ mount.T  # rows: (R_m v)ᵀ, readings in the trunk frame
                if imu_quat is not None:
                    quat = reframe_quaternions(imu_quat, mount.T)
                else:
                    start = tilt_from_gravity(np.mean(f_imu[: max(1, min(len(f_imu), int(0.05 * rate)))], axis=0))
                    quat = mahony(gyro, f_imu, dt, start, cfg.attitude_time_constant_s)
                rot = rotation_matrices(quat)
                kin = leg_kinematics(self.robot, q, contact_point_offset(rot, cfg.foot_radius_m))
        if cfg.calibrate and cfg.acc_scale:
            # the accelerometer's gravity-axis gain: each window's mean vertical specific force must be g
            acc_scale = fit_acc_scale(rot, f_imu, dt)
            info.update(acc_scale.to_json())
            if acc_scale.applied != 1.0:
                # the causal filter keeps the readings as recorded: its own bias track learns the gravity-axis
                # offset online (the same correction to within (s − 1) a_z), so it stays causal in the scale
                f_causal = f_imu
                f_imu = f_imu / np.array([1.0, 1.0, acc_scale.applied])
        info["gyro_bias"] = [round(float(v), 6) for v in bias_g]
        info["gyro_bias_std"] = [round(float(v), 6) if np.isfinite(v) else None for v in bias_g_std]
        info["gyro_bias_source"] = bias_src
        foot_rel, foot_vel = foot_measurements(rot, kin, dq_leg, gyro)
        acc = rotate(rot, f_imu) - np.array([0.0, 0.0, GRAVITY])
        if cfg.slip_gate:
            # a sliding stance foot is no velocity measurement: the filter and the fit treat it as in swing
            slip, gate = slipping(foot_vel, filter_weights(trust, cfg.kalman.swing_scale), acc, dt)
            trust = np.where(slip, 0.0, trust)
            stance = np.maximum(np.count_nonzero(contact, axis=0), 1)
            info["slip_share"] = [round(float(v), 4) for v in np.count_nonzero(slip, axis=0) / stance]
            info["slip_gate_mps"] = [round(float(v), 4) for v in gate]
        run_kf = KALMAN_IMPLEMENTATIONS[self.kalman]
        if cfg.calibrate:
            fit, result = self._calibrated(rot, f_imu, foot_rel, foot_vel, trust, dt, causal=True, f_causal=f_causal)
            filtered = result.filtered
            info.update(fit.to_json())
        else:
            result = run_kf(FilterInputs(dt=dt, acc=acc, foot_rel=foot_rel, foot_vel=foot_vel, trust=trust), cfg.kalman)
            filtered = result.filtered
        best = filtered if cfg.causal_only else result.smoothed
        awin = cfg.window(cfg.acc_window_s, rate)
        groups["est_pos"][sl] = best[:, :3]
        groups["est_linvel"][sl] = best[:, 3:6]
        groups["est_linvel_causal"][sl] = filtered[:, 3:6]
        groups["est_quat"][sl] = quat
        groups["est_angvel"][sl] = gyro
        groups["est_linacc"][sl] = differentiate(best[:, 3:6], dt, awin, cfg.sg_order)
        groups["est_angacc"][sl] = differentiate(gyro, dt, awin, cfg.sg_order)
        groups["contact"][sl] = contact
        if "dq" in groups:
            groups["dq"][sl] = dq
        if "ddq" in groups:
            groups["ddq"][sl] = ddq
        return info

    def _calibrated(self, rot: FloatArray, f_imu: FloatArray, foot_rel: FloatArray, foot_vel: FloatArray,
                    trust: FloatArray, dt: float, *, causal: bool,
                    f_causal: FloatArray | None = None) -> tuple[LegImuFit, FilterResult]:  # fmt: skip
        """Return the leg/IMU calibration fit and the filter + smoother run on calibrated inputs (whole-log values
        for the smoother; with ``causal``, ``filtered`` is the causal filter fed what was known at each sample,
        from ``f_causal`` readings, with their own fit's causal track, when given)."""
        gravity = np.array([0.0, 0.0, GRAVITY])
        run_kf = KALMAN_IMPLEMENTATIONS[self.kalman]
        # the fit weighs each foot as the filter does (a touching-down foot counts for almost nothing)
        v_leg, ok = leg_velocity(foot_vel, filter_weights(trust, self.config.kalman.swing_scale))
        fit = fit_leg_imu(rotate(rot, f_imu) - gravity, rot, v_leg, ok, dt, self.config.calib_window_s)
        scale, bias = fit.applied_scale, fit.applied_bias
        result = run_kf(FilterInputs(dt=dt, acc=rotate(rot, f_imu - bias) - gravity,
                                     foot_rel=scale * foot_rel, foot_vel=scale * foot_vel, trust=trust),
                        self.config.kalman)  # fmt: skip
        if causal:
            f_c = f_imu if f_causal is None else f_causal
            track = fit if f_causal is None else fit_leg_imu(rotate(rot, f_c) - gravity, rot, v_leg, ok, dt,
                                                              self.config.calib_window_s)  # fmt: skip
            causal_scale, causal_bias = track.applied_causal()
            s_c = causal_scale[:, None, None]
            filtered = run_kf(FilterInputs(dt=dt, acc=rotate(rot, f_c - causal_bias) - gravity,
                                           foot_rel=s_c * foot_rel, foot_vel=s_c * foot_vel, trust=trust),
                              self.config.kalman).filtered  # fmt: skip
            result = FilterResult(filtered=filtered, smoothed=result.smoothed)
        return fit, result

    def _leg_joint_columns(self, kin: LegKinematics) -> npt.NDArray[np.int64]:
        """Return our joint column (4, 3) of each leg-Jacobian column (Pinocchio v index)."""
        ours = {int(v): i for i, v in enumerate(self.robot.v_index)}
        return np.array([[ours[int(c)] for c in leg] for leg in kin.leg_cols], dtype=np.int64)

    def _contacts(self, run: Run, sl: slice, source: str, rot: FloatArray, q: FloatArray,
                  kin: LegKinematics, motion: dict[str, FloatArray], dt: float,
                  info: dict[str, JSONValue]) -> npt.NDArray[np.bool_]:  # fmt: skip
        """Return contact flags (N, 4) from foot forces, else torques against the legs' dynamics, else foot heights.

        Foot forces not in newtons (raw sensor counts, judged from the data) are split per leg into swing and stance
        levels; the hysteresis then runs on that 0…1 scale instead of on newtons.
        """
        cfg = self.config
        if source == "foot_force":
            force = np.nan_to_num(run.array("foot_force")[sl])
            mass = self.robot.total_mass + (run.meta.payload.mass_kg or 0.0)  # the declared payload weighs too
            units = judge_foot_force(force, mass * GRAVITY)
            info["foot_force_unit"], info["foot_force_weight_ratio"] = units.unit, round(units.weight_ratio, 4)
            if units.unit == "counts":
                info["foot_force_levels"] = {
                    "swing": [round(float(v), 3) for v in units.low],
                    "stance": [round(float(v), 3) for v in units.high],
                }
                return ct.hysteresis(units.normalised(force), cfg.count_on, cfg.count_off)
            return ct.hysteresis(force, cfg.force_on_n, cfg.force_off_n)
        if source == "torque":
            tau = run.array("tau_cmd" if run.has("tau_cmd") else "tau_meas")[sl]
            tau = np.nan_to_num(tau)
            # the torques minus the legs' own dynamics (gravity, inertia, velocity terms, base motion from the
            # IMU): a quasi-static model reads a swing leg's acceleration as a ground force
            angacc = differentiate(motion["gyro"], dt, cfg.window(cfg.acc_window_s, 1.0 / dt), cfg.sg_order)
            tau_model = self.dynamics.imu_inverse_dynamics(rot, q, motion["dq"], motion["ddq"], motion["gyro"],
                                                           motion["f_imu"], angacc)  # fmt: skip
            force = ct.force_from_torque(tau.reshape(-1, 4, 3), tau_model.reshape(-1, 4, 3), kin.leg_jac, rot)
            return ct.hysteresis(force, cfg.force_on_n, cfg.force_off_n)
        height = ct.height_signal(rotate(rot, kin.foot_pos))
        return ~ct.hysteresis(height, cfg.height_off_m, cfg.height_on_m, start=False)


def _sensor_notes(infos: list[dict[str, JSONValue]]) -> list[str]:
    """Return the notes a user should read about the sensors and the calibration, from the segments' records."""
    out: list[str] = []
    held = [i for i in infos if i.get("imu_held_interpolated")]
    if held:
        share = max(float(i["imu_held_share"]) for i in held)  # type: ignore[arg-type]
        rate = min(float(i["imu_rate_hz"]) for i in held)  # type: ignore[arg-type]
        out.append(
            f"IMU sample-and-held on the log clock ({share:.0%} of rows repeat; about {rate:.0f} Hz): "
            "held rows interpolated between fresh samples"
        )
    if any(i.get("foot_force_unit") == "counts" for i in infos):
        out.append(
            "foot_force is not in newtons (raw sensor counts, judged from the data): contacts from a "
            "per-leg swing/stance split of each leg's own readings; the counts are used for contacts only "
            "(the dynamics stage splits stance forces by minimum norm, not by them)"
        )
    for i in infos:
        if isinstance(i.get("stamps_note"), str):
            out.append(str(i["stamps_note"]))
        if i.get("imu_tilt_applied"):
            out.append(
                f"rows {i['rows']}: IMU frame tilted against the legs' by roll, pitch {i['imu_tilt_deg']} ± "
                f"{i['imu_tilt_std_deg']} deg (stance feet's plane; a horizontal accelerometer bias looks the same): "
                "IMU readings and attitude rotated into the trunk frame"
            )
        if i.get("acc_scale_z_applied", 1.0) != 1.0:
            out.append(
                f"rows {i['rows']}: accelerometer z scale {i['acc_scale_z']:.4f} ± {i['acc_scale_z_std']:.4f} "
                f"from gravity, divided out ({i['acc_scale_note']})"
            )
        if "leg_scale" in i:
            out.append(
                f"rows {i['rows']}: leg-odometry scale {i['leg_scale']:.4f} ± {i['leg_scale_std']:.4f}, "
                f"accelerometer bias {i['acc_bias']} m/s², gyro bias {i['gyro_bias']} rad/s "
                f"({i['gyro_bias_source']}), learned from the log"
            )
    return out


def estimate_run(run: Run, robot: RobotModel, config: EstimateConfig | None = None, *, kalman: str = "banded") -> Run:
    """Return a new Run with the estimated columns (est_*, contact_*, and dq/ddq where the log lacks them)."""
    est = Estimator(robot, config, kalman=kalman).estimate(run)
    out = run
    values: dict[str, FloatArray] = {}
    for group, arr in est.groups.items():
        for i, col in enumerate(columns(group, run.joints)):
            values[col] = arr[:, i]
    out = out.with_columns(values, stage=StageInfo("estimate", est.params))
    out.meta.notes.extend(f"estimate: {n}" for n in est.notes)
    return out.flag_nonfinite()
