"""Slow: other magnitudes, other joints and combinations of two effects on twin logs (nothing tuned to §5's cases)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from rina_logs.diagnose.pipeline import RunDiagnosis
from rina_logs.run import Run

Maker = Callable[[str], tuple[Run, RunDiagnosis]]
pytestmark = pytest.mark.slow


def _by_effect(rd: RunDiagnosis) -> dict[str, dict[str, float]]:
    return {f.candidate.effect: f.params for f in rd.diagnosis.found}


def _cut(rd: RunDiagnosis) -> float:
    v = rd.robot.v_index
    return 1.0 - float(np.sqrt(np.mean(rd.rmse(True)[v] ** 2)) / np.sqrt(np.mean(rd.rmse(False)[v] ** 2)))


def test_calf_friction_with_a_strong_hip_motor(diagnose_twin: Maker) -> None:
    _, rd = diagnose_twin("combo_fric_motor")
    assert sorted(f.label for f in rd.diagnosis.found) == ["joint_friction[RL_calf]", "motor_scale[FL_hip]"]
    p = _by_effect(rd)
    assert p["joint_friction"]["coulomb"] == pytest.approx(0.5, rel=0.15)
    assert p["joint_friction"]["viscous"] == pytest.approx(0.1, rel=0.15)
    assert p["motor_scale"]["scale"] == pytest.approx(1.2, rel=0.15)
    assert _cut(rd) >= 0.5


def test_heavier_payload_elsewhere_with_a_short_delay(diagnose_twin: Maker) -> None:
    _, rd = diagnose_twin("combo_payload_delay")
    assert sorted(f.label for f in rd.diagnosis.found) == ["command_delay[all motors]", "payload[trunk]"]
    p = _by_effect(rd)
    assert p["payload"]["mass"] == pytest.approx(3.0, rel=0.15)
    assert p["payload"]["com_x"] == pytest.approx(-0.05, rel=0.15)
    assert p["payload"]["com_y"] == pytest.approx(0.03, rel=0.15)
    assert p["command_delay"]["delay_ms"] == pytest.approx(2.0, rel=0.15)
    assert _cut(rd) >= 0.5


def test_spring(diagnose_twin: Maker) -> None:
    _, rd = diagnose_twin("spring")
    assert [f.label for f in rd.diagnosis.found] == ["joint_spring[FR_thigh]"]
    p = _by_effect(rd)["joint_spring"]
    assert p["stiffness"] == pytest.approx(10.0, rel=0.15) and p["rest"] == pytest.approx(0.6, rel=0.15)
    assert _cut(rd) >= 0.5


def test_bias_and_link_mass(diagnose_twin: Maker) -> None:
    _, rd = diagnose_twin("bias_linkmass")
    assert sorted(f.label for f in rd.diagnosis.found) == ["link_mass[FL_thigh link]", "torque_bias[RR_calf]"]
    p = _by_effect(rd)
    assert p["torque_bias"]["bias"] == pytest.approx(0.8, rel=0.15)
    assert p["link_mass"]["mass"] == pytest.approx(0.5, rel=0.15)
    assert _cut(rd) >= 0.5


def test_realistic_preset_effects_and_a_weak_motor(diagnose_twin: Maker) -> None:
    # the 'realistic' preset adds sensor noise, 0.05 N*m Coulomb + 0.01 viscous on every joint and a 2 ms delay
    _, rd = diagnose_twin("realistic_motor")
    assert sorted(f.label for f in rd.diagnosis.found) == [
        "command_delay[all motors]",
        "joint_friction[all joints]",
        "motor_scale[RL_thigh]",
    ]
    p = _by_effect(rd)
    assert p["motor_scale"]["scale"] == pytest.approx(0.8, rel=0.15)
    assert p["command_delay"]["delay_ms"] == pytest.approx(2.0, rel=0.15)
    assert p["joint_friction"]["coulomb"] == pytest.approx(0.05, rel=0.15)
    assert p["joint_friction"]["viscous"] == pytest.approx(0.01, rel=0.15)
