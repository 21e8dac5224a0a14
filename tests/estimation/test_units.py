"""Unit checks of the estimation building blocks: kinematics, Kalman, contacts, derivatives, orientation."""

from __future__ import annotations

import numpy as np
import pytest

from rina_logs.errors import ConfigError
from rina_logs.estimation.config import EstimateConfig
from rina_logs.estimation.contacts import force_from_torque, hysteresis
from rina_logs.estimation.derivatives import differentiate
from rina_logs.estimation.kalman import FilterInputs, KalmanConfig, contact_trust, run_filterpy, run_scan
from rina_logs.estimation.kalman_banded import run_banded
from rina_logs.orientation import integrate_gyro, rotation_matrices, tilt_from_gravity
from rina_logs.robots.kinematics import _leg_kinematics_pinocchio, leg_kinematics
from rina_logs.robots.model import RobotModel


def test_vectorised_kinematics_equal_pinocchio(robot: RobotModel) -> None:
    q = np.random.default_rng(0).uniform(-1.2, 1.2, (40, 12))
    fast, ref = leg_kinematics(robot, q), _leg_kinematics_pinocchio(robot, q)
    np.testing.assert_allclose(fast.foot_pos, ref.foot_pos, atol=1e-12)
    np.testing.assert_allclose(fast.full_jacobian(), ref.full_jacobian(), atol=1e-12)
    np.testing.assert_allclose(fast.leg_axes, ref.leg_axes, atol=1e-12)


def test_shifted_point_jacobian_matches_finite_differences(robot: RobotModel) -> None:
    rng = np.random.default_rng(1)
    q = rng.uniform(-1, 1, (1, 12))
    local = np.array([0.01, -0.02, -0.02])  # a point fixed in each calf, given in the calf frame at q
    kin = leg_kinematics(robot, q)
    import pinocchio as pin

    model, data = robot.model, robot.new_data()
    qp = pin.neutral(model)
    qp[:7] = (0, 0, 0, 0, 0, 0, 1)
    qp[robot.q_index] = q[0]

    def point(qv: np.ndarray) -> np.ndarray:
        pin.framesForwardKinematics(model, data, qv)
        frame = data.oMf[robot.foot_frames["FL"]]
        return frame.translation + frame.rotation @ local

    pin.framesForwardKinematics(model, data, qp)
    offset = data.oMf[robot.foot_frames["FL"]].rotation @ local
    shifted = kin.shifted(np.broadcast_to(offset, (1, 4, 3)))
    eps = 1e-7
    for k, joint in enumerate((3, 4, 5)):  # FL joints
        bumped = qp.copy()
        bumped[robot.q_index[joint]] += eps
        column = (point(bumped) - point(qp)) / eps
        np.testing.assert_allclose(shifted.leg_jac[0, 1, :, k], column, atol=1e-6)


def _random_inputs(n: int, seed: int = 1) -> FilterInputs:
    rng = np.random.default_rng(seed)
    dt = 0.002
    phase = (np.arange(n) * dt / 0.3) % 1.0
    contact = np.zeros((n, 4), bool)
    contact[:, [0, 3]] = (phase < 0.55)[:, None]
    contact[:, [1, 2]] = ((phase > 0.5) | (phase < 0.05))[:, None]
    return FilterInputs(dt=dt, acc=rng.normal(0, 1, (n, 3)),
                        foot_rel=rng.normal(0, 0.2, (n, 4, 3)) + np.array([0, 0, -0.3]),
                        foot_vel=rng.normal(0, 0.1, (n, 4, 3)), trust=contact_trust(contact, dt, 0.02))  # fmt: skip


@pytest.mark.parametrize("use_height", [True, False])
def test_vectorised_kalman_equals_filterpy(use_height: bool) -> None:
    inputs = _random_inputs(700)
    cfg = KalmanConfig(use_foot_height=use_height)
    ref = run_filterpy(inputs, cfg)
    for fast in (run_scan(inputs, cfg), run_banded(inputs, cfg)):
        np.testing.assert_allclose(fast.filtered, ref.filtered, atol=1e-7)
        np.testing.assert_allclose(fast.smoothed, ref.smoothed, atol=1e-7)


def test_kalman_tracks_a_known_motion() -> None:
    # base accelerating along x on four planted feet: the filter must follow the true velocity
    n, dt = 1500, 0.002
    t = np.arange(n) * dt
    vel = np.stack([0.5 * np.sin(2 * t), 0.1 * t, np.zeros(n)], axis=1)
    acc = np.gradient(vel, dt, axis=0)
    pos = np.cumsum(vel, axis=0) * dt + np.array([0, 0, 0.3])
    feet = np.array([[0.2, -0.15, 0.0], [0.2, 0.15, 0.0], [-0.2, -0.15, 0.0], [-0.2, 0.15, 0.0]])
    rng = np.random.default_rng(2)
    inputs = FilterInputs(dt=dt, acc=acc + rng.normal(0, 0.2, (n, 3)), foot_rel=feet[None] - pos[:, None],
                          foot_vel=np.repeat(vel[:, None], 4, axis=1) + rng.normal(0, 0.05, (n, 4, 3)),
                          trust=np.ones((n, 4)))  # fmt: skip
    result = run_banded(inputs, KalmanConfig())
    assert np.sqrt(np.mean((result.smoothed[:, 3:6] - vel) ** 2)) < 0.01
    assert np.sqrt(np.mean((result.filtered[:, 3:6] - vel) ** 2)) < 0.02


def test_contact_trust_ramps_after_touchdown() -> None:
    contact = np.zeros((30, 4), bool)
    contact[10:, 0] = True
    trust = contact_trust(contact, 0.002, 0.01)  # 5 samples of ramp
    np.testing.assert_allclose(trust[9:16, 0], [0, 0.2, 0.4, 0.6, 0.8, 1.0, 1.0])
    assert np.all(trust[:, 1:] == 0)


@pytest.mark.parametrize(("field", "value", "match"), [
    ("accel_noise", -1.0, "kalman.accel_noise must be a positive number, got -1.0"),
    ("swing_scale", 0.5, "kalman.swing_scale must be >= 1, got 0.5"),
    ("trust_ramp_s", float("nan"), "kalman.trust_ramp_s must be >= 0"),
])  # fmt: skip
def test_kalman_config_is_validated(field: str, value: float, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        KalmanConfig(**{field: value})


def test_estimate_config_is_validated() -> None:
    with pytest.raises(ConfigError, match=r"force_off_n \(20.0\) must be >= 0 and below force_on_n \(10.0\)"):
        EstimateConfig(force_on_n=10.0, force_off_n=20.0)
    with pytest.raises(ConfigError, match=r"sg_order must be an integer in 1\.\.5, got 9"):
        EstimateConfig(sg_order=9)
    with pytest.raises(ConfigError, match="foot_radius_m must be in"):
        EstimateConfig(foot_radius_m=-0.1)
    assert EstimateConfig().window(0.03, 500.0) == 15


def test_hysteresis_holds_between_thresholds() -> None:
    force = np.array([0, 5, 15, 9, 7, 9, 5, 9, 13, 0], float)[:, None]
    flags = hysteresis(force, on=12.0, off=6.0)[:, 0]
    assert flags.tolist() == [False, False, True, True, True, True, False, False, True, False]


def test_force_from_torque_recovers_the_ground_force(robot: RobotModel) -> None:
    rng = np.random.default_rng(4)
    q = np.tile([0.0, 0.8, -1.6], 4) + rng.normal(0, 0.1, (5, 12))
    kin = leg_kinematics(robot, q)
    force = np.zeros((5, 4, 3))
    force[..., 2] = rng.uniform(0, 80, (5, 4))  # ground pushes up; base level (R = I)
    tau_g = rng.normal(0, 1, (5, 4, 3))
    tau = tau_g - np.einsum("nlji,nlj->nli", kin.leg_jac, force)  # τ = τ_g − Jᵀ f in stance
    est = force_from_torque(tau, tau_g, kin.leg_jac, np.repeat(np.eye(3)[None], 5, axis=0))
    np.testing.assert_allclose(est, force[..., 2], atol=1e-4)


def test_savgol_derivative_of_a_sine() -> None:
    dt = 0.002
    t = np.arange(2000) * dt
    x = np.stack([np.sin(3 * t), np.cos(5 * t)], axis=1)
    d = differentiate(x, dt, 15, 2)
    np.testing.assert_allclose(d[:, 0], 3 * np.cos(3 * t), atol=5e-3)
    np.testing.assert_allclose(d[:, 1], -5 * np.sin(5 * t), atol=2e-2)
    short = differentiate(x[:5], dt, 15, 2)  # shorter than the window: central differences
    np.testing.assert_allclose(short[:, 0], np.gradient(x[:5, 0], dt))


def test_gyro_integration_and_tilt() -> None:
    n, dt = 1001, 0.002
    gyro = np.tile([0.0, 0.0, 1.0], (n, 1))  # 1 rad/s yaw for 2 s
    quat = integrate_gyro(gyro, dt, np.array([1.0, 0, 0, 0]))
    np.testing.assert_allclose(quat[-1], [np.cos(1.0), 0, 0, np.sin(1.0)], atol=1e-9)
    tilted = rotation_matrices(tilt_from_gravity(np.array([-1.0, 2.0, 9.5]))[None])[0]
    np.testing.assert_allclose(tilted.T @ [0, 0, 1], np.array([-1.0, 2.0, 9.5]) / np.linalg.norm([-1, 2, 9.5]))
