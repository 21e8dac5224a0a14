"""Recovery of every registered effect on physically exact synthetic data (tests.fixtures.diagnose_synthetic).

The synthetic plant solves M v̇ + h = Sᵀ τ + J_cᵀ f for a smooth crawl trajectory with the true effects, so the
nominal residual is exactly the effects plus acceleration noise. Magnitudes, joints and combinations here differ
from the twin acceptance cases on purpose.
"""

from __future__ import annotations

import numpy as np
import pytest

from rina_logs.diagnose.pipeline import DiagnoseConfig, RunDiagnosis, diagnose_run
from rina_logs.diagnose.regressors import stance_projector
from rina_logs.robots.model import RobotModel
from rina_logs.run import JOINT_NAMES
from tests.fixtures.diagnose_synthetic import TruePlant, synthetic_run

CONFIG = DiagnoseConfig(zero_order_hold=False)  # the synthetic command acts at its own time stamp


def diagnose(plant: TruePlant, robot: RobotModel, seed: int = 3) -> RunDiagnosis:
    return diagnose_run(synthetic_run(plant, duration=5.0, seed=seed, robot=robot), robot, CONFIG)


def labels(rd: RunDiagnosis) -> list[str]:
    return [f.label for f in rd.diagnosis.found]


def test_projector_removes_every_stance_force_direction() -> None:
    rng = np.random.default_rng(0)
    jac = rng.normal(size=(5, 12, 18))
    jac[:, 6:9] = 0.0  # one swing foot
    p = stance_projector(jac)
    assert np.abs(p @ np.swapaxes(jac, 1, 2)).max() < 1e-10
    assert np.abs(p @ p - p).max() < 1e-10
    assert np.all(np.linalg.matrix_rank(p, tol=1e-8) == 18 - 9)


def test_nominal_plant_gives_no_effect(robot: RobotModel) -> None:
    rd = diagnose(TruePlant(), robot)
    assert labels(rd) == []
    assert rd.diagnosis.steps[-1]["stop"]


def test_strong_motor_on_another_joint(robot: RobotModel) -> None:
    plant = TruePlant()
    plant.scale[JOINT_NAMES.index("FR_hip")] = 1.25
    rd = diagnose(plant, robot)
    assert labels(rd) == ["motor_scale[FR_hip]"]
    assert rd.diagnosis.found[0].params["scale"] == pytest.approx(1.25, rel=0.02)


def test_calf_friction_and_spring(robot: RobotModel) -> None:
    plant = TruePlant()
    calves = [i for i, j in enumerate(JOINT_NAMES) if j.endswith("calf")]
    plant.viscous[calves], plant.coulomb[calves] = 0.2, 0.15
    knee = JOINT_NAMES.index("RR_thigh")
    plant.stiffness[knee], plant.rest[knee] = 8.0, 0.5
    rd = diagnose(plant, robot)
    assert sorted(labels(rd)) == ["joint_friction[calf joints]", "joint_spring[RR_thigh]"]
    by = {f.candidate.effect: f.params for f in rd.diagnosis.found}
    assert by["joint_friction"]["viscous"] == pytest.approx(0.2, rel=0.1)
    assert by["joint_friction"]["coulomb"] == pytest.approx(0.15, rel=0.1)
    assert by["joint_spring"]["stiffness"] == pytest.approx(8.0, rel=0.05)
    assert by["joint_spring"]["rest"] == pytest.approx(0.5, abs=0.03)


@pytest.mark.acceptance  # two effects at once (~11 s); each alone stays in make test
def test_payload_and_delay_together(robot: RobotModel) -> None:
    plant = TruePlant(payload_mass=3.5, payload_com=(-0.04, 0.03, 0.06), delay_steps=3)
    rd = diagnose(plant, robot)
    assert sorted(labels(rd)) == ["command_delay[all motors]", "payload[trunk]"]
    by = {f.candidate.effect: f for f in rd.diagnosis.found}
    pay = by["payload"].params
    assert pay["mass"] == pytest.approx(3.5, rel=0.05)
    assert pay["com_x"] == pytest.approx(-0.04, abs=0.005) and pay["com_y"] == pytest.approx(0.03, abs=0.005)
    assert by["command_delay"].params["delay_ms"] == pytest.approx(6.0, rel=0.1)
    assert all(v > 0 for v in by["payload"].stderr.values())
    assert rd.diagnosis.unexplained < 0.3


def test_bias_and_link_mass(robot: RobotModel) -> None:
    plant = TruePlant(link_mass={JOINT_NAMES.index("FL_thigh"): 0.8})
    plant.bias[JOINT_NAMES.index("RL_calf")] = -0.6
    rd = diagnose(plant, robot)
    assert sorted(labels(rd)) == ["link_mass[FL_thigh link]", "torque_bias[RL_calf]"]
    by = {f.candidate.effect: f.params for f in rd.diagnosis.found}
    assert by["link_mass"]["mass"] == pytest.approx(0.8, rel=0.1)
    assert by["torque_bias"]["bias"] == pytest.approx(-0.6, rel=0.05)


def test_heldout_blocks_are_never_fitted(robot: RobotModel) -> None:
    plant = TruePlant()
    plant.scale[4] = 0.7
    rd = diagnose(plant, robot)
    design = rd.design
    assert set(design.train_blocks).isdisjoint(design.test_blocks)
    # the fit uses only training blocks: zeroing the held-out Gram sums leaves the parameters unchanged
    design.gram[design.test_blocks] = 0.0
    design.cross[design.test_blocks] = 0.0
    design.cache.clear()
    from rina_logs.diagnose.fit import SelectionConfig, diagnose_design

    again = diagnose_design(design, SelectionConfig())
    assert again.found[0].params["scale"] == pytest.approx(rd.diagnosis.found[0].params["scale"], rel=1e-9)
