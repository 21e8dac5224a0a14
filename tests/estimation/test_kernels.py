"""The compiled (numba) kernels: same numbers as the plain numpy forms, clear errors, and a cache fallback."""

from __future__ import annotations

import numpy as np
import pytest

from rina_logs.dynamics_batch import BatchDynamics, stance_projection
from rina_logs.errors import ModelError, RinaLogsError
from rina_logs.estimation.kalman import FilterInputs, KalmanConfig, contact_trust
from rina_logs.estimation.kalman_banded import run_banded
from rina_logs.jit import compile_stats, kernel
from rina_logs.orientation import normalize_quaternions, rotate, rotation_matrices
from rina_logs.robots.kinematics import foot_measurements, leg_kinematics
from rina_logs.robots.model import RobotModel


def _states(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    rot = rotation_matrices(normalize_quaternions(rng.normal(size=(n, 4))))
    q = np.tile([0.0, 0.8, -1.6], 4) + rng.normal(0, 0.3, (n, 12))
    return rot, q, rng.normal(0, 2, (n, 12)), rng.normal(0, 1, (n, 3))


def test_kernel_without_a_cache_location_still_compiles() -> None:
    namespace: dict[str, object] = {}
    exec("def twice(x):\n    return 2.0 * x\n", namespace)  # no source file: numba has nowhere to cache it
    compiled = kernel(namespace["twice"])  # type: ignore[arg-type]
    assert compiled(1.5) == 3.0
    stats = compile_stats()
    assert stats["kernels"] >= 1 and stats["signatures_compiled"] + stats["signatures_from_cache"] >= 1


def test_rotate_and_foot_measurements_equal_the_einsum_forms(robot: RobotModel) -> None:
    rot, q, dq, gyro = _states(50)
    kin = leg_kinematics(robot, q)
    vec = np.random.default_rng(1).normal(size=(50, 3))
    np.testing.assert_allclose(rotate(rot, vec), np.einsum("nij,nj->ni", rot, vec), atol=1e-14)
    np.testing.assert_allclose(rotate(rot, vec, inverse=True), np.einsum("nji,nj->ni", rot, vec), atol=1e-14)
    np.testing.assert_allclose(rotate(rot, kin.foot_pos), np.einsum("nij,nlj->nli", rot, kin.foot_pos), atol=1e-14)
    dq_leg = dq.reshape(50, 4, 3)  # Go1: our joint order is leg by leg, as the leg Jacobians' columns
    rel, vel = foot_measurements(rot, kin, dq_leg, gyro)
    leg_vel = np.einsum("nlij,nlj->nli", kin.leg_jac, dq_leg)
    expected = -np.einsum("nij,nlj->nli", rot, np.cross(gyro[:, None, :], kin.foot_pos) + leg_vel)
    np.testing.assert_allclose(rel, np.einsum("nij,nlj->nli", rot, kin.foot_pos), atol=1e-14)
    np.testing.assert_allclose(vel, expected, atol=1e-12)


def test_kalman_reports_a_broken_normal_equation_with_its_step() -> None:
    n, dt = 200, 0.002
    rng = np.random.default_rng(3)
    trust = contact_trust(np.ones((n, 4), bool), dt, 0.02)
    trust[120, 2] = np.nan  # a NaN noise scale makes step 120's information matrix NaN
    inputs = FilterInputs(dt=dt, acc=rng.normal(0, 1, (n, 3)), foot_rel=rng.normal(0, 0.2, (n, 4, 3)),
                          foot_vel=rng.normal(0, 0.1, (n, 4, 3)), trust=trust)  # fmt: skip
    with pytest.raises(RinaLogsError, match="Kalman normal equations are not positive definite at step 120"):
        run_banded(inputs, KalmanConfig())


def test_stance_solve_residual_equals_the_batched_projection(robot: RobotModel) -> None:
    rot, q, _, _ = _states(80, seed=4)
    rng = np.random.default_rng(5)
    kin = leg_kinematics(robot, q)
    contact = rng.random((80, 4)) > 0.3
    tau_id = rng.normal(0, 20, (80, robot.model.nv))
    tau_cmd = rng.normal(0, 5, (80, 12))
    result = BatchDynamics(robot).solve(tau_id, kin, contact, rot, tau_cmd)
    excess = tau_id.copy()
    excess[:, robot.v_index] -= tau_cmd
    assert result.rfree is not None
    np.testing.assert_allclose(result.rfree, excess - stance_projection(kin, contact, excess), atol=1e-8)
    assert np.all(result.fhat_world[~contact] == 0.0)  # swing feet carry nothing


def test_stance_solve_reports_a_sample_it_cannot_solve(robot: RobotModel) -> None:
    rot, q, _, _ = _states(10, seed=6)
    kin = leg_kinematics(robot, q)
    kin.foot_pos[7, 0] = np.nan
    with pytest.raises(ModelError, match="stance normal equations are not positive definite at sample 7"):
        BatchDynamics(robot).solve(np.zeros((10, robot.model.nv)), kin, np.ones((10, 4), bool), rot, None)


def test_kinematics_of_offset_points_in_one_pass_equal_the_shifted_feet(robot: RobotModel) -> None:
    _, q, _, _ = _states(30, seed=7)
    offset = np.random.default_rng(8).normal(0, 0.02, (30, 4, 3))
    once, twice = leg_kinematics(robot, q, offset), leg_kinematics(robot, q).shifted(offset)
    np.testing.assert_allclose(once.foot_pos, twice.foot_pos, atol=1e-15)
    np.testing.assert_allclose(once.leg_jac, twice.leg_jac, atol=1e-15)
    np.testing.assert_array_equal(once.leg_axes, twice.leg_axes)
