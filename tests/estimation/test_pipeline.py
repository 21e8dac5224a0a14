"""The estimate stage and command on imperfect logs: NaNs, gaps, no IMU attitude, no torques, unknown robot."""

from __future__ import annotations

import copy
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from rina_logs.cli import main
from rina_logs.dynamics_stage import NO_RESIDUAL_NOTE, dynamics_run
from rina_logs.errors import MissingField
from rina_logs.estimation.config import EstimateConfig
from rina_logs.estimation.pipeline import estimate_run
from rina_logs.files import sha256_file
from rina_logs.robots.model import RobotModel
from rina_logs.run import Run, columns, read_run, write_run

from .conftest import SKIP_S

TwinRun = Callable[[str], Run]


def _without(run: Run, *groups: str) -> Run:
    cols = [c for g in groups for c in columns(g)]
    return Run(table=run.table.drop(columns=cols), meta=copy.deepcopy(run.meta))


def _vel_rmse(run: Run, rows: np.ndarray) -> float:
    err = run.array("est_linvel")[rows] - run.array("gt_linvel")[rows]
    return float(np.sqrt(np.mean(np.sum(err**2, axis=1))))


def _f1(run: Run, rows: np.ndarray) -> float:
    est, gt = run.array("contact")[rows] > 0.5, run.array("gt_contact")[rows] > 0.5
    tp, fp, fn = np.sum(est & gt), np.sum(est & ~gt), np.sum(~est & gt)
    return float(2 * tp / (2 * tp + fp + fn))


def test_nan_rows_and_time_gaps_split_the_run_into_segments(twin_run: TwinRun, robot: RobotModel) -> None:
    run = twin_run("mount")
    table = run.table.copy()
    table.loc[1000:1049, columns("q")] = np.nan  # an encoder dropout: 50 rows
    table = table.drop(index=range(1800, 1900)).reset_index(drop=True)  # 0.2 s lost: a time gap
    holed = Run(table=table, meta=copy.deepcopy(run.meta)).flag_nonfinite()
    out = estimate_run(holed, robot)
    stage = out.meta.stage("estimate")
    assert stage is not None and stage.params["segments"] == [[0, 1000], [1050, 1800], [1800, len(table)]]
    vel = out.array("est_linvel")
    assert np.isnan(vel[1000:1050]).all() and np.isfinite(vel[:1000]).all() and np.isfinite(vel[1050:]).all()
    assert any("3 segment(s)" in n for n in out.meta.notes)
    rows = np.flatnonzero((out.t > SKIP_S) & np.isfinite(vel).all(axis=1))
    assert _vel_rmse(out, rows) < 0.03  # every segment starts from rest-free priors and still converges
    residual, _ = dynamics_run(out, robot)
    assert np.isnan(residual.array("res")[1000:1050]).all()
    assert residual.meta.nonfinite["res_FR_hip"] >= 50


def test_missing_imu_orientation_is_estimated_from_gyro_and_gravity(twin_run: TwinRun, robot: RobotModel) -> None:
    run = twin_run("mount")
    out = estimate_run(_without(run, "imu_quat"), robot)
    stage = out.meta.stage("estimate")
    assert stage is not None and stage.params["orientation"] == "mahony(gyro, acc)"
    assert any("complementary filter" in n for n in out.meta.notes)
    est, gt = out.array("est_quat"), out.array("gt_quat")
    angle = 2 * np.arccos(np.clip(np.abs(np.sum(est * gt, axis=1)), 0, 1))
    assert angle.max() < 0.05  # rad over 5 s: noise-free gyro, levelled start, yaw starts at 0 in the twin
    assert _vel_rmse(out, np.flatnonzero(out.t > SKIP_S)) < 0.03


@pytest.mark.parametrize(("drop", "source", "min_f1"), [
    (("foot_force",), "torque", 0.9),
    (("foot_force", "tau_cmd", "tau_meas"), "kinematics", 0.8),
])  # fmt: skip
def test_contact_fallbacks(twin_run: TwinRun, robot: RobotModel, drop: tuple[str, ...], source: str,
                           min_f1: float) -> None:  # fmt: skip
    out = estimate_run(_without(twin_run("10lb"), *drop), robot)
    stage = out.meta.stage("estimate")
    assert stage is not None and stage.params["contact_source"] == source
    f1 = _f1(out, np.flatnonzero(out.t > SKIP_S))
    print(f"contacts from {source}: F1 {f1:.3f}")
    assert f1 >= min_f1


def test_log_without_commanded_torque_gets_state_but_no_residual(twin_run: TwinRun, robot: RobotModel) -> None:
    out, notes = dynamics_run(estimate_run(_without(twin_run("mount"), "tau_cmd"), robot), robot)
    assert notes == [NO_RESIDUAL_NOTE]
    assert NO_RESIDUAL_NOTE in out.meta.notes
    assert out.has("a_act") and out.has("est_linvel") and not out.has("res") and not out.has("rfree")


def test_missing_imu_signals_are_a_clear_error(twin_run: TwinRun, robot: RobotModel) -> None:
    with pytest.raises(MissingField, match=r"the Run has no imu_acc columns \(imu_acc_x…\)"):
        estimate_run(_without(twin_run("mount"), "imu_acc"), robot)


def test_missing_joint_velocity_is_differentiated(twin_run: TwinRun, robot: RobotModel) -> None:
    run = twin_run("mount")
    out = estimate_run(_without(run, "dq"), robot, EstimateConfig())
    assert out.has("dq") and any("differentiated q" in n for n in out.meta.notes)
    inner = slice(50, -50)
    truth = run.array("dq")[inner]
    err = out.array("dq")[inner] - truth
    # against the logged (true) velocity; the 30 ms window rounds off the swing-phase peaks a little
    assert np.sqrt(np.mean(err**2)) < 0.1 * np.sqrt(np.mean(truth**2))


@pytest.fixture(scope="module")
def run_file(twin_run: TwinRun, tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_run(twin_run("mount"), tmp_path_factory.mktemp("runs") / "mount.parquet")


def test_cli_writes_a_new_run_and_never_touches_the_input(run_file: Path, tmp_path: Path,
                                                          capsys: pytest.CaptureFixture[str]) -> None:  # fmt: skip
    before = sha256_file(run_file)
    assert main(["estimate", str(run_file), "--out", str(tmp_path), "--causal-only"]) == 0
    assert sha256_file(run_file) == before
    out = read_run(tmp_path / "mount.parquet")
    assert [s.name for s in out.meta.stages][-2:] == ["estimate", "dynamics"]
    est = out.meta.stage("estimate")
    assert est is not None and est.params["causal_only"] is True and "kalman" in est.params
    np.testing.assert_array_equal(out.array("est_linvel"), out.array("est_linvel_causal"))
    assert out.has("res") and out.has("rfree_base") and out.has("fhat_FR")
    assert main(["estimate", str(run_file), "--out", str(tmp_path)]) == 2
    assert "output exists; pass --force" in capsys.readouterr().err
    dyn = out.meta.stage("dynamics")
    assert dyn is not None and dyn.params["stance_prior"] == "foot_force"  # the log has foot forces: auto uses them
    assert main(["estimate", str(run_file), "--out", str(tmp_path), "--force", "--stance-prior", "none"]) == 0
    dyn = read_run(tmp_path / "mount.parquet").meta.stage("dynamics")
    assert dyn is not None and dyn.params["stance_prior"] == "none"


def test_cli_warns_when_no_residual_can_be_formed(twin_run: TwinRun, tmp_path: Path,
                                                  capsys: pytest.CaptureFixture[str]) -> None:  # fmt: skip
    path = write_run(_without(twin_run("mount"), "tau_cmd"), tmp_path / "in" / "nocmd.parquet")
    assert main(["estimate", str(path), "--out", str(tmp_path / "out")]) == 0
    assert "no commanded torque (tau_cmd)" in capsys.readouterr().err


def test_cli_unknown_robot_is_a_one_line_error(twin_run: TwinRun, tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:  # fmt: skip
    run = twin_run("mount")
    alien = Run(table=run.table, meta=copy.deepcopy(run.meta))
    alien.meta.robot.name, alien.meta.robot.model_path = "spot", "/nowhere/spot.urdf"
    path = write_run(alien, tmp_path / "in" / "spot.parquet")
    assert main(["estimate", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "robot 'spot'" in err and "pass --robot PATH" in err
    missing = tmp_path / "nope.xml"
    assert main(["estimate", str(path), "--out", str(tmp_path / "out"), "--robot", str(missing)]) == 2
    assert "robot model file not found" in capsys.readouterr().err


def test_importer_declared_gaps_are_not_bridged(twin_run: TwinRun, robot: RobotModel) -> None:
    from rina_logs.run import GapInfo

    run = twin_run("mount")
    gapped = Run(table=run.table, meta=copy.deepcopy(run.meta))
    t_ns = run.t_ns
    gapped.meta.gaps = [GapInfo(topic="/imu", start_t_ns=int(t_ns[1199]), end_t_ns=int(t_ns[1300]),
                                missing_samples=100)]  # fmt: skip
    out = estimate_run(gapped, robot)
    stage = out.meta.stage("estimate")
    assert stage is not None and stage.params["segments"] == [[0, 1200], [1300, len(run)]]
    assert np.isnan(out.array("est_linvel")[1200:1300]).all()


def test_config_file_sets_every_parameter_and_rejects_unknown_keys(tmp_path: Path) -> None:
    good = tmp_path / "est.toml"
    good.write_text("sg_window_s = 0.05\nforce_on_n = 20.0\n[kalman]\naccel_noise = 1.5\nuse_foot_height = false\n")
    cfg = EstimateConfig.from_toml(good)
    assert (cfg.sg_window_s, cfg.force_on_n, cfg.kalman.accel_noise, cfg.kalman.use_foot_height) == (
        0.05, 20.0, 1.5, False)  # fmt: skip
    bad = tmp_path / "bad.toml"
    bad.write_text("[kalman]\nacel_noise = 1.0\n")
    from rina_logs.errors import ConfigError

    with pytest.raises(ConfigError, match=r"unknown key\(s\) \['kalman.acel_noise'\]"):
        EstimateConfig.from_toml(bad)
    bad.write_text("sg_order = 0\n")
    with pytest.raises(ConfigError, match=r"bad\.toml: estimate\.sg_order must be an integer in 1\.\.5, got 0"):
        EstimateConfig.from_toml(bad)


def test_a_run_too_short_to_differentiate_is_a_clear_error(twin_run: TwinRun, robot: RobotModel) -> None:
    from rina_logs.errors import SchemaError

    run = twin_run("mount")
    short = Run(table=run.table.iloc[:10].copy(), meta=copy.deepcopy(run.meta))
    with pytest.raises(SchemaError, match="no stretch of at least 15 finite samples to estimate"):
        estimate_run(short, robot)
