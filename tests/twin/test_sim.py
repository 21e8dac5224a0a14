"""The closed loop with a standing PD controller: motors, payload events, falls, compensators, metadata, logs."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rina_logs.dynamics import actual_torque_sample
from rina_logs.errors import ConfigError
from rina_logs.importers.pipeline import import_log
from rina_logs.importers.presets import get_preset
from rina_logs.replay.twin.controller import ControllerObs
from rina_logs.replay.twin.effects import parse_effect
from rina_logs.replay.twin.presets import get_preset as twin_preset
from rina_logs.replay.twin.scenarios import LB, PayloadEvent, get_scenario
from rina_logs.replay.twin.sim import simulate
from rina_logs.robots.model import load_robot

from .conftest import StandingPD

G = 9.81
ROBOT_MASS = 12.743448


def test_motor_effects_act_between_command_and_joint(standing_pd: StandingPD) -> None:
    effects = tuple(
        parse_effect(s)
        for s in ("command_delay:steps=2", "motor_scale:joints=FR_calf,scale=0.8", "torque_bias:joints=FL_hip,bias=0.5")
    )
    scenario = get_scenario("mount").with_overrides(profile="stand", effects=effects)
    log = simulate(scenario, duration=0.4, controller=standing_pd)
    expected = np.vstack([log.tau_cmd[:1], log.tau_cmd[:1], log.tau_cmd[:-2]])  # two control steps late
    expected[:, 2] *= 0.8
    expected[:, 3] += 0.5
    np.testing.assert_allclose(log.tau_meas, expected, atol=1e-9)
    np.testing.assert_allclose(log.tau_cmd, log.a_ex)  # no compensator: the command is a_ex


@pytest.mark.parametrize("action", ["drop", "attach"])
def test_foot_forces_carry_the_weight_and_the_payload_changes(standing_pd: StandingPD, action: str) -> None:
    scenario = get_scenario("10lb").with_overrides(profile="stand", payload_events=(PayloadEvent(0.7, action),))
    log = simulate(scenario, duration=1.4, controller=standing_pd)
    assert not log.fell
    total = log.foot_force.sum(axis=1)
    before, after = (log.t > 0.4) & (log.t < 0.7), log.t > 1.1
    light, heavy = (ROBOT_MASS + 1.5) * G, (ROBOT_MASS + 1.5 + 10 * LB) * G
    first, then = (heavy, light) if action == "drop" else (light, heavy)
    assert total[before].mean() == pytest.approx(first, rel=0.03)
    assert total[after].mean() == pytest.approx(then, rel=0.03)
    assert log.contact[log.t > 0.4].all()
    assert log.metadata["scenario"]["mujoco_warnings"] == {}  # type: ignore[index]
    # the accelerometer reads specific force: +g along base z when standing
    assert log.imu_acc[before, 2].mean() == pytest.approx(G, rel=0.02)


def test_a_fall_ends_the_run() -> None:
    log = simulate(get_scenario("mount").with_overrides(profile="stand"), duration=3.0, controller=StandingPD(gain=0))
    assert log.fell and log.fell_at is not None and log.fell_at < 2.0
    assert len(log) == round(log.fell_at / 0.002) + 1
    assert log.gt_pos[-1, 2] < 0.15
    assert "FELL at" in log.summary()
    assert log.metadata["scenario"]["fell_at_s"] == log.fell_at  # type: ignore[index]


class _Recorder:
    name = "recorder"

    def __init__(self) -> None:
        self.y_prev: list[np.ndarray | None] = []

    def reset(self) -> None:
        self.y_prev.clear()

    def update(self, obs: ControllerObs, a_ex: np.ndarray, y_prev: np.ndarray | None) -> np.ndarray:
        self.y_prev.append(None if y_prev is None else y_prev.copy())
        return np.full(12, 0.3)


def test_compensator_in_the_loop_gets_the_nominal_residual(standing_pd: StandingPD) -> None:
    comp = _Recorder()
    # legacy: the probe's nominal model and the true velocity are what this test recomputes y from
    log = simulate(
        get_scenario("mount").with_overrides(profile="stand", twin="legacy"),
        duration=0.3,
        controller=standing_pd,
        compensator=comp,
    )
    np.testing.assert_allclose(log.tau_cmd, log.a_ex - 0.3)
    np.testing.assert_allclose(log.yhat, 0.3)
    assert comp.y_prev[0] is None and len(comp.y_prev) == len(log)
    robot, dt = load_robot(), 0.002
    data = robot.new_data()
    for k in (50, 120):  # y(k-1) = a_act(k-1) - a_ex(k-1), from the logged motion and the nominal model

        def pin_state(i: int) -> tuple[np.ndarray, np.ndarray]:
            w, x, y, z = log.imu_quat[i]
            rot = np.array(
                [
                    [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                    [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                    [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
                ]
            )
            return (
                robot.configuration(log.gt_pos[i], log.imu_quat[i], log.q[i]),
                robot.velocity(rot.T @ log.gt_linvel[i], log.imu_gyro[i], log.dq[i]),
            )

        (q0, v0), (_, v1) = pin_state(k - 1), pin_state(k)
        # the load split between the feet comes from their force sensors over that step (logged at k)
        a_act = actual_torque_sample(robot, data, q0, v0, (v1 - v0) / dt, np.ones(4, bool), log.foot_force[k])
        expected = a_act - log.a_ex[k - 1]
        np.testing.assert_allclose(comp.y_prev[k], expected, atol=1e-8)
    # standing: the residual is the undeclared 1.5 kg mount seen through the nominal model, a few N*m at most
    assert np.abs(np.array(comp.y_prev[100:])).max() < 5.0


def test_metadata_declares_only_what_the_scenario_declares(standing_pd: StandingPD) -> None:
    hidden = (parse_effect("joint_friction:joints=FR_*,coulomb=0.3", declared=False),)
    s = get_scenario("7.5lb-F").with_overrides(profile="stand", effects=hidden)
    meta = simulate(s, duration=0.1, controller=standing_pd).metadata
    total = 1.5 + 7.5 * LB
    plate_z = 0.057 + 0.02 + 7.5 * LB / (7850 * 0.12 * 0.10) / 2  # steel plates on the 2 cm mount on the trunk top
    com = [7.5 * LB * 0.0762 / total, 0.0, (1.5 * 0.067 + 7.5 * LB * plate_z) / total]
    assert meta["payload"] == {
        "label": "7.5lb-F",
        "mass_kg": pytest.approx(total),
        "offset_m": pytest.approx(com, abs=1e-6),
    }
    effects = meta["effects"]
    # the scenario's hidden friction, then what the go1 preset adds to every plant joint (the logs' nominal model
    # lacks both, so diagnose should find them as undeclared effects, not as surprises)
    names = ["payload", "joint_friction", "joint_friction", "joint_armature"]
    assert [e["name"] for e in effects] == names  # type: ignore[index]
    assert effects[1]["params"]["declared"] is False  # type: ignore[index]
    go1 = twin_preset("go1")
    assert effects[2]["params"] == {"joints": "*", "coulomb": go1.coulomb, "viscous": go1.viscous,  # type: ignore[index]
                                    "declared": False, "source": "twin preset go1"}  # fmt: skip
    arm = effects[3]["params"]  # type: ignore[index]
    assert [arm["hip"], arm["thigh"], arm["calf"]] == list(go1.armature) and arm["declared"] is False  # type: ignore[index]
    legacy = simulate(s.with_overrides(twin="legacy"), duration=0.1, controller=standing_pd).metadata
    assert [e["name"] for e in legacy["effects"]] == ["payload", "joint_friction"]  # type: ignore[index,union-attr]
    assert meta["terrain"] == "concrete" and meta["scenario"]["name"] == "7.5lb-F"  # type: ignore[index]
    meta = simulate(s.with_overrides(declare_payload=False), duration=0.1, controller=standing_pd).metadata
    assert "payload" not in meta
    assert effects[0]["params"]["mass"] == pytest.approx(1.5 + 7.5 * LB)  # type: ignore[index]


def test_sensor_noise_of_the_realistic_preset(standing_pd: StandingPD) -> None:
    # legacy: the go1 preset adds the estimate's yaw drift to the logged orientation on top of the IMU noise
    log = simulate(
        get_scenario("realistic").with_overrides(profile="stand", twin="legacy"), duration=1.0, controller=standing_pd
    )
    assert np.std(log.imu_gyro - log.gt_angvel) == pytest.approx(0.005, rel=0.1)
    angle = 2 * np.arccos(np.clip(np.abs(np.sum(log.imu_quat * log.gt_quat, axis=1)), 0, 1))
    assert np.sqrt(np.mean(angle**2)) == pytest.approx(0.002 * np.sqrt(3), rel=0.15)
    assert simulate(
        get_scenario("realistic").with_overrides(profile="stand", twin="legacy"), duration=0.2, controller=StandingPD()
    ).q[5] == pytest.approx(log.q[5])  # same seed, same noise
    with pytest.raises(ConfigError, match="duration=-1"):
        simulate(get_scenario("mount"), duration=-1, controller=standing_pd)


@pytest.mark.parametrize("suffix", [".csv", ".mcap"])
def test_log_round_trip_through_the_importer(tmp_path: Path, suffix: str, standing_pd: StandingPD) -> None:
    s = get_scenario("10lb").with_overrides(profile="forward", effects=(parse_effect("command_delay:steps=1"),))
    log = simulate(s, duration=0.3, controller=standing_pd)
    path = log.write(tmp_path / f"twin{suffix}")
    run = import_log(path, get_preset("ros2-standard"))
    assert len(run) == len(log)
    np.testing.assert_allclose(run.array("q"), log.q, atol=1e-9)
    np.testing.assert_allclose(run.array("tau_cmd"), log.tau_cmd, atol=1e-9)
    np.testing.assert_allclose(run.array("tau_meas"), log.tau_meas, atol=1e-9)
    np.testing.assert_allclose(run.array("gt_linvel"), log.gt_linvel, atol=1e-9)
    np.testing.assert_allclose(run.array("foot_force"), log.foot_force, atol=1e-9)
    assert run.meta.payload.label == "10lb" and run.meta.payload.mass_kg == pytest.approx(1.5 + 10 * LB)
    # the go1 preset's own joint friction and armature travel with the log as ground truth
    assert [e.name for e in run.meta.effects] == ["payload", "command_delay", "joint_friction", "joint_armature"]


def test_foot_forces_match_mujoco_contact_force(standing_pd: StandingPD) -> None:
    import mujoco

    from rina_logs.replay.twin.plant import build_plant
    from rina_logs.replay.twin.sim import _foot_normal_forces

    plant = build_plant(get_scenario("mount"))
    m, d, idx = plant.model, plant.data, plant.index
    q0 = d.qpos[idx.qadr].copy()
    for _ in range(300):
        d.ctrl[idx.actuator] = 60.0 * (q0 - d.qpos[idx.qadr]) - 2.0 * d.qvel[idx.dofadr]
        mujoco.mj_step(m, d)
    foot_of_geom = [-1] * m.ngeom
    for leg, geom in enumerate(idx.foot_geom):
        foot_of_geom[int(geom)] = leg
    fast, generic = np.zeros(4), np.zeros(4)
    _foot_normal_forces(m, d, foot_of_geom, True, fast)
    _foot_normal_forces(m, d, foot_of_geom, False, generic)  # the mj_contactForce path of pyramidal cones
    slow, f6 = np.zeros(4), np.zeros(6)
    for i in range(d.ncon):
        for leg, g in enumerate(idx.foot_geom):
            if g in (d.contact.geom[i, 0], d.contact.geom[i, 1]):
                mujoco.mj_contactForce(m, d, i, f6)
                slow[leg] += f6[0]
    assert slow.sum() > 50.0
    np.testing.assert_allclose(fast, slow, atol=1e-9)
    np.testing.assert_allclose(generic, slow, atol=1e-9)
