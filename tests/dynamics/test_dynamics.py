"""Per-sample and batched inverse dynamics agree, and mean what ARCHITECTURE.md says."""

from __future__ import annotations

import time

import numpy as np
import pinocchio as pin

from rina_logs.dynamics import actual_torque_sample, contact_free_residual_sample
from rina_logs.dynamics_batch import BatchDynamics, actual_torques, base_blocks, stance_projection
from rina_logs.robots.kinematics import leg_kinematics
from rina_logs.robots.model import RobotModel

STAND = [0.0, 0.8, -1.6] * 4


def _pin_state(robot: RobotModel, s, i: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rot = s.rot[i]
    v_body = rot.T @ s.linvel[i]
    vdot = rot.T @ s.linacc[i] - np.cross(s.angvel[i], v_body)
    q = robot.configuration(np.array([0.3, -1.0, 0.4]), s.quat[i], s.q[i])
    return q, robot.velocity(v_body, s.angvel[i], s.dq[i]), robot.velocity(vdot, s.angacc[i], s.ddq[i])


def test_standing_still_forces_carry_the_weight(robot: RobotModel) -> None:
    data = robot.new_data()
    q = robot.configuration([0, 0, 0.3], [1, 0, 0, 0], STAND)
    zero = np.zeros(robot.model.nv)
    a_act = actual_torque_sample(robot, data, q, zero, zero, np.ones(4, bool))
    # the static torques the weight needs: knees (calves) hold the body up, positive in the Go1 convention
    assert np.all(a_act[2::3] > 3.0)
    tau_id = pin.rnea(robot.model, data, q, zero, zero)
    res = actual_torques(robot, np.eye(3)[None], np.array([STAND]), np.zeros((1, 12)), np.zeros((1, 12)),
                         np.zeros((1, 3)), np.zeros((1, 3)), np.zeros((1, 3)), np.zeros((1, 3)),
                         np.ones((1, 4), bool))  # fmt: skip
    assert abs(res.fhat_world[0, :, 2].sum() - robot.total_mass * 9.81) < 1e-3
    np.testing.assert_allclose(res.tau_id[0], tau_id, atol=1e-9)
    np.testing.assert_allclose(res.a_act[0], a_act, atol=1e-6)


def test_batch_equals_per_sample(robot: RobotModel, states) -> None:
    s = states
    res = actual_torques(robot, s.rot, s.q, s.dq, s.ddq, s.linvel, s.angvel, s.linacc, s.angacc, s.contact,
                         s.tau_cmd)  # fmt: skip
    data = robot.new_data()
    for i in range(len(s.q)):
        q, v, a = _pin_state(robot, s, i)
        np.testing.assert_allclose(res.tau_id[i], pin.rnea(robot.model, data, q, v, a), atol=1e-8)
        np.testing.assert_allclose(actual_torque_sample(robot, data, q, v, a, s.contact[i]), res.a_act[i], atol=1e-6)
        r = contact_free_residual_sample(robot, data, q, v, a, s.contact[i], s.tau_cmd[i])
        np.testing.assert_allclose(r, res.rfree[i], atol=1e-8)
    assert res.res is not None
    np.testing.assert_allclose(res.res, res.a_act - s.tau_cmd)


def test_residual_vanishes_when_the_command_is_what_the_motion_needed(robot: RobotModel, states) -> None:
    s = states
    four = np.ones_like(s.contact)  # with 4 stance feet the base rows are always balanced
    first = actual_torques(robot, s.rot, s.q, s.dq, s.ddq, s.linvel, s.angvel, s.linacc, s.angacc, four)
    again = actual_torques(robot, s.rot, s.q, s.dq, s.ddq, s.linvel, s.angvel, s.linacc, s.angacc, four,
                           first.a_act)  # fmt: skip
    assert again.rfree is not None and again.res is not None
    assert np.abs(again.res).max() < 1e-12
    # only the bias of the tiny damping of the normal equations remains
    assert np.abs(again.rfree).max() < 1e-4 * np.abs(first.tau_id).max()


def test_projector_removes_every_stance_force_direction(robot: RobotModel, states) -> None:
    s = states
    kin = leg_kinematics(robot, s.q)
    rng = np.random.default_rng(3)
    forces = rng.normal(0, 50, (len(s.q), 12)) * np.repeat(s.contact, 3, axis=1)
    jac = kin.full_jacobian().reshape(len(s.q), 12, -1)
    gen = np.einsum("nki,nk->ni", jac, forces)  # J_cᵀ f: fully explainable by contact forces
    np.testing.assert_allclose(stance_projection(kin, s.contact, gen), gen, atol=1e-3)


def test_sensed_forces_settle_the_load_split_the_base_rows_leave_open(robot: RobotModel, states) -> None:
    s = states
    n = len(s.q)
    four = np.ones((n, 4), bool)  # 12 force components, 6 base rows: the split between the legs is not observable
    kin = leg_kinematics(robot, s.q)
    plain = actual_torques(robot, s.rot, s.q, s.dq, s.ddq, s.linvel, s.angvel, s.linacc, s.angacc, four, kin=kin)
    amat = np.swapaxes(base_blocks(kin.foot_pos), -1, -2)  # (n, 6, 12)
    rng = np.random.default_rng(5)
    z = rng.normal(0, 40, (n, 12, 1))
    null = z - np.swapaxes(amat, -1, -2) @ np.linalg.solve(amat @ np.swapaxes(amat, -1, -2), amat @ z)
    f_base = np.einsum("nji,nlj->nli", s.rot, plain.fhat_world).reshape(n, 12) + null[..., 0]
    true = f_base.reshape(n, 4, 3)  # another split that balances the base rows just as well
    dyn = BatchDynamics(robot)
    exact = dyn.solve(plain.tau_id, kin, four, s.rot, s.tau_cmd, prior=true)
    # (to the bias of the 1e-6 damping of the normal equations: ~0.02 N on forces of ~50 N)
    np.testing.assert_allclose(np.einsum("nij,nlj->nli", s.rot, true), exact.fhat_world, atol=0.05)
    legs = plain.tau_id.copy()
    for li in range(4):
        legs[:, kin.leg_cols[li]] -= np.einsum("nji,nj->ni", kin.leg_jac[:, li], true[:, li])
    np.testing.assert_allclose(exact.a_act, legs[:, robot.v_index], atol=0.05)
    assert np.abs(plain.a_act - exact.a_act).max() > 10.0  # minimum norm misses that split by far
    # a prior that does not balance the base: f̂ still balances it exactly, the prior only fills the open part
    off = dyn.solve(plain.tau_id, kin, four, s.rot, s.tau_cmd, prior=true + rng.normal(0, 30, true.shape))
    f_off = np.einsum("nji,nlj->nli", s.rot, off.fhat_world).reshape(n, 12, 1)
    np.testing.assert_allclose((amat @ f_off)[..., 0], plain.tau_id[:, :6], atol=0.05)
    assert off.rfree is not None and exact.rfree is not None
    np.testing.assert_allclose(off.rfree, exact.rfree)  # r never depends on f̂


def test_sample_function_is_fast(robot: RobotModel) -> None:
    data = robot.new_data()
    q = robot.configuration([0, 0, 0.3], [1, 0, 0, 0], STAND)
    v = np.full(robot.model.nv, 0.1)
    contact = np.array([True, False, False, True])
    actual_torque_sample(robot, data, q, v, v, contact)
    n = 300
    start = time.perf_counter()
    for _ in range(n):
        actual_torque_sample(robot, data, q, v, v, contact)
    per_call = (time.perf_counter() - start) / n
    assert per_call < 300e-6, f"{per_call * 1e6:.0f} µs per call"  # tens of µs unloaded; bound for a busy CI box


def test_imu_inverse_dynamics_needs_no_base_linear_velocity(robot: RobotModel, states) -> None:
    s = states
    dyn = BatchDynamics(robot)
    full = actual_torques(robot, s.rot, s.q, s.dq, s.ddq, s.linvel, s.angvel, s.linacc, s.angacc, s.contact)
    # what the accelerometer at the base origin reads: Rᵀ (p̈ − g)
    specific = np.einsum("nji,nj->ni", s.rot, s.linacc - np.array([0.0, 0.0, -9.81]))
    joints = dyn.imu_inverse_dynamics(s.rot, s.q, s.dq, s.ddq, s.angvel, specific, s.angacc)
    np.testing.assert_allclose(joints, full.tau_id[:, robot.v_index], atol=1e-8)


def test_sample_with_foot_sensors_equals_the_batch_prior_path(robot: RobotModel, states) -> None:
    """The closed loop's per-step a_act uses the sensed normal forces exactly as the offline stage does."""
    s = states
    n = len(s.q)
    four = np.ones((n, 4), bool)
    kin = leg_kinematics(robot, s.q)
    rng = np.random.default_rng(11)
    normal = rng.uniform(5.0, 60.0, (n, 4))
    world = np.zeros((n, 4, 3))
    world[:, :, 2] = normal
    base_prior = np.einsum("nji,nlj->nli", s.rot, world)  # the batch path takes the prior in the base frame
    plain = actual_torques(robot, s.rot, s.q, s.dq, s.ddq, s.linvel, s.angvel, s.linacc, s.angacc, four, kin=kin)
    batch = BatchDynamics(robot).solve(plain.tau_id, kin, four, s.rot, s.tau_cmd, prior=base_prior)
    data = robot.new_data()
    for i in range(n):
        q, v, a = _pin_state(robot, s, i)
        sample = actual_torque_sample(robot, data, q, v, a, four[i], normal[i])
        np.testing.assert_allclose(sample, batch.a_act[i], atol=1e-4)
    assert np.abs(batch.a_act - plain.a_act).max() > 1.0  # the sensors change the split, so the check has teeth
