"""Calibration of the go1 twin against the real Go1 (paper Table I, WBIC column): slow, 20 s of the indoor profile."""

from __future__ import annotations

import importlib.util
from pathlib import Path
from types import ModuleType

import pytest

BENCH = Path(__file__).resolve().parents[2] / "benchmarks" / "twin_calibration.py"


def _calibration() -> ModuleType:
    spec = importlib.util.spec_from_file_location("twin_calibration", BENCH)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.slow
def test_unloaded_go1_twin_errors_are_of_the_real_robots_size() -> None:
    cal = _calibration()
    row = cal.run_one(("0lb", 0, 20.0, "go1", {}, {}))
    assert not row["fell"]
    # measured 0.082 m/s / 0.200 rad/s (benchmarks/twin_calibration.py, seed 0); the real Go1: 0.091 / 0.398
    assert 0.07 <= row["linear"] <= 0.12
    assert row["linear_est"] >= 0.9 * row["linear"]  # the robot's own estimate does not flatter it


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="go1 twin: three-axis angular 0.200 rad/s at 0 lb, target 0.3-0.5")
def test_unloaded_go1_twin_angular_error_is_of_the_real_robots_size() -> None:
    row = _calibration().run_one(("0lb", 0, 20.0, "go1", {}, {}))
    assert 0.3 <= row["angular"] <= 0.5


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="go1 twin: 7.5 lb FL costs +63 % linear (three-axis), target +30-60 %")
def test_off_centre_payload_costs_what_it_costs_the_real_robot() -> None:
    cal = _calibration()
    rows = [cal.run_one((c, 0, 20.0, "go1", {}, {})) for c in ("0lb", "7.5lb-FL")]
    table = cal.summarise(rows, ["0lb", "7.5lb-FL"])
    assert 0.30 <= table[1]["cost_linear"] <= 0.60
