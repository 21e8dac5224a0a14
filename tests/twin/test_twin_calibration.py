"""Calibration of the go1 twin against the real Go1 (paper Table I, WBIC column): slow, 20 s of the indoor profile."""

from __future__ import annotations

from types import ModuleType

import pytest

from tests.fixtures.scripts import load_script


def _calibration() -> ModuleType:
    return load_script("benchmarks/twin_calibration.py")


@pytest.mark.slow
def test_unloaded_go1_twin_errors_are_of_the_real_robots_size() -> None:
    cal = _calibration()
    row = cal.run_one(("0lb", 0, 20.0, "go1", {}, {}, None))
    assert not row["fell"]
    # measured 0.082 m/s / 0.200 rad/s (benchmarks/twin_calibration.py, seed 0); the real Go1: 0.091 / 0.398
    assert 0.07 <= row["linear"] <= 0.12
    assert row["linear_est"] >= 0.9 * row["linear"]  # the robot's own estimate does not flatter it


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="go1 twin: three-axis angular 0.200 rad/s at 0 lb, target 0.3-0.5")
def test_unloaded_go1_twin_angular_error_is_of_the_real_robots_size() -> None:
    row = _calibration().run_one(("0lb", 0, 20.0, "go1", {}, {}, None))
    assert 0.3 <= row["angular"] <= 0.5


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="go1 twin, seed 0: 7.5 lb FL costs +63 % (seeds 0-2: +59.8 %), target +30-60 %")
def test_off_centre_payload_costs_what_it_costs_the_real_robot() -> None:
    cal = _calibration()
    rows = [cal.run_one((c, 0, 20.0, "go1", {}, {}, None)) for c in ("0lb", "7.5lb-FL")]
    table = cal.summarise(rows, ["0lb", "7.5lb-FL"])
    assert 0.30 <= table[1]["cost_linear"] <= 0.60


def test_margins_report_the_largest_tilt_lowest_height_and_torque_share_after_the_first_second() -> None:
    from types import SimpleNamespace

    import numpy as np

    cal = _calibration()
    t = np.arange(0.0, 3.0, 0.002)
    roll = np.where(t > 1.0, 0.3 * np.sin(2 * np.pi * t), 0.9)  # the 0.9 rad before 1 s is skipped
    quat = np.stack([np.cos(roll / 2), np.sin(roll / 2), 0 * t, 0 * t], axis=1)
    pos = np.stack([0 * t, 0 * t, np.where(t > 1.0, 0.27, 0.05)], axis=1)
    tau = np.zeros((t.size, 12))
    tau[:, 2] = np.where(t > 1.0, 0.5 * 35.55, 35.55)  # FR calf at half its limit after 1 s
    m = cal.margins(SimpleNamespace(t=t, gt_quat=quat, gt_pos=pos, tau_cmd=tau))
    assert abs(m["max_tilt_rad"] - 0.3) < 1e-3
    assert m["min_height_m"] == 0.27
    assert abs(m["torque_p99_of_limit"] - 0.5) < 1e-9


def test_contact_option_registers_a_concrete_variant_and_refuses_bad_values(capsys: pytest.CaptureFixture[str]) -> None:
    cal = _calibration()
    from rina_logs.replay.twin.terrain import TERRAINS

    name = cal.variant_terrain((0.02, 0.3))
    try:
        assert TERRAINS[name].solref == (0.02, 0.3) and TERRAINS[name].friction == TERRAINS["concrete"].friction
    finally:
        TERRAINS.pop(name)  # the registry is the process's: leave it as the other tests know it
    assert cal.variant_terrain(None) == "concrete"
    with pytest.raises(SystemExit) as err:
        cal.main(["--contact", "0.02"])
    assert err.value.code == 2
    assert "--contact: expected TIMECONST,DAMPRATIO" in capsys.readouterr().err


def test_verdicts_report_every_ten_pound_off_centre_condition_run() -> None:
    cal = _calibration()
    row = {"falls": 1, "runs": 3, "linear": 0.2, "max_tilt_rad": 0.6, "torque_p99_of_limit": 0.7}
    lines = cal.verdicts([{"condition": "10lb-F", **row}, {"condition": "10lb-FL", **row, "falls": 0}])
    assert [line.split(":")[0] for line in lines] == ["10lb-F", "10lb-FL"]
    assert lines[0].startswith("10lb-F: 1/3 runs failed, linear 0.200 m/s, tilt up to 0.60 rad")
    assert lines[0].endswith("fails: met")
    assert "torque p99 70 % of the limit" in lines[1]
    assert lines[1].endswith("MISSED (tilt 0.60 rad, 75 % of 0.8 rad)")  # no safety stop: a fall at 0.8 rad held
    # with the controller's safety stop at 0.5 rad, 0.46 rad is near it, 0.40 is not
    stop = [{"condition": c, **row, "falls": 0, "max_tilt_rad": v} for c, v in (("10lb-F", 0.46), ("10lb-L", 0.4))]
    near, far = cal.verdicts(stop, safety_tilt=0.5)
    assert "the controller stops at 0.5 rad" in near and near.endswith("nearly fails (tilt >= 90 % of 0.5 rad): met")
    assert far.endswith("MISSED (tilt 0.40 rad, 80 % of 0.5 rad)")
    assert "10lb-L" in cal.DEFAULT_CONDITIONS


def test_angular_error_is_split_by_what_the_profile_commands() -> None:
    from types import SimpleNamespace

    import numpy as np

    cal = _calibration()
    t = np.arange(0.0, 4.0, 0.002)
    b_ex = np.zeros((t.size, 6))
    b_ex[t >= 2.0, 1] = 0.3  # lateral from 2 s on
    b_ex[(t >= 3.0), 5] = 0.5  # then lateral with turning: a diagonal walk
    w = np.zeros((t.size, 3))
    w[:, 0] = np.where(t >= 2.0, 0.2, 0.1)  # roll rate error 0.1 standing, 0.2 moving
    w[:, 2] = b_ex[:, 5]  # yaw follows its command exactly
    got = cal.by_command(SimpleNamespace(t=t, b_ex=b_ex, gt_angvel=w))
    assert set(got) == {"stand", "lateral", "diagonal walk"}
    assert got["stand"]["s"] == 1.0  # the first second is skipped
    assert got["stand"]["roll"] == pytest.approx(0.1) and got["lateral"]["angular"] == pytest.approx(0.2)
    assert got["diagonal walk"]["yaw"] == 0.0
    kinds = cal.command_kinds(np.array([[0.5, 0, 0, 0, 0, 0], [0.5, 0, 0, 0, 0, 0.4], [0, 0, 0, 0, 0, -0.6]]))
    assert list(kinds) == ["forward/back", "turning walk", "rotation"]
