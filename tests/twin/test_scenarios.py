"""Scenarios, payload conditions, profiles, effects as validated plain data."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rina_logs.errors import ConfigError
from rina_logs.replay.twin.effects import EffectSpec, MotorModel, match_joints, parse_effect
from rina_logs.replay.twin.scenarios import (
    INCH,
    LB,
    MOUNT_MASS,
    PAYLOADS,
    PROFILES,
    CommandProfile,
    NoiseSpec,
    Scenario,
    get_scenario,
    load_scenarios,
)  # fmt: skip
from rina_logs.replay.twin.terrain import get_terrain


def test_paper_payload_conditions() -> None:
    assert pytest.approx(3.31 * LB, abs=0.005) == MOUNT_MASS
    assert PAYLOADS["10lb"].mass_kg == pytest.approx(4.5359237)
    assert (PAYLOADS["7.5lb-F"].x, PAYLOADS["7.5lb-F"].y) == pytest.approx((0.0762, 0.0))
    assert (PAYLOADS["5lb-L"].x, PAYLOADS["5lb-L"].y) == pytest.approx((0.0, 0.0381))
    assert (PAYLOADS["7.5lb-FL"].x, PAYLOADS["7.5lb-FL"].y) == pytest.approx((3.5 * INCH, 1.0 * INCH))
    # 10 lb at each off-centre place (the paper's tests failed there): the same places as 5 and 7.5 lb
    for tag in ("F", "L", "FL"):
        ten, five = PAYLOADS[f"10lb-{tag}"], PAYLOADS[f"5lb-{tag}"]
        assert (ten.mass_kg, ten.x, ten.y) == pytest.approx((10 * LB, five.x, five.y))
    mass, com, inertia = PAYLOADS["7.5lb-FL"].combined()
    assert mass == pytest.approx(1.5 + 7.5 * LB)
    assert com[0] == pytest.approx(7.5 * LB * 3.5 * INCH / mass)  # the mount is centred
    assert np.all(np.linalg.eigvalsh(inertia) > 0)


def test_profiles_have_the_paper_lengths_and_ramps() -> None:
    assert PROFILES["indoor"].duration == pytest.approx(63.0)
    assert PROFILES["outdoor"].duration == pytest.approx(17.5)
    fwd = PROFILES["forward"].sample(np.array([0.0, 0.4, 0.75, 1.0, 5.0, 50.0]))
    np.testing.assert_allclose(fwd[:, 0], [0.0, 0.0, 0.25, 0.5, 0.5, 0.5])  # stand, ramp over 0.5 s, hold
    assert np.all(fwd[:, [1, 2, 3, 4, 5]] == 0)
    indoor = PROFILES["indoor"].sample(np.arange(0, 63, 0.002))
    assert indoor[:, 0].min() < 0 < indoor[:, 0].max()  # forward and backward
    assert indoor[:, 1].min() < 0 < indoor[:, 1].max()  # both lateral directions
    assert indoor[:, 5].min() < 0 < indoor[:, 5].max()  # both yaw directions


@pytest.mark.parametrize(("make", "match"), [
    (lambda: get_scenario("nope"), r"unknown scenario 'nope'; known: mount, 0lb"),
    (lambda: Scenario("x", payload="3lb"), r"unknown payload '3lb'; known: mount"),
    (lambda: Scenario("x", terrain="ice"), r"unknown terrain 'ice'; known: concrete, dirt, grass, gravel"),
    (lambda: Scenario("x", profile="moonwalk"), r"unknown profile 'moonwalk'; known: indoor, outdoor"),
    (lambda: Scenario("x", seed=-1), r"seed=-1"),
    (lambda: get_terrain("sand"), r"known: concrete"),
    (lambda: NoiseSpec(q=-0.1), r"noise q=-0.1"),
    (lambda: CommandProfile("p", "", ((1.0, 5.0, 0.0, 0.0),)), r"segment 0 \(1.0, 5.0"),
    (lambda: EffectSpec("warp"), r"unknown effect 'warp'; known: payload, joint_friction, joint_spring"),
    (lambda: parse_effect("joint_friction:joints=FR_*,colomb=0.3"), r"no parameter 'colomb'; it has joints, coulomb"),
    (lambda: parse_effect("joint_friction:coulomb=abc"), r"coulomb='abc' is not a number"),
    (lambda: parse_effect("motor_scale:scale=-1"), r"scale='-1' outside \[0.0, 3.0\]"),
    (lambda: parse_effect("command_delay:steps=1.5"), r"steps=1.5 must be a whole number"),
    (lambda: parse_effect("joint_friction:joints=XX_*"), r"joints='XX_\*' matches no joint"),
    (lambda: parse_effect("link_mass:link=FR_foot,mass=1"), r"unknown link 'FR_foot'"),
    (lambda: parse_effect("joint_friction:coulomb"), r"'coulomb' is not key=value"),
])  # fmt: skip
def test_bad_values_are_named(make: object, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        make()  # type: ignore[operator]


def test_effect_parsing_and_joint_globs() -> None:
    e = parse_effect("joint_friction:joints=FR_*+RL_calf,coulomb=0.3,viscous=0.05", declared=False)
    assert e.params == {"joints": "FR_*+RL_calf", "coulomb": 0.3, "viscous": 0.05}
    assert e.to_json() == {"name": "joint_friction", "params": {**e.params, "declared": False}}
    assert match_joints("FR_*+RL_calf") == [0, 1, 2, 11]
    assert match_joints("*_calf") == [2, 5, 8, 11]


def test_motor_model_delay_scale_bias() -> None:
    motor = MotorModel(
        [
            parse_effect("command_delay:steps=2"),
            parse_effect("motor_scale:joints=FR_calf,scale=0.8"),
            parse_effect("torque_bias:joints=FL_*,bias=0.5"),
        ]
    )
    commands = np.arange(5 * 12, dtype=float).reshape(5, 12) + 1
    motor.reset(commands[0])
    out = np.array([motor.apply(c) for c in commands])
    expected = np.vstack([commands[0], commands[0], commands[:3]])  # the command of two steps before
    expected[:, 2] *= 0.8
    expected[:, 3:6] += 0.5
    np.testing.assert_allclose(out, expected)


def test_scenarios_from_toml(tmp_path: Path) -> None:
    path = tmp_path / "s.toml"
    path.write_text("""
[scenario.hidden-friction]
payload = "7.5lb-FL"
terrain = "gravel"
profile = "outdoor"
seed = 4
declare_payload = false
payload_events = [{t = 5.0, action = "drop"}]
[[scenario.hidden-friction.effects]]
kind = "joint_friction"
joints = "FR_*"
coulomb = 0.3
declared = false
""")
    s = load_scenarios(path)["hidden-friction"]
    assert (s.payload, s.terrain, s.profile, s.seed, s.declare_payload) == ("7.5lb-FL", "gravel", "outdoor", 4, False)
    assert s.effects[0].params["coulomb"] == 0.3 and not s.effects[0].declared
    assert s.payload_events[0].action == "drop"
    assert get_scenario("hidden-friction", load_scenarios(path)) is not None
    path.write_text('[scenario.bad]\npayload = "mount"\ncolour = "red"\n')
    with pytest.raises(ConfigError, match=r"scenario.bad: unknown key\(s\) \['colour'\]"):
        load_scenarios(path)
    path.write_text('[scenario.bad]\nterrain = "lava"\n')
    with pytest.raises(ConfigError, match=r"scenario.bad: unknown terrain 'lava'"):
        load_scenarios(path)
    path.write_text("not = [toml")
    with pytest.raises(ConfigError, match=r"cannot read scenario TOML"):
        load_scenarios(path)
