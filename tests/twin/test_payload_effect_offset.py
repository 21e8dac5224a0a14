"""An extra payload injected as an effect sits where its parameters say (its COM offset is not ignored)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from rina_logs.replay.twin.effects import parse_effect
from rina_logs.replay.twin.plant import build_plant
from rina_logs.replay.twin.scenarios import Scenario


def _com_in_trunk_frame(scenario: Scenario) -> tuple[float, np.ndarray]:
    plant = build_plant(scenario)
    m, d = plant.model, plant.data
    mujoco.mj_forward(m, d)
    trunk = 1
    bodies = [b for b in range(1, m.nbody) if m.body_rootid[b] == trunk]
    mass = float(sum(m.body_mass[b] for b in bodies))
    com_world = sum(m.body_mass[b] * d.xipos[b] for b in bodies) / mass
    rot = d.xmat[trunk].reshape(3, 3)
    return mass, rot.T @ (com_world - d.xpos[trunk])


def test_extra_payload_moves_the_centre_of_mass_by_its_offset() -> None:
    base_mass, base_com = _com_in_trunk_frame(Scenario("clean"))
    effect = parse_effect("payload:mass=2.0,x=0.06,y=-0.02,z=0.09", declared=False)
    mass, com = _com_in_trunk_frame(Scenario("extra", effects=(effect,)))
    assert mass == pytest.approx(base_mass + 2.0)
    expected = (base_mass * base_com + 2.0 * np.array([0.06, -0.02, 0.09])) / mass
    np.testing.assert_allclose(com, expected, atol=1e-9)
