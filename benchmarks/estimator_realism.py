"""Estimation on twin plants with real-robot effects (issue 15 acceptance): prints one JSON object.

Cases, each trotting the indoor profile (or ``--duration`` seconds of it) on the nominal controller:
clean plant; calves 6 % longer than the model; a μ = 0.35 floor (feet slip); the clean plant written with a real
robot's sensor set (joint positions only, biased IMU at 250 Hz sample-and-held, foot counts); an IMU mounted
2° roll, −3° pitch off the trunk (``tilt``; there also the states without the tilt, ``imu_tilt=False``, and the
``imu_mount_tilt`` diagnosis, given on ``clean`` too); the real sensor set with irregular stamps (``irregular``:
σ 0.3 ms jitter, 10 % of the rows lost; against the regular real set of the same log, estimated in the same
process); feet of 35 mm against the model's 20 mm (``radius``); the accelerometer's z axis reading 4 % high / 3 % low
(``accz104``, ``accz097``; there also the states without the accelerometer scale, ``acc_scale=False``, and the
``accelerometer_scale`` diagnosis with and without the reference, given on ``clean`` too). For each, the
base-velocity RMSE against ground truth (smoothed and causal) with the learned calibration states and without
(``calibrate=False, slip_gate=False``, the baseline in the same process), the path-length ratio, the attitude
error and the fitted leg-odometry scale.
Every case also gives the feet's stance slip from the ground truth (``stance_slip``: the forward world velocity of
each stance foot's contact point, with the plant's true foot radius; zero for a foot that rolls without sliding).
The "true" scale of a plant is the least-squares ratio of leg odometry computed with the plant's own kinematics
(an MJCF with the calves stretched the same way) to leg odometry with the nominal model, on the same log.

    python benchmarks/estimator_realism.py [--duration 63] [--cases clean,calf,slip,real,tilt,irregular,radius,...]
"""

from __future__ import annotations

import argparse
import json
import re
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from rina_logs.estimation.calibration import leg_velocity
from rina_logs.estimation.config import EstimateConfig
from rina_logs.estimation.kalman import KalmanConfig, contact_trust
from rina_logs.estimation.pipeline import contact_point_offset, estimate_run
from rina_logs.estimation.slip import filter_weights
from rina_logs.importers.pipeline import import_log
from rina_logs.importers.presets import get_preset
from rina_logs.orientation import rotation_matrices
from rina_logs.replay.twin.effects import parse_effect
from rina_logs.replay.twin.scenarios import get_scenario
from rina_logs.replay.twin.sensors import RealSensors, write_real_sensors
from rina_logs.replay.twin.sim import simulate
from rina_logs.replay.twin.twinlog import TwinLog
from rina_logs.robots.kinematics import foot_measurements, leg_kinematics
from rina_logs.robots.model import RobotModel, default_model_path, load_robot
from rina_logs.run import Run

SKIP_S = 0.5
CASES = {"clean": "", "calf": "calf_scale:scale=1.06", "slip": "foot_friction:mu=0.35", "real": "",
         "tilt": "imu_mount_tilt:roll=2,pitch=-3", "irregular": "", "radius": "foot_radius:radius=0.035",
         "accz104": "accelerometer_scale:z=1.04", "accz097": "accelerometer_scale:z=0.97"}  # fmt: skip
#: the irregular case: the real sensor set with stamps jittered by σ 0.3 ms (15 % of the 2 ms period), 10 % rows lost
IRREGULAR = RealSensors(stamp_jitter_s=0.0003, drop_fraction=0.1)
PLANT_RADIUS = {"radius": 0.035}


def stretched_calf_model(scale: float, folder: Path) -> Path:
    """Return the nominal MJCF with every foot (geom and site) ``scale`` times further from the knee."""
    text = re.sub(r"<!--.*?-->", "", default_model_path().read_text(), flags=re.S)
    z = -0.213 * scale  # go1.xml: foot at 0 0 -0.213 in the calf body
    text = re.sub(r'(<(?:geom|site) name="(?:FR|FL|RR|RL)_foot"[^>]*?)pos="0 0 -0.213"', rf'\1pos="0 0 {z:.6f}"', text)
    path = folder / f"go1_calf_{scale:g}.xml"
    path.write_text(text.replace('meshdir="', f'meshdir="{default_model_path().parent}/'))
    return path


def leg_odometry(robot: RobotModel, log: TwinLog) -> tuple[np.ndarray, np.ndarray]:
    """Return the stance-weighted base velocity leg kinematics of ``robot`` imply on ``log`` (true attitude, dq)."""
    rot = rotation_matrices(log.gt_quat)
    kin = leg_kinematics(robot, log.q, contact_point_offset(rot, 0.02))
    ours = {int(v): i for i, v in enumerate(robot.v_index)}
    cols = np.array([[ours[int(c)] for c in leg] for leg in kin.leg_cols])
    _, vel = foot_measurements(rot, kin, log.dq[:, cols], log.gt_angvel)
    trust = contact_trust(log.contact, float(log.t[1] - log.t[0]), 0.02)
    return leg_velocity(vel, filter_weights(trust, KalmanConfig().swing_scale))  # weighed as the filter does


def true_scale(log: TwinLog, scale: float, folder: Path, nominal: RobotModel) -> float:
    """Return the least-squares ratio (horizontal) of the plant's leg odometry to the nominal model's."""
    if scale == 1.0:
        return 1.0
    v_nom, ok = leg_odometry(nominal, log)
    v_true, _ = leg_odometry(load_robot(stretched_calf_model(scale, folder)), log)
    keep = ok & (log.t >= SKIP_S)
    return float(np.sum(v_true[keep, :2] * v_nom[keep, :2]) / np.sum(v_nom[keep, :2] ** 2))


def stance_slip(robot: RobotModel, log: TwinLog, radius: float) -> dict[str, float]:
    """Return the mean and RMS forward velocity (m/s) of the stance feet's contact points (true attitude, twist, dq),
    while walking (|commanded vx| > 0.2 m/s, after 1 s), and the share of stance samples sliding faster than 5 cm/s."""
    rot = rotation_matrices(log.gt_quat)
    kin = leg_kinematics(robot, log.q, contact_point_offset(rot, radius))
    ours = {int(v): i for i, v in enumerate(robot.v_index)}
    cols = np.array([[ours[int(c)] for c in leg] for leg in kin.leg_cols])
    _, implied = foot_measurements(rot, kin, log.dq[:, cols], log.gt_angvel)  # base velocity each foot implies
    fwd = np.einsum("nla,na->nl", log.gt_linvel[:, None, :] - implied, rot[:, :, 0])  # the contact point's own
    stance = (contact_trust(log.contact, float(log.t[1] - log.t[0]), 0.02) >= 1.0) & (
        (log.t > 1.0) & (np.abs(log.b_ex[:, 0]) > 0.2))[:, None]  # fmt: skip
    s = fwd[stance]
    return {"mean_mps": round(float(np.mean(s)), 4), "rms_mps": round(float(np.sqrt(np.mean(s**2))), 4),
            "share_over_5cm_s": round(float(np.mean(np.abs(s) > 0.05)), 4)}  # fmt: skip


def tilt_diagnosis(run: Run, robot: RobotModel, effect: str = "imu_mount_tilt") -> dict[str, object]:
    """Return the ``effect`` candidate of the kinematic diagnosis, against the reference and without it."""
    from rina_logs.diagnose.kinematic import diagnose_kinematics

    bare = Run(table=run.table.drop(columns=[c for c in run.table.columns if c.startswith("gt_")]), meta=run.meta)
    out: dict[str, object] = {}
    for key, source in (("reference", run), ("no_reference", bare)):
        tilt = next(e for e in diagnose_kinematics(source, robot) if e.effect == effect)
        out[key] = {k: v for k, v in tilt.to_json().items() if k != "note"}
    return out


def figures(run: Run, robot: RobotModel, calibrate: bool, imu_tilt: bool = True,
            acc_scale: bool = True) -> dict[str, object]:  # fmt: skip
    """Return RMSE (smoothed, causal), path-length ratio, attitude error and the calibration record of one estimate."""
    start = time.perf_counter()
    # without the states: neither the calibration nor the slip gate (the estimator as it was before issue 15)
    out = estimate_run(run, robot, EstimateConfig(calibrate=calibrate, slip_gate=calibrate, imu_tilt=imu_tilt,
                                                        acc_scale=acc_scale))  # fmt: skip
    wall = time.perf_counter() - start
    keep = out.t >= SKIP_S
    keep[-2:] = False
    gt = out.array("gt_linvel")[keep]

    def rmse(group: str) -> float:
        return float(np.sqrt(np.mean(np.sum((out.array(group)[keep] - gt) ** 2, axis=1))))

    def path(pos: np.ndarray) -> float:
        sub = pos[keep][:: max(1, round(0.2 * out.meta.sample_rate_hz))]  # 0.2 s steps: the walked path, not the sway
        return float(np.sum(np.linalg.norm(np.diff(sub[:, :2], axis=0), axis=1)))

    # the trunk's up direction (trunk frame) against the truth's: the attitude error a tilted IMU leaves
    up = np.cross(
        rotation_matrices(out.array("est_quat")[keep])[:, 2], rotation_matrices(out.array("gt_quat")[keep])[:, 2]
    )
    stage = out.meta.stage("estimate")
    calib = stage.params["calibration"][0] if stage is not None else {}  # type: ignore[index]
    return {"rmse_mps": round(rmse("est_linvel"), 5), "rmse_causal_mps": round(rmse("est_linvel_causal"), 5),
            "path_ratio": round(path(out.array("est_pos")) / path(out.array("gt_pos")), 5),
            "estimate_s": round(wall, 3),
            "attitude_rms_deg": round(float(np.rad2deg(np.sqrt(np.mean(np.sum(up**2, axis=1))))), 4),
            "calibration": {k: v for k, v in calib.items() if k != "rows"}}  # type: ignore[union-attr]  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    """Run the cases, print the JSON figures; return 0."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=None, help="seconds of the indoor profile (default: all, 63 s)")
    ap.add_argument("--cases", default=",".join(CASES), help=f"comma-separated among {','.join(CASES)}")
    args = ap.parse_args(argv)
    robot = load_robot()
    preset = get_preset("ros2-standard")
    result: dict[str, object] = {"benchmark": "estimator_realism", "profile": "indoor", "duration_s": args.duration}
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        logs: dict[str, TwinLog] = {}
        for case in args.cases.split(","):
            effect = CASES[case]
            scenario = get_scenario("mount").with_overrides(
                twin="legacy", effects=(parse_effect(effect, declared=False),) if effect else ()
            )
            t0 = time.perf_counter()
            if effect not in logs:  # the same plant's log is simulated once (clean, real and irregular share it)
                logs[effect] = simulate(scenario, duration=args.duration, seed=0)
            log = logs[effect]
            sim_s = time.perf_counter() - t0
            if case in ("real", "irregular"):
                path = write_real_sensors(log, folder / f"{case}.csv", IRREGULAR if case == "irregular" else None)
            else:
                path = log.write(folder / f"{case}.mcap")
            run = import_log(path, preset)
            scale = 1.06 if case == "calf" else 1.0
            with_states, without = figures(run, robot, True), figures(run, robot, False)
            extra: dict[str, object] = {}
            if case == "tilt":
                extra["states_without_tilt"] = figures(run, robot, True, imu_tilt=False)
            if case in ("tilt", "clean"):
                extra["tilt_diagnosis"] = tilt_diagnosis(estimate_run(run, robot), robot)
            if case.startswith("accz"):
                extra["states_without_acc_scale"] = figures(run, robot, True, acc_scale=False)
            if case.startswith("accz") or case == "clean":
                extra["acc_scale_diagnosis"] = tilt_diagnosis(estimate_run(run, robot), robot, "accelerometer_scale")
            if case == "irregular":  # the same log's regular real sensor set, estimated here as the baseline
                regular = figures(import_log(write_real_sensors(log, folder / "regular.csv"), preset), robot, True)
                extra["regular_stamps"] = regular
                extra["rmse_ratio_irregular_over_regular"] = round(float(with_states["rmse_mps"]) /  # type: ignore[arg-type]
                                                                   float(regular["rmse_mps"]), 4)  # type: ignore[arg-type]  # fmt: skip
            result[case] = {
                "effect": effect or None, "sensors": "real" if case in ("real", "irregular") else "full",
                "fell": log.fell, "simulate_s": round(sim_s, 2),
                "true_leg_scale": round(true_scale(log, scale, folder, robot), 5),
                "stance_slip": stance_slip(robot, log, PLANT_RADIUS.get(case, 0.02)),
                "with_states": with_states, "without_states": without, **extra,
                "rmse_ratio_with_over_without": round(float(with_states["rmse_mps"]) / float(without["rmse_mps"]), 4),  # type: ignore[arg-type]
            }  # fmt: skip
            print(json.dumps({case: result[case]}), file=sys.stderr)
    print(json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
