"""End to end: the torques the twin's motors applied to swing legs are what the nominal Pinocchio model predicts.

A leg off the ground feels no contact force, and its joint rows of M v̇ + h do not involve the trunk's mass, so even
with a 10 lb payload the nominal model must explain the measured torque of swing legs from the logged motion alone
(v̇ by a forward difference over one 2 ms control step). This checks joint order, frames, the free-joint velocity
conventions and the torque path (command -> motor -> tau_meas) of the whole loop at once.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from rina_logs.replay.twin.effects import parse_effect
from rina_logs.replay.twin.scenarios import get_scenario
from rina_logs.replay.twin.sim import simulate
from rina_logs.robots.model import load_robot


def test_swing_leg_torques_match_the_nominal_model() -> None:
    # the legacy twin: its plant has nothing the nominal model lacks (go1 adds armature and friction on purpose)
    log = simulate(get_scenario("10lb").with_overrides(profile="forward", twin="legacy"), duration=2.5)
    assert not log.fell
    robot = load_robot()
    data = robot.new_data()
    v_body = log.body_linvel()
    v = np.array([robot.velocity(v_body[k], log.gt_angvel[k], log.dq[k]) for k in range(len(log))])
    errors, torques = [], []
    for k in range(600, len(log) - 1):  # walking (the trot starts after the 0.5 s settle)
        swing = ~(log.contact[k - 1] | log.contact[k] | log.contact[k + 1])
        if not swing.any():
            continue
        q = robot.configuration(log.gt_pos[k], log.gt_quat[k], log.q[k])
        tau = pin.rnea(robot.model, data, q, v[k], (v[k + 1] - v[k]) / 0.002)[robot.v_index]
        for leg in np.flatnonzero(swing):
            cols = slice(3 * leg, 3 * leg + 3)
            errors.append(tau[cols] - log.tau_meas[k, cols])
            torques.append(log.tau_meas[k, cols])
    err, ref = np.array(errors), np.array(torques)
    assert len(err) > 500  # a trot keeps two legs in the air about half the time
    rms_err, rms_ref = np.sqrt(np.mean(err**2, axis=0)), np.sqrt(np.mean(ref**2, axis=0))
    assert np.all(rms_err < 0.02), rms_err  # N*m, hip / thigh / calf
    assert np.all(rms_err < 0.02 * rms_ref), (rms_err, rms_ref)


def test_injected_friction_shows_in_the_swing_leg_residual() -> None:
    """FR friction (Coulomb 0.3 N*m, viscous 0.05 N*m*s/rad): tau_meas − nominal ID on the swinging FR leg fits it."""
    effect = parse_effect("joint_friction:joints=FR_*,coulomb=0.3,viscous=0.05")
    log = simulate(
        get_scenario("mount").with_overrides(profile="forward", effects=(effect,), twin="legacy"), duration=2.5
    )
    robot = load_robot()
    data = robot.new_data()
    v_body = log.body_linvel()
    v = np.array([robot.velocity(v_body[k], log.gt_angvel[k], log.dq[k]) for k in range(len(log))])
    features, residual = [], []
    for k in range(600, len(log) - 1):
        if log.contact[k - 1 : k + 2, 0].any():  # FR only while it swings
            continue
        q = robot.configuration(log.gt_pos[k], log.gt_quat[k], log.q[k])
        tau = pin.rnea(robot.model, data, q, v[k], (v[k + 1] - v[k]) / 0.002)[robot.v_index]
        for j in range(3):
            if abs(log.dq[k, j]) > 0.3:  # sliding, away from the stick region
                features.append([np.sign(log.dq[k, j]), log.dq[k, j]])
                residual.append(log.tau_meas[k, j] - tau[j])
    coulomb, viscous = np.linalg.lstsq(np.array(features), np.array(residual), rcond=None)[0]
    assert len(features) > 300
    assert 0.24 < coulomb < 0.33 and 0.03 < viscous < 0.07, (coulomb, viscous)
    assert coulomb + 2.0 * viscous == pytest.approx(0.3 + 2.0 * 0.05, rel=0.1)  # the torque at 2 rad/s
