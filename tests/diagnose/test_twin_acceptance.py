"""Issue 7 §5 on twin logs whose metadata declares none of the effects: named, within 15 %, RMSE cut >= 50 %.

Each log: 6 s of the indoor profile (walking), 500 Hz, mount declared, one undeclared effect. The "cut" is the
held-out RMSE over all joint rows of r after the fitted effects, and separately through the augmented MJCF.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from rina_logs.diagnose.output import write_and_recompute
from rina_logs.diagnose.pipeline import RunDiagnosis
from rina_logs.run import JOINT_NAMES, Run

Maker = Callable[[str], tuple[Run, RunDiagnosis]]


def joint_rmse(rd: RunDiagnosis, after: bool) -> float:
    return float(np.sqrt(np.mean(rd.rmse(after)[rd.robot.v_index] ** 2)))


def assert_cut(rd: RunDiagnosis, at_least: float = 0.5) -> None:
    before, after = joint_rmse(rd, False), joint_rmse(rd, True)
    assert after <= (1 - at_least) * before, f"held-out joint RMSE {before:.4f} -> {after:.4f}"


def within(value: float, truth: float, tol: float = 0.15) -> bool:
    return abs(value - truth) <= tol * abs(truth)


def only_effect(rd: RunDiagnosis, effect: str) -> dict[str, float]:
    found = rd.diagnosis.found
    assert [f.candidate.effect for f in found] == [effect], [f.label for f in found]
    return found[0].params


def test_offcentre_payload(diagnose_twin: Maker, tmp_path: Path) -> None:
    run, rd = diagnose_twin("payload")
    assert not run.meta.payload.declared or run.meta.payload.mass_kg == pytest.approx(1.5)  # only the mount
    p = only_effect(rd, "payload")
    assert within(p["mass"], 2.0) and within(p["com_x"], 0.06), p
    assert_cut(rd)
    # the written MJCF, loaded back and re-run through the dynamics, cuts the residual as much as the fit
    written = write_and_recompute(rd, run, tmp_path)
    assert written.heldout_rmse(rd) <= 0.5 * joint_rmse(rd, False)
    aug = written.model
    assert aug.total_mass == pytest.approx(rd.robot.total_mass + p["mass"])


def test_friction_on_one_leg(diagnose_twin: Maker) -> None:
    _, rd = diagnose_twin("friction_FR")
    p = only_effect(rd, "joint_friction")
    assert set(rd.diagnosis.found[0].candidate.joints) == {0, 1, 2}, rd.diagnosis.found[0].label
    assert within(p["coulomb"], 0.3) and within(p["viscous"], 0.05), p
    assert_cut(rd)


def test_weak_motor(diagnose_twin: Maker) -> None:
    _, rd = diagnose_twin("motor_RL_thigh")
    p = only_effect(rd, "motor_scale")
    assert rd.diagnosis.found[0].candidate.joints == (JOINT_NAMES.index("RL_thigh"),)
    assert within(p["scale"], 0.8), p
    assert_cut(rd)


def test_command_delay(diagnose_twin: Maker) -> None:
    _, rd = diagnose_twin("delay_4ms")
    p = only_effect(rd, "command_delay")
    assert within(p["delay_ms"], 4.0), p
    assert rd.diagnosis.found[0].stderr["delay_ms"] < 0.6
    assert_cut(rd)


def test_clean_log_gives_no_significant_effect(diagnose_twin: Maker) -> None:
    _, rd = diagnose_twin("clean")
    assert not rd.diagnosis.significant, [f.label for f in rd.diagnosis.found]
    assert rd.diagnosis.unexplained == 1.0
