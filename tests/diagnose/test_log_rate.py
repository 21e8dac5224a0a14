"""Logs recorded below the controller's rate: the command lag is fitted, so a clean log shows no effect.

The twin's controller holds each torque command for 2 ms (500 Hz) whatever the log rate; a 250 Hz log keeps
every second command. Taking the lag as half the *log* period (2 ms instead of 1 ms) leaves dτ/dt · 1 ms in
the residual, in phase with joint velocity, and viscous friction on all joints used to absorb it.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from rina_logs.diagnose.pipeline import DiagnoseConfig, RunDiagnosis, diagnose_run, set_command_shift
from rina_logs.diagnose.regressors import nominal_residual
from rina_logs.errors import ConfigError
from rina_logs.robots.model import RobotModel
from rina_logs.run import Run

CONTROL_PERIOD_S = 0.002  # the twin's controller (replay/twin/sim.py: 500 Hz control)


@pytest.fixture(scope="module")
def clean_250hz(twin_folder: Path) -> Run:
    """Return a clean 3 s twin log (5 lb centred and declared, lateral sway) written at 250 Hz, imported."""
    from rina_logs.importers.pipeline import import_log
    from rina_logs.importers.presets import get_preset
    from rina_logs.replay.twin.scenarios import get_scenario
    from rina_logs.replay.twin.sim import simulate

    # the legacy twin: a plant with only the declared payload (go1 adds undeclared armature and friction)
    log = simulate(get_scenario("5lb").with_overrides(profile="lateral", twin="legacy"), duration=3.0, seed=1)
    path = log.write(twin_folder / "clean_250hz.mcap", overwrite=True, rate_hz=250.0)
    run: Run = import_log(path, get_preset("ros2-standard"))
    assert run.meta.sample_rate_hz == pytest.approx(250.0, rel=0.01)
    return run


def joint_rmse(rd: RunDiagnosis) -> float:
    return float(np.sqrt(np.mean(rd.rmse(after=False)[rd.robot.v_index] ** 2)))


def test_clean_250hz_log_has_no_effect_and_the_lag_is_half_the_control_period(
    clean_250hz: Run, robot: RobotModel
) -> None:
    rd = diagnose_run(clean_250hz, robot, DiagnoseConfig())
    assert not rd.diagnosis.significant, [f.label for f in rd.diagnosis.found]
    assert rd.terms.command_shift_s == pytest.approx(CONTROL_PERIOD_S / 2, abs=2e-4)
    # the lag of the log period's hold (the old assumption) leaves a larger held-out residual than the fitted one,
    # which is as good as the true half control period
    held, joints = rd.heldout, rd.robot.v_index

    def rmse_at(shift: float) -> float:
        return float(np.sqrt(np.mean(nominal_residual(rd.terms, shift)[held][:, joints] ** 2)))

    fitted, true_lag, log_lag = rmse_at(rd.terms.command_shift_s), rmse_at(CONTROL_PERIOD_S / 2), rmse_at(1 / 500.0)
    assert fitted == pytest.approx(joint_rmse(rd))
    assert fitted < 0.7 * log_lag and fitted == pytest.approx(true_lag, rel=0.02), (fitted, true_lag, log_lag)
    given = DiagnoseConfig(command_period_s=1 / 250.0)
    terms = dataclasses.replace(rd.terms)
    set_command_shift(terms, given)
    assert terms.command_shift_s == pytest.approx(0.002)
    assert float(np.sqrt(np.mean(terms.residual[held][:, joints] ** 2))) == pytest.approx(log_lag)


def test_command_period_is_validated() -> None:
    with pytest.raises(ConfigError, match=r"command_period_s=-0\.002"):
        DiagnoseConfig(command_period_s=-0.002)


def test_undeclared_friction_at_250hz_is_still_found(robot: RobotModel) -> None:
    from rina_logs.importers.pipeline import import_log
    from rina_logs.importers.presets import get_preset

    path = Path(__file__).resolve().parents[2] / "sample_logs" / "mount_undeclared_friction.csv"  # FR_* 0.3, 0.05
    rd = diagnose_run(import_log(path, get_preset("ros2-standard")), robot, DiagnoseConfig())
    assert [f.label for f in rd.diagnosis.found] == ["joint_friction[FR leg]"]
    p = rd.diagnosis.found[0].params
    assert p["coulomb"] == pytest.approx(0.3, rel=0.15) and p["viscous"] == pytest.approx(0.05, rel=0.15), p
    assert 0.0 <= rd.terms.command_shift_s <= 0.002


@pytest.mark.slow
def test_command_delay_at_250hz(twin_folder: Path, robot: RobotModel) -> None:
    """A 4 ms delay logged at 250 Hz: the lag of the hold plus the delay found is the true 1 + 4 ms."""
    from rina_logs.importers.pipeline import import_log
    from rina_logs.importers.presets import get_preset
    from rina_logs.replay.twin.effects import parse_effect
    from rina_logs.replay.twin.scenarios import get_scenario
    from rina_logs.replay.twin.sim import simulate

    delay = parse_effect("command_delay:steps=2", declared=False)  # two 2 ms control steps
    sc = get_scenario("mount").with_overrides(profile="lateral", effects=(delay,), twin="legacy")
    path = simulate(sc, duration=3.0, seed=0).write(twin_folder / "delay_250hz.mcap", overwrite=True, rate_hz=250.0)
    run = import_log(path, get_preset("ros2-standard"))
    for config in (DiagnoseConfig(command_period_s=CONTROL_PERIOD_S), DiagnoseConfig()):
        rd = diagnose_run(run, robot, config)
        assert [f.label for f in rd.diagnosis.found] == ["command_delay[all motors]"]
        params = rd.diagnosis.found[0].params
        assert rd.terms.command_shift_s * 1e3 + params["delay_ms"] == pytest.approx(5.0, rel=0.1), params
        if config.command_period_s is not None:  # the hold known: the delay itself
            assert params["delay_ms"] == pytest.approx(4.0, rel=0.15), params
