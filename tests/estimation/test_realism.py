"""Issue 15: estimator states learned from the log, real sensor sets, and the twin plant effects behind them."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import pandas as pd
import pytest

from rina_logs.errors import ConfigError
from rina_logs.estimation.calibration import fit_leg_imu
from rina_logs.estimation.config import EstimateConfig
from rina_logs.estimation.pipeline import estimate_run
from rina_logs.estimation.sensors import detect_held, judge_foot_force, mahony
from rina_logs.replay.twin.effects import parse_effect
from rina_logs.replay.twin.plant import build_plant
from rina_logs.replay.twin.scenarios import get_scenario
from rina_logs.replay.twin.twinlog import TwinLog
from rina_logs.robots.model import RobotModel
from rina_logs.run import Run

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
import estimator_realism as bench

SECONDS = 12.0  # start, 8 s forward at 0.5 m/s, stop, the start of the backward segment
_LOGS: dict[str, TwinLog] = {}


def twin_log(effect: str, duration: float = SECONDS) -> TwinLog:
    """Return (cached) the log of the indoor profile's first ``duration`` s with ``effect`` undeclared."""
    key = f"{effect}@{duration}"
    if key not in _LOGS:
        from rina_logs.replay.twin.sim import simulate

        scenario = get_scenario("mount").with_overrides(
            twin="legacy", effects=(parse_effect(effect, declared=False),) if effect else ()
        )
        _LOGS[key] = simulate(scenario, duration=duration, seed=0)
        assert not _LOGS[key].fell
    return _LOGS[key]


def imported(log: TwinLog, folder: Path, real: bool) -> Run:
    from rina_logs.importers.pipeline import import_log
    from rina_logs.importers.presets import get_preset
    from rina_logs.replay.twin.sensors import write_real_sensors

    path = write_real_sensors(log, folder / "real.csv") if real else log.write(folder / "full.mcap")
    run: Run = import_log(path, get_preset("ros2-standard"))
    return run


def calibration(run: Run) -> dict[str, Any]:
    """Return the first segment's calibration record of an estimated Run."""
    stage = run.meta.stage("estimate")
    assert stage is not None
    records: Any = stage.params["calibration"]
    out: dict[str, Any] = records[0]
    return out


# --- units ------------------------------------------------------------------------------------------------------


def test_held_rows_are_found_and_interpolated() -> None:
    t = np.arange(1000, dtype=np.float64) * 0.002
    truth = np.stack([np.sin(3 * t), np.cos(2 * t)], axis=1).astype(np.float64)
    held = truth.copy()
    held[1::2] = held[0:-1:2]  # a 250 Hz sensor on a 500 Hz clock
    filled, report = detect_held(t, held)
    assert report.filled and report.share == pytest.approx(0.5, abs=0.002)
    assert report.rate_hz == pytest.approx(250.0, rel=0.01)
    assert np.max(np.abs(filled[:-1] - truth[:-1])) < 1e-4  # interpolation error of a smooth signal
    assert np.max(np.abs(held - truth)) > 5e-3  # what holding would have left
    same, none = detect_held(t, truth)
    assert not none.filled and same is truth


def test_foot_force_unit_judged_from_the_data() -> None:
    rng = np.random.default_rng(0)
    n = 4000
    phase = (np.arange(n) // 150) % 2
    stance = np.stack([phase, 1 - phase, 1 - phase, phase], axis=1).astype(bool)  # a trot
    weight = 13.5 * 9.81
    newtons = np.where(stance, weight / 2, 0.0) + rng.normal(0, 1.0, (n, 4))
    judged = judge_foot_force(newtons, weight)
    assert judged.unit == "N" and judged.weight_ratio == pytest.approx(1.0, abs=0.05)
    counts = np.round(np.array([18.0, 42, 27, 35]) + np.array([2.6, 3.1, 2.2, 2.9]) * newtons)
    judged = judge_foot_force(counts, weight)
    assert judged.unit == "counts"
    norm = judged.normalised(counts)
    assert np.all(np.abs(norm[~stance]) < 0.1) and np.all(np.abs(norm[stance] - 1.0) < 0.1)


def test_attitude_filter_recovers_tilt_from_gravity_despite_a_gyro_bias() -> None:
    n, dt = 5000, 0.002
    roll = 0.1
    f = np.tile([0.0, 9.81 * np.sin(roll), 9.81 * np.cos(roll)], (n, 1))
    gyro = np.tile([0.002, -0.002, 0.0], (n, 1))  # biased, the body is still
    quat = mahony(gyro, f, dt, np.array([1.0, 0.0, 0.0, 0.0]), time_constant_s=1.0)
    est_roll = 2 * np.arctan2(quat[-1, 1], quat[-1, 0])
    assert est_roll == pytest.approx(roll, abs=0.005)


def test_leg_imu_fit_recovers_scale_and_bias() -> None:
    rng = np.random.default_rng(1)
    n, dt = 20000, 0.002
    t = np.arange(n) * dt
    yaw = 0.3 * np.sin(0.2 * t)
    rot = np.zeros((n, 3, 3))
    rot[:, 0, 0], rot[:, 0, 1], rot[:, 1, 0], rot[:, 1, 1], rot[:, 2, 2] = (np.cos(yaw), -np.sin(yaw), np.sin(yaw),
                                                                            np.cos(yaw), 1.0)  # fmt: skip
    v = np.stack([0.5 * np.clip(np.sin(0.4 * t) * 3, -1, 1), 0.2 * np.sin(0.7 * t), 0.0 * t], axis=1)
    acc_true = np.gradient(v, dt, axis=0)
    bias = np.array([0.1, -0.05, 0.12])
    acc_world = acc_true + np.einsum("nij,j->ni", rot, bias)  # the IMU reads the bias in its own (base) frame
    scale = 1.05
    v_leg = v / scale + rng.normal(0, 0.05, v.shape)
    fit = fit_leg_imu(acc_world, rot, v_leg, np.ones(n, bool), dt, 2.0)
    assert fit.scale == pytest.approx(scale, abs=0.01)
    assert np.allclose(fit.acc_bias, bias, atol=0.02)
    assert fit.scale_std < 0.02 and abs(fit.scale - scale) < 4 * fit.scale_std + 0.005
    assert fit.causal_scale[0] == 1.0 and fit.causal_scale[-1] == pytest.approx(scale, abs=0.02)


def test_config_rejects_bad_count_thresholds() -> None:
    with pytest.raises(ConfigError, match="count_off"):
        EstimateConfig(count_on=0.2, count_off=0.3)


# --- twin plant effects -----------------------------------------------------------------------------------------


def _lowest_sole(plant_effect: str) -> tuple[float, float, mujoco.MjModel, np.ndarray]:
    effects = (parse_effect(plant_effect),) if plant_effect else ()
    scenario = get_scenario("mount").with_overrides(twin="legacy", effects=effects)
    plant = build_plant(scenario)
    m, d, feet = plant.model, plant.data, plant.index.foot_geom
    sole = float(np.min(d.geom_xpos[feet, 2] - m.geom_size[feet, 0]))
    return sole, float(m.geom_pos[feet[0], 2]), m, feet


def test_calf_scale_and_foot_radius_move_the_soles_and_start_as_deep() -> None:
    sole0, foot0, _, _ = _lowest_sole("")
    sole, foot, m, feet = _lowest_sole("calf_scale:scale=1.06")
    assert foot == pytest.approx(1.06 * foot0)
    assert sole == pytest.approx(sole0, abs=1e-6)  # the keyframe was raised by the longer leg
    sole, _, m, feet = _lowest_sole("foot_radius:legs=FR+FL,radius=0.03")
    assert m.geom_size[feet, 0].tolist() == [0.03, 0.03, 0.02, 0.02]
    assert sole == pytest.approx(sole0, abs=1e-6)
    _, _, m, feet = _lowest_sole("foot_contact:timeconst=0.05,dmin=0.5")
    assert np.allclose(m.geom_solref[feet], [0.05, 1.0]) and np.allclose(m.geom_solimp[feet, 0], 0.5)
    with pytest.raises(ConfigError, match="outside"):
        parse_effect("calf_scale:scale=3")


# --- estimation on the twin ---------------------------------------------------------------------------------------


def _rmse(run: Run, group: str) -> float:
    keep = run.t >= 0.5
    keep[-2:] = False
    return float(np.sqrt(np.mean(np.sum((run.array(group)[keep] - run.array("gt_linvel")[keep]) ** 2, axis=1))))


def test_longer_calves_scale_learned_and_velocity_better(robot: RobotModel, tmp_path: Path) -> None:
    log = twin_log("calf_scale:scale=1.06")
    run = imported(log, tmp_path, real=False)
    with_states = estimate_run(run, robot)
    without = estimate_run(run, robot, EstimateConfig(calibrate=False))
    calib = calibration(with_states)
    true = bench.true_scale(log, 1.06, tmp_path, robot)
    print(
        f"calf 1.06, {SECONDS} s: RMSE with {_rmse(with_states, 'est_linvel'):.4f} without "
        f"{_rmse(without, 'est_linvel'):.4f}; scale {calib['leg_scale']} ± {calib['leg_scale_std']} true {true:.4f}"
    )
    assert 1.015 < true < 1.04  # the calf is about half the leg's sweep
    assert abs(calib["leg_scale"] - true) < 0.02 * true
    assert _rmse(with_states, "est_linvel") <= 0.03
    assert _rmse(with_states, "est_linvel") < 0.7 * _rmse(without, "est_linvel")
    assert _rmse(with_states, "est_linvel_causal") <= _rmse(without, "est_linvel_causal") + 0.002


def test_slipping_floor_states_do_no_harm(robot: RobotModel, tmp_path: Path) -> None:
    """μ = 0.35: feet slide at touchdown; the fit weighs feet as the filter does, so no spurious scale is applied."""
    run = imported(twin_log("foot_friction:mu=0.35"), tmp_path, real=False)
    with_states = estimate_run(run, robot)
    without = estimate_run(run, robot, EstimateConfig(calibrate=False, slip_gate=False))
    calib = calibration(with_states)
    print("slip:", {g: (_rmse(with_states, g), _rmse(without, g)) for g in ("est_linvel", "est_linvel_causal")}, calib)
    assert calib["leg_scale_applied"] == 1.0 and abs(calib["leg_scale"] - 1.0) < 0.01
    for group in ("est_linvel", "est_linvel_causal"):
        assert _rmse(with_states, group) <= 1.05 * _rmse(without, group) + 2e-4
    from rina_logs.diagnose.kinematic import diagnose_kinematics

    # nor does the diagnosis name a leg-odometry effect that is not there (it weighs the feet like the filter)
    assert not any(e.found for e in diagnose_kinematics(with_states, robot))


def test_slipping_stance_foot_is_gated_and_a_scale_is_not_slip() -> None:
    from rina_logs.estimation.slip import filter_weights, slipping

    rng = np.random.default_rng(3)
    n, dt = 6000, 0.002
    t = np.arange(n) * dt
    v = np.stack([0.5 * np.clip(np.sin(0.5 * t) * 3, -1, 1), 0.1 * np.sin(0.9 * t), 0.0 * t], axis=1)
    acc = np.gradient(v, dt, axis=0) + rng.normal(0, 0.3, v.shape)
    phase = (np.arange(n) // 100) % 2
    contact = np.stack([phase, 1 - phase, 1 - phase, phase], axis=1).astype(bool)  # a trot, 0.2 s stances
    weight = filter_weights(np.where(contact, 1.0, 0.0), 1e6)
    foot_vel = v[:, None, :] + rng.normal(0, 0.02, (n, 4, 3))
    slide = np.zeros((n, 4), bool)
    for start in range(300, n, 1000):  # FR slides 0.3 m/s for 60 ms in one stance every 2 s
        s0 = start + int(np.argmax(contact[start:, 0]))
        slide[s0 + 20 : s0 + 50, 0] = True
    foot_vel[slide[:, 0], 0, 0] -= 0.3
    found, gate = slipping(foot_vel, weight, acc, dt)
    assert np.mean(found[slide]) > 0.9  # the slides are found
    assert np.mean(found[contact & ~slide]) < 0.005  # and almost nothing else
    assert np.all(gate < 0.2)
    # a leg odometry that under-reads by a quarter moves the consensus with it: not slip
    found, _ = slipping(0.75 * foot_vel, weight, acc, dt)
    assert np.mean(found[contact & ~slide]) < 0.005


def test_real_sensor_set_estimates_within_5cm_per_s(robot: RobotModel, tmp_path: Path) -> None:
    log = twin_log("calf_scale:scale=1.06")
    run = imported(log, tmp_path, real=True)
    for group in ("dq", "tau_meas", "tau_cmd", "imu_quat"):
        assert not run.has(group)
    out = estimate_run(run, robot)
    stage = out.meta.stage("estimate")
    assert stage is not None
    params, calib = stage.params, calibration(out)
    print("real sensors:", _rmse(out, "est_linvel"), _rmse(out, "est_linvel_causal"), calib)
    assert params["foot_force_unit"] == "counts" and str(params["foot_force_use"]).startswith("contacts only")
    from rina_logs.dynamics_stage import dynamics_run

    with pytest.raises(ConfigError, match="raw sensor counts, not newtons"):
        dynamics_run(out, robot, stance_prior="foot_force")
    dyn = dynamics_run(out, robot)[0].meta.stage("dynamics")
    assert dyn is not None and dyn.params["stance_prior"] == "none"  # auto: counts are not a force split
    assert calib["imu_held_interpolated"] and calib["imu_held_share"] == pytest.approx(0.5, abs=0.01)
    assert calib["gyro_bias_fit"][2] == pytest.approx(0.002, abs=0.001)  # the twin's yaw-rate bias
    assert any("sample-and-held" in n for n in out.meta.notes) and any("counts" in n for n in out.meta.notes)
    assert _rmse(out, "est_linvel") <= 0.05
    without = estimate_run(run, robot, EstimateConfig(calibrate=False, slip_gate=False))
    assert _rmse(out, "est_linvel_causal") <= _rmse(without, "est_linvel_causal") + 2e-4  # the causal states do no harm
    gt_contact = log.foot_force > 1.0
    agree = np.mean((out.array("contact") > 0.5)[250:] == gt_contact[250:])
    assert agree > 0.95


@pytest.mark.slow
def test_indoor_profile_acceptance() -> None:
    """The full indoor profile: calves 6 % longer, and a μ = 0.35 floor (benchmarks/estimator_realism.py)."""
    import json
    import subprocess

    out = subprocess.run([sys.executable, str(Path(bench.__file__)), "--cases", "calf,slip"], check=True,
                         capture_output=True, text=True, timeout=1800)  # fmt: skip
    res: dict[str, Any] = json.loads(out.stdout)
    calf, slip = res["calf"], res["slip"]
    assert calf["with_states"]["rmse_mps"] <= 0.03
    assert abs(calf["with_states"]["path_ratio"] - 1.0) <= 0.02
    assert abs(calf["with_states"]["calibration"]["leg_scale"] / calf["true_leg_scale"] - 1.0) <= 0.02
    # the μ = 0.35 floor: the states do no harm (no spurious scale from touchdown slides), smoothed and causal
    for key in ("rmse_mps", "rmse_causal_mps"):
        assert slip["with_states"][key] <= 1.05 * slip["without_states"][key] + 2e-4, (key, slip)
        assert calf["with_states"][key] <= calf["without_states"][key] + 2e-4, (key, calf)
    assert slip["with_states"]["calibration"]["leg_scale_applied"] == 1.0


@pytest.mark.acceptance  # ~11 s: two twin logs; the foot-radius diagnosis keeps the kinematic path in make test
def test_kinematic_diagnosis_names_the_scale_on_longer_calves_and_nothing_on_a_clean_log(
    robot: RobotModel, tmp_path: Path
) -> None:
    from rina_logs.diagnose.kinematic import diagnose_kinematics, observability_warnings

    found = {}
    for name, effect in (("calf", "calf_scale:scale=1.06"), ("clean", "")):
        (tmp_path / name).mkdir()
        run = estimate_run(imported(twin_log(effect), tmp_path / name, real=False), robot)
        effects = {e.effect: e for e in diagnose_kinematics(run, robot)}
        print(name, [e.to_json() for e in effects.values()])
        found[name] = effects
        assert observability_warnings(run) == []  # newtons from the foot sensors
    scale = found["calf"]["leg_odometry_scale"]
    assert scale.found and 1.01 < scale.value[0] < 1.05
    assert "reference" in scale.metric and scale.after < 0.5 * scale.before  # held out, against gt_linvel
    assert not any(e.found for e in found["clean"].values())  # the foot radius among them
    radius = found["calf"]["foot_radius"]
    # longer calves never come out as a foot radius alone: the scale is named, or the note says which are confused
    assert not (radius.found and not scale.found)
    if radius.found:
        assert "cannot be told apart" in radius.note and radius.note == scale.note


def test_kinematic_diagnosis_fits_a_larger_foot_radius(robot: RobotModel, tmp_path: Path) -> None:
    """Feet of 35 mm instead of 20 mm: Δr = 15 mm recovered within ±3 mm from the IMU–leg consistency alone."""
    from rina_logs.diagnose.kinematic import diagnose_kinematics
    from rina_logs.run import Run

    run = estimate_run(imported(twin_log("foot_radius:radius=0.035"), tmp_path, real=False), robot)
    bare = Run(table=run.table.drop(columns=[c for c in run.table.columns if c.startswith("gt_")]),
               meta=run.meta, path=run.path)  # fmt: skip
    effects = {e.effect: e for e in diagnose_kinematics(bare, robot, foot_radius=0.02)}
    print({k: e.to_json() for k, e in effects.items()})
    radius, scale = effects["foot_radius"], effects["leg_odometry_scale"]
    assert abs(radius.value[0] - 0.015) < 0.003 and radius.std[0] < 0.003
    assert radius.found and "consistency" in radius.metric and radius.after <= 0.9 * radius.before
    # the scale explains this log as well (a steady trot's shank pitch rate follows its speed): said, not hidden
    assert not scale.found or ("cannot be told apart" in radius.note and radius.note == scale.note)


def test_scale_or_radius_named_only_when_the_held_out_data_tell_them_apart() -> None:
    from rina_logs.diagnose.kinematic import KinematicEffect, _choose

    def cand(name: str, after: float) -> KinematicEffect:
        return KinematicEffect(name, [1.0], [0.1], "m/s", 0.01, after, True)

    scale, radius = _choose(cand("leg_odometry_scale", 0.004), cand("foot_radius", 0.002))
    assert radius.found and not scale.found and "foot_radius explains the held-out data better" in scale.note
    scale, radius = _choose(cand("leg_odometry_scale", 0.0025), cand("foot_radius", 0.002))
    assert scale.found and radius.found and "cannot be told apart" in scale.note
    scale, radius = _choose(cand("leg_odometry_scale", 0.002), cand("foot_radius", 0.009))
    assert scale.found and not radius.found and scale.effect == "leg_odometry_scale"


def test_diagnosis_warns_when_the_stance_force_split_is_not_observable(robot: RobotModel, tmp_path: Path) -> None:
    from rina_logs.diagnose.kinematic import observability_warnings
    from rina_logs.run import Run

    run = imported(twin_log("calf_scale:scale=1.06"), tmp_path, real=False)
    bare = Run(table=run.table.drop(columns=[c for c in run.table.columns if c.startswith("foot_force")]),
               meta=run.meta, path=run.path)  # fmt: skip
    (warning,) = observability_warnings(estimate_run(bare, robot))
    assert "contacts not measured" in warning and "no foot-force channel" in warning
    assert "torque" in warning  # where the contacts came from instead


def test_twin_cli_writes_the_real_sensor_set(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from rina_logs.cli import main

    out = tmp_path / "real.csv"
    assert main(["twin", "run", "--scenario", "mount", "--profile", "stand", "--duration", "0.6", "--sensors", "real",
                 "--effect", "foot_radius:radius=0.025", "--no-progress", "--out", str(out)]) == 0  # fmt: skip
    header = out.read_text().splitlines()[1].split(",")
    assert "q_FR_hip" in header and "foot_force_FR" in header and "gt_linvel_x" in header
    assert not any(h.startswith(("dq_", "tau_", "imu_quat")) for h in header)
    capsys.readouterr()
    assert main(["twin", "run", "--scenario", "mount", "--duration", "0.2", "--sensors", "real", "--no-progress",
                 "--out", str(tmp_path / "real.mcap")]) == 2  # fmt: skip
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and "--sensors real writes a CSV" in err and "\n" not in err


# --- IMU mounting tilt --------------------------------------------------------------------------------------------


def _trot_feet(n: int, rng: np.random.Generator) -> tuple[Any, Any]:
    """Return trunk-frame contact points (N, 4, 3) of a trot on level ground under a swaying trunk, and the
    trunk's attitude (N, 3, 3): the feet are put on the z = 0 plane and seen from the trunk."""
    from rina_logs.orientation import mount_rotation

    t = np.arange(n) * 0.002
    roll, pitch, yaw = 0.03 * np.sin(9 * t), 0.02 * np.sin(7 * t + 1), 0.4 * t
    rz = np.stack([np.stack([np.cos(yaw), -np.sin(yaw), 0 * t], 1), np.stack([np.sin(yaw), np.cos(yaw), 0 * t], 1),
                   np.stack([0 * t, 0 * t, 1 + 0 * t], 1)], axis=1)  # fmt: skip
    rot = rz @ np.stack([mount_rotation(float(r), float(p)) for r, p in zip(roll, pitch, strict=True)])
    world = np.array([[0.19, -0.13, 0.0], [0.19, 0.13, 0.0], [-0.19, -0.13, 0.0], [-0.19, 0.13, 0.0]])
    base = np.array([0.0, 0.0, 0.3]) + rng.normal(0, 0.01, (n, 3))
    feet = np.einsum("nji,nlj->nli", rot, world[None] + rng.normal(0, 0.005, (n, 4, 3)) - base[:, None])
    return feet + rng.normal(0, 0.002, feet.shape), rot


def test_mount_tilt_fit_recovers_the_tilt_from_the_feet_plane() -> None:
    from rina_logs.estimation.mount import fit_mount_tilt
    from rina_logs.orientation import mount_rotation

    rng = np.random.default_rng(5)
    n = 5000
    feet, rot = _trot_feet(n, rng)
    phase = (np.arange(n) // 100) % 2
    planted = np.stack([phase, 1 - phase, 1 - phase, phase], axis=1).astype(bool)  # two diagonals: roll and pitch
    truth = np.deg2rad([1.5, -2.5])
    tilted = fit_mount_tilt(rot @ mount_rotation(*truth), feet, planted, 0.002)  # world-from-IMU = R_b R_m
    assert tilted.applied
    np.testing.assert_allclose(tilted.tilt, truth, atol=np.deg2rad(0.05))
    assert np.all(tilted.tilt_std < np.deg2rad(0.1))
    assert tilted.residual_rms < 0.5 * tilted.residual_rms_untilted  # down to the feet's own 5 mm height noise
    level = fit_mount_tilt(rot, feet, planted, 0.002)
    assert not level.applied and np.hypot(*level.tilt) < np.deg2rad(0.1)
    # one diagonal only (a pace-like gait on one pair): the other direction is not seen, the tilt has no footing
    one = fit_mount_tilt(rot @ mount_rotation(*truth), feet, planted & np.array([True, False, False, True]), 0.002)
    assert one.rows == np.count_nonzero(planted[:, 0])
    assert json_ready(one.to_json())


def json_ready(record: dict[str, Any]) -> bool:
    import json

    return bool(json.loads(json.dumps(record)) == record)


@pytest.mark.acceptance  # ~30 s (a 12 s twin log, three estimates, three diagnoses); the fit, the twin effect and the
# no-tilt case stay in make test
def test_tilted_imu_is_fitted_estimated_and_diagnosed(robot: RobotModel, tmp_path: Path) -> None:
    """An IMU 2° roll, −3° pitch off the trunk: the estimator takes it out, the diagnosis names it within 0.5°."""
    from rina_logs.diagnose.kinematic import diagnose_kinematics
    from rina_logs.orientation import normalize_quaternions, rotation_matrices

    run = imported(twin_log("imu_mount_tilt:roll=2,pitch=-3"), tmp_path, real=False)
    with_tilt = estimate_run(run, robot)
    without = estimate_run(run, robot, EstimateConfig(imu_tilt=False))
    calib = calibration(with_tilt)
    print("tilt:", calib["imu_tilt_deg"], calib["imu_tilt_std_deg"], _rmse(with_tilt, "est_linvel"),
          _rmse(without, "est_linvel"))  # fmt: skip
    assert calib["imu_tilt_applied"]
    np.testing.assert_allclose(calib["imu_tilt_deg"], [2.0, -3.0], atol=0.1)
    assert any("IMU frame tilted" in note for note in with_tilt.meta.notes)
    assert _rmse(with_tilt, "est_linvel") < 0.8 * _rmse(without, "est_linvel")
    assert _rmse(with_tilt, "est_linvel_causal") < _rmse(without, "est_linvel_causal")

    def attitude_error_deg(out: Run) -> float:
        up = [rotation_matrices(normalize_quaternions(out.array(g)))[:, 2] for g in ("est_quat", "gt_quat")]
        return float(np.rad2deg(np.sqrt(np.mean(np.sum(np.cross(*up) ** 2, axis=1)))))

    assert attitude_error_deg(without) > 3.4 and attitude_error_deg(with_tilt) < 0.2  # 3.6° = hypot(2, 3)
    bare = Run(table=with_tilt.table.drop(columns=[c for c in with_tilt.table.columns if c.startswith("gt_")]),
               meta=with_tilt.meta, path=with_tilt.path)  # fmt: skip
    for source in (with_tilt, without, bare):  # from the estimate that took the tilt out, one that did not, no gt
        effects = {e.effect: e for e in diagnose_kinematics(source, robot)}
        tilt = effects["imu_mount_tilt"]
        assert tilt.found and "not separable" in tilt.note
        np.testing.assert_allclose(tilt.value, [2.0, -3.0], atol=0.5)
        assert tilt.after < 0.2 * tilt.before
        assert ("gt_quat" in tilt.metric) == (source is not bare)
        # taken out of the attitude, the accelerometer shows no phantom bias
        assert not effects["accelerometer_bias"].found


def test_no_tilt_is_reported_where_there_is_none(robot: RobotModel, tmp_path: Path) -> None:
    from rina_logs.diagnose.kinematic import diagnose_kinematics

    run = estimate_run(imported(twin_log("calf_scale:scale=1.06"), tmp_path, real=False), robot)
    calib = calibration(run)
    assert not calib["imu_tilt_applied"] and np.hypot(*calib["imu_tilt_deg"]) < 0.1
    tilt = {e.effect: e for e in diagnose_kinematics(run, robot)}["imu_mount_tilt"]
    assert not tilt.found and np.hypot(*tilt.value) < 0.1


# --- irregular stamps ---------------------------------------------------------------------------------------------


def test_stamps_judged_resampled_and_put_back() -> None:
    from rina_logs.estimation.stamps import back_to_rows, judge_stamps, resample_table, uniform_grid

    rng = np.random.default_rng(2)
    regular = np.arange(2000) * 0.002
    assert not judge_stamps(regular).irregular and judge_stamps(regular).missing_rows == 0
    keep = np.sort(rng.choice(2000, 1800, replace=False))
    t = regular[keep] + rng.normal(0, 0.0003, keep.size)
    t.sort()
    rep = judge_stamps(t)
    assert rep.irregular and rep.period_s == pytest.approx(0.002, rel=0.02)
    assert rep.jitter_s == pytest.approx(0.0003 * np.sqrt(2), rel=0.25)  # a step is the difference of two stamps
    assert 150 < rep.missing_rows < 260  # 200 rows dropped (a jittered step sometimes hides or fakes one)
    grid = uniform_grid(t, rep.period_s)
    assert np.all(np.abs(np.diff(grid) - rep.period_s) < 1e-12) and grid[-1] <= t[-1]
    sine = np.sin(3 * t)
    held = np.repeat(np.sin(3 * t[::3]), 3)[: t.size]  # a sensor held over three rows
    table = pd.DataFrame({"t_ns": np.round(t * 1e9).astype(np.int64), "t": t, "a": sine, "h": held})
    res = resample_table(table, t, grid, [["h"]], [])
    np.testing.assert_allclose(res["a"], np.sin(3 * grid), atol=2e-4)
    # the hold's staircase is not interpolated into the grid: fresh rows only (lagging by the hold's phase)
    assert np.max(np.abs(np.diff(res["h"].to_numpy()))) < 3 * 0.002 * 3 * 1.5
    back = back_to_rows(grid, res[["a"]].to_numpy(), t)
    np.testing.assert_allclose(back[:, 0], sine, atol=2e-4)
    flags = back_to_rows(grid, (np.sin(3 * grid) > 0).astype(float)[:, None], t, "flag")
    assert np.mean(flags[:, 0] == (sine > 0)) > 0.99


def test_jittered_and_dropped_stamps_estimate_as_well_as_regular_ones(robot: RobotModel, tmp_path: Path) -> None:
    """Real sensor set, stamps jittered by σ 0.3 ms (15 % of the period) and 10 % of the rows lost."""
    from rina_logs.importers.pipeline import import_log
    from rina_logs.importers.presets import get_preset
    from rina_logs.replay.twin.sensors import RealSensors, write_real_sensors

    log = twin_log("calf_scale:scale=1.06")
    sensors = RealSensors(stamp_jitter_s=0.0003, drop_fraction=0.1)
    path = write_real_sensors(log, tmp_path / "irregular.csv", sensors)
    run = import_log(path, get_preset("ros2-standard"))
    assert 0.88 * len(log) < len(run) < 0.92 * len(log) and np.all(np.diff(run.t) > 0)
    regular = estimate_run(imported(log, tmp_path, real=True), robot)
    out = estimate_run(run, robot)
    stage = out.meta.stage("estimate")
    assert stage is not None and stage.params["segments"] == [[0, len(run)]]  # one segment: nothing split or lost
    calib = calibration(out)
    assert calib["stamps_resampled"] and not calibration(regular)["stamps_resampled"]
    assert 0.35 < calib["stamp_jitter_ms"] < 0.55 and calib["stamp_missing_rows"] > 0.08 * len(log)
    assert calib["imu_held_interpolated"]  # the 250 Hz hold is still seen through the lost rows
    notes = [n for n in out.meta.notes if "irregular stamps" in n]
    assert len(notes) == 1 and "ms period" in notes[0] and "missing" in notes[0]
    print("irregular:", _rmse(out, "est_linvel"), "regular:", _rmse(regular, "est_linvel"))
    assert np.isfinite(out.array("est_linvel")).all()
    assert _rmse(out, "est_linvel") <= 0.05
    assert _rmse(out, "est_linvel") <= 1.2 * _rmse(regular, "est_linvel")
    assert _rmse(out, "est_linvel_causal") <= 1.2 * _rmse(regular, "est_linvel_causal")
    assert abs(calib["leg_scale"] - calibration(regular)["leg_scale"]) < 0.01
    q = np.linalg.norm(out.array("est_quat"), axis=1)
    np.testing.assert_allclose(q, 1.0, atol=1e-9)


def test_twin_cli_writes_irregular_stamps(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from rina_logs.cli import main

    out = tmp_path / "irregular.csv"
    argv = ["twin", "run", "--scenario", "mount", "--profile", "stand", "--duration", "0.6", "--sensors", "real",
            "--stamp-jitter-ms", "0.2", "--drop-fraction", "0.2", "--no-progress", "--out", str(out)]  # fmt: skip
    assert main(argv) == 0
    lines = out.read_text().splitlines()
    assert '"drop_fraction": 0.2' in lines[0] and '"stamp_jitter_s": 0.0002' in lines[0]
    stamps = np.array([int(line.split(",")[0]) for line in lines[2:]])
    assert 0.7 * 300 < stamps.size < 0.9 * 300 and np.all(np.diff(stamps) > 0)
    assert np.std(np.diff(stamps)[np.diff(stamps) < 3e6]) > 1e5  # ns: jittered, not on the 2 ms grid
    for flags, message in ((["--drop-fraction", "0.7"], "--drop-fraction 0.7 must be in [0, 0.5)"),
                           (["--stamp-jitter-ms", "-1"], "--stamp-jitter-ms -1.0 must be in [0, 100] ms"),
                           (["--stamp-jitter-ms", "0.1", "--sensors", "full"], "need --sensors real")):  # fmt: skip
        capsys.readouterr()
        argv = ["twin", "run", "--scenario", "mount", "--duration", "0.2", "--sensors", "real", "--no-progress",
                "--force", "--out", str(out), *flags]  # fmt: skip
        assert main(argv) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith("error: ") and message in err and "\n" not in err, err


# --- foot radius: the twin's larger feet slide ----------------------------------------------------------------------


@pytest.mark.acceptance  # ~10 s: two 5 s twin logs
def test_twin_feet_roll_without_sliding_but_larger_feet_slide(robot: RobotModel) -> None:
    """The stance feet's contact points (true radius, true state): still on the nominal plant, sliding back on 35 mm
    feet (why the foot-radius correction does not lower the error against ground truth on that plant)."""
    nominal = bench.stance_slip(robot, twin_log("", 5.0), 0.02)
    larger = bench.stance_slip(robot, twin_log("foot_radius:radius=0.035", 5.0), 0.035)
    print("stance slip, nominal feet:", nominal, "35 mm feet:", larger)
    assert abs(nominal["mean_mps"]) < 0.005 and nominal["rms_mps"] < 0.01 and nominal["share_over_5cm_s"] < 0.01
    assert larger["mean_mps"] < -0.01 and larger["rms_mps"] > 3 * nominal["rms_mps"]


def report_text(folder: Path) -> str:
    return (folder / "report.md").read_text()


def test_state_only_recording_is_diagnosed_for_the_estimation_effects(tmp_path: Path) -> None:
    """No commanded torques: diagnose judges the kinematic and sensor candidates and says the rest was not fitted."""
    import json

    from rina_logs.cli import main
    from rina_logs.replay.twin.sensors import write_real_sensors

    raw = write_real_sensors(twin_log("calf_scale:scale=1.06"), tmp_path / "state.csv")
    assert main(["diagnose", str(raw), "--out", str(tmp_path / "diag")]) == 0  # a raw log: imported, estimated here
    record = json.loads((tmp_path / "diag" / "results.json").read_text())["runs"][0]
    assert record["effects"] == [] and record["dynamic_effects"] == "not fitted (no tau_cmd)"
    assert record["confidence"] == "low" and "no commanded torques" in record["warnings"][0]
    names = [e["effect"] for e in record["estimation_effects"]]
    assert names == ["leg_odometry_scale", "accelerometer_bias", "foot_radius", "imu_mount_tilt", "accelerometer_scale"]
    assert "accelerometer_scale" in report_text(tmp_path / "diag")
    assert all("heldout_before" in e and "heldout_after" in e for e in record["estimation_effects"])
    report = report_text(tmp_path / "diag")
    assert "no commanded torques" in report and "Estimation effects" in report
    # a second run over the same folder (resumed from its summary) gives the same record
    assert main(["diagnose", str(raw), "--out", str(tmp_path / "diag")]) == 0
    assert json.loads((tmp_path / "diag" / "results.json").read_text())["runs"][0] == record


# --- accelerometer scale ------------------------------------------------------------------------------------------


def test_accelerometer_z_scale_is_fitted_taken_out_and_diagnosed(robot: RobotModel, tmp_path: Path) -> None:
    """The IMU's z axis reads 4 % high: fitted from gravity within 0.5 %, divided out, named by the diagnosis."""
    from rina_logs.diagnose.kinematic import diagnose_kinematics

    run = imported(twin_log("accelerometer_scale:z=1.04"), tmp_path, real=False)
    with_scale = estimate_run(run, robot)
    without = estimate_run(run, robot, EstimateConfig(acc_scale=False))
    calib = calibration(with_scale)
    assert abs(calib["acc_scale_z"] / 1.04 - 1.0) < 0.005 and calib["acc_scale_z_std"] < 0.002
    assert calib["acc_scale_z_applied"] == calib["acc_scale_z"] and calib["acc_scale_cv_gain"] > 0.5
    assert "x not observable" in calib["acc_scale_note"] and "1 + b/g" in calib["acc_scale_note"]
    assert any("accelerometer z scale" in note for note in with_scale.meta.notes)
    assert "acc_scale_z" not in calibration(without)
    assert _rmse(with_scale, "est_linvel") <= 1.05 * _rmse(without, "est_linvel")
    bare = Run(table=with_scale.table.drop(columns=[c for c in with_scale.table.columns if c.startswith("gt_")]),
               meta=with_scale.meta, path=with_scale.path)  # fmt: skip
    for source in (with_scale, bare):
        effects = {e.effect: e for e in diagnose_kinematics(source, robot)}
        acc = effects["accelerometer_scale"]
        assert acc.found and abs(acc.value[0] / 1.04 - 1.0) < 0.005, acc
        assert acc.after < 0.1 * acc.before and ("gt_linvel" in acc.metric) == (source is not bare)
        # one gravity-axis error is not named twice: the bias is fitted on the corrected readings
        assert not effects["accelerometer_bias"].found


def test_no_accelerometer_scale_where_there_is_none(robot: RobotModel, tmp_path: Path) -> None:
    from rina_logs.diagnose.kinematic import diagnose_kinematics
    from rina_logs.estimation.accscale import fit_acc_scale

    run = estimate_run(imported(twin_log("calf_scale:scale=1.06"), tmp_path, real=False), robot)
    calib = calibration(run)
    assert calib["acc_scale_z_applied"] == 1.0 and abs(calib["acc_scale_z"] - 1.0) < 0.002
    acc = {e.effect: e for e in diagnose_kinematics(run, robot)}["accelerometer_scale"]
    assert not acc.found and abs(acc.value[0] - 1.0) < 0.002
    # too few windows: no value is claimed
    few = fit_acc_scale(np.broadcast_to(np.eye(3), (100, 3, 3)).copy(), np.tile([0.0, 0.0, 10.3], (100, 1)), 0.002)
    assert few.applied == 1.0 and not np.isfinite(few.scale_z_std)
