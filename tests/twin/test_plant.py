"""The plant: payload bodies, model-level effects, terrains, user plant variants."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

from rina_logs.errors import ModelError
from rina_logs.replay.twin.effects import parse_effect
from rina_logs.replay.twin.plant import PLATES_BODY, build_plant
from rina_logs.replay.twin.scenarios import LB, get_scenario
from rina_logs.robots.model import default_model_path

ROBOT_MASS = 12.743448


def _body(m: mujoco.MjModel, name: str) -> int:
    return mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name)


def test_payload_mass_and_position() -> None:
    plant = build_plant(get_scenario("7.5lb-FL"))
    m = plant.model
    assert m.body_mass.sum() == pytest.approx(ROBOT_MASS + 1.5 + 7.5 * LB)
    plates = _body(m, PLATES_BODY)
    assert m.body_parentid[plates] == _body(m, "trunk")
    np.testing.assert_allclose(m.body_ipos[plates][:2], [0.0889, 0.0254])
    plant.set_plates(False)
    assert m.body_mass.sum() == pytest.approx(ROBOT_MASS + 1.5)
    plant.set_plates(True)
    assert m.body_mass.sum() == pytest.approx(ROBOT_MASS + 1.5 + 7.5 * LB)


def test_model_effects_land_in_the_model() -> None:
    effects = tuple(parse_effect(s) for s in (
        "joint_friction:joints=FR_*,coulomb=0.3,viscous=0.05", "joint_spring:joints=RL_thigh,stiffness=5,rest=0.7",
        "foot_friction:legs=RR,mu=0.3", "link_mass:link=FL_calf,mass=0.2", "payload:mass=2,x=0.06,z=0.1",
    ))  # fmt: skip
    plant = build_plant(get_scenario("mount").with_overrides(effects=effects))
    m, idx = plant.model, plant.index
    np.testing.assert_allclose(m.dof_frictionloss[idx.dofadr], [0.3] * 3 + [0.0] * 9)
    np.testing.assert_allclose(m.dof_damping[idx.dofadr], [0.05] * 3 + [0.0] * 9)
    assert m.jnt_stiffness[idx.jnt_id[10]] == 5.0 and m.qpos_spring[idx.qadr[10]] == 0.7
    assert m.geom_friction[idx.foot_geom[2], 0] == 0.3
    assert m.geom_priority[idx.foot_geom[2]] > m.geom_priority[idx.floor_geom]
    assert m.body_mass[_body(m, "FL_calf")] == pytest.approx(0.195862 + 0.2)
    extra = _body(m, "rina_extra")
    assert m.body_mass[extra] == pytest.approx(2.0)
    np.testing.assert_allclose(m.body_ipos[extra], [0.06, 0.0, 0.1])
    assert m.body_mass.sum() == pytest.approx(ROBOT_MASS + 1.5 + 2.0 + 0.2)


def test_terrains() -> None:
    dirt = build_plant(get_scenario("outdoor-dirt"))
    assert dirt.model.geom_friction[dirt.index.floor_geom, 0] == 0.5
    g1 = build_plant(get_scenario("outdoor-gravel"), seed=1).model
    g1b = build_plant(get_scenario("outdoor-gravel"), seed=1).model
    g2 = build_plant(get_scenario("outdoor-gravel"), seed=2).model
    assert g1.nhfield == 1
    np.testing.assert_array_equal(g1.hfield_data, g1b.hfield_data)
    assert not np.array_equal(g1.hfield_data, g2.hfield_data)
    heights = g1.hfield_data * g1.hfield_size[0][2]
    assert 0.002 < heights.std() < 0.005  # gravel: 3 mm std, stones up to ~2 cm
    assert heights.max() < 0.025
    grass = build_plant(get_scenario("outdoor-grass")).model
    floor = mujoco.mj_name2id(grass, mujoco.mjtObj.mjOBJ_GEOM, "floor")
    assert grass.geom_solref[floor][0] > 0.02  # softer than the default contact


def test_user_plant_variant(tmp_path: Path) -> None:
    text = default_model_path().read_text().replace('mass="0.195862"', 'mass="0.3"', 1)
    variant = tmp_path / "heavy_calf.xml"
    variant.write_text(text)
    m = build_plant(get_scenario("mount"), variant).model
    assert m.body_mass[_body(m, "FR_calf")] == pytest.approx(0.3)
    broken = tmp_path / "broken.xml"
    broken.write_text(text.replace("FL_thigh_joint", "FL_knee_joint"))
    with pytest.raises(ModelError, match=r"broken.xml: plant has no joint 'FL_thigh_joint'"):
        build_plant(get_scenario("mount"), broken)
    (tmp_path / "no_motor.xml").write_text(
        text.replace('<motor name="RR_calf" joint="RR_calf_joint"', '<motor name="RR_calf" joint="RR_thigh_joint"')
    )
    with pytest.raises(ModelError, match=r"plant joint 'RR_thigh_joint' needs exactly one motor, has 2"):
        build_plant(get_scenario("mount"), tmp_path / "no_motor.xml")
    servo = '<position kp="50" name="FL_calf" joint="FL_calf_joint"'
    (tmp_path / "servo.xml").write_text(text.replace('<motor name="FL_calf" joint="FL_calf_joint"', servo))
    with pytest.raises(ModelError, match=r"actuator 'FL_calf' on 'FL_calf_joint' is not a torque motor"):
        build_plant(get_scenario("mount"), tmp_path / "servo.xml")
    with pytest.raises(ModelError, match=r"plant model file not found"):
        build_plant(get_scenario("mount"), tmp_path / "missing.xml")
    (tmp_path / "bad.xml").write_text("<mujoco><worldbody>")
    with pytest.raises(ModelError, match=r"bad.xml: plant MJCF is not valid XML"):
        build_plant(get_scenario("mount"), tmp_path / "bad.xml")
