"""Nominal controller Φ: gait, swing, footsteps, force QP, WBIC consistency and a short closed-loop walk."""

from __future__ import annotations

import math
from types import ModuleType

import numpy as np
import pinocchio as pin
import pytest

from rina_logs.errors import ConfigError
from rina_logs.replay.twin.controller import ControllerConfig, ControllerObs, WBICController
from rina_logs.replay.twin.footstep import raibert_footstep
from rina_logs.replay.twin.force_qp import srb_forces
from rina_logs.replay.twin.gait import TrotScheduler
from rina_logs.replay.twin.swing import swing_reference
from rina_logs.replay.twin.wbic import Task, prioritised_accelerations, relax_and_solve
from rina_logs.robots.model import load_robot
from tests.fixtures.scripts import load_script


@pytest.fixture(scope="module")
def loop() -> ModuleType:
    """The self-contained MuJoCo closed loop of benchmarks/controller_speed.py."""
    return load_script("benchmarks/controller_speed.py", "controller_speed_bench")


@pytest.mark.parametrize(
    ("field", "value", "match"),
    [
        ("duty", 0.95, "duty is out of range, got 0.95"),
        ("body_height", 0.5, "body_height is out of range, got 0.5"),
        ("gait_period", -0.3, "gait_period must be a positive number, got -0.3"),
        ("kp_pos", (1.0, 2.0), r"kp_pos must be 3 positive numbers, got \(1.0, 2.0\)"),
        ("fz_min", 500.0, "fz_min is out of range, got 500.0"),
        ("mu", "high", "mu must be a finite number, got 'high'"),
        ("hip_xy", ((0.2, 1.0),), r"hip_xy must be 4 pairs"),
    ],
)
def test_config_rejects_bad_values(field: str, value: object, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        ControllerConfig(**{field: value})  # type: ignore[arg-type]


def test_trot_pairs_diagonals_and_covers_the_cycle() -> None:
    gait = TrotScheduler(0.4, 0.5)
    assert gait.state(-0.1).stance.all()
    for t in np.linspace(0.0, 0.8, 41)[:-1] + 1e-4:
        s = gait.state(float(t))
        assert s.stance[0] == s.stance[3] and s.stance[1] == s.stance[2] and s.stance[0] != s.stance[1]
        assert np.all((s.progress >= 0) & (s.progress < 1))
        seg = np.where(s.stance, gait.stance_time, gait.swing_time)
        np.testing.assert_allclose(s.remaining, (1 - s.progress) * seg)
    assert gait.state(0.05).stance.tolist() == [True, False, False, True]
    assert gait.state(0.25).stance.tolist() == [False, True, True, False]


def test_swing_reference_endpoints_apex_and_derivatives() -> None:
    p0, pf, h, dur = np.array([0.1, -0.1, 0.02]), np.array([0.2, -0.12, 0.03]), 0.08, 0.2
    pos0, vel0, _ = swing_reference(p0, pf, h, 0.0, dur)
    pos1, vel1, _ = swing_reference(p0, pf, h, 1.0, dur)
    np.testing.assert_allclose(pos0, p0)
    np.testing.assert_allclose(pos1, pf)
    np.testing.assert_allclose(vel0, 0, atol=1e-12)
    np.testing.assert_allclose(vel1, 0, atol=1e-12)
    assert swing_reference(p0, pf, h, 0.5, dur)[0][2] == pytest.approx(0.03 + h)
    eps = 1e-6
    for s in (0.2, 0.4, 0.7, 0.9):  # velocity and acceleration are the time derivatives of position
        pa, va, aa = swing_reference(p0, pf, h, s, dur)
        pb, vb, _ = swing_reference(p0, pf, h, s + eps / dur, dur)
        np.testing.assert_allclose((pb - pa) / eps, va, atol=1e-4)
        np.testing.assert_allclose((vb - va) / eps, aa, rtol=1e-3, atol=1e-2)


def test_raibert_footstep_hip_projection_feedback_and_reach() -> None:
    hip = np.array([0.1881, -0.12675])
    zero = np.zeros(2)
    still = raibert_footstep(
        np.array([1.0, 2.0, 0.28]), 0.0, hip, zero, zero, 0.0, 0.0, 0.1, 0.18, 0.08, 0.28, 0.18, 0.0
    )
    np.testing.assert_allclose(still, [1.1881, 2.0 - 0.12675, 0.0])
    fast = raibert_footstep(
        np.array([0.0, 0.0, 0.28]),
        0.0,
        hip,
        np.array([0.6, 0.0]),
        np.array([0.5, 0.0]),
        0.0,
        0.0,
        0.0,
        0.18,
        0.08,
        0.28,
        0.18,
        0.0,
    )
    assert fast[0] - hip[0] == pytest.approx(0.5 * 0.18 * 0.6 + 0.08 * 0.1)  # symmetric stance + feedback
    clipped = raibert_footstep(
        np.zeros(3), 0.0, hip, np.array([5.0, 0.0]), zero, 0.0, 0.0, 0.0, 0.18, 0.08, 0.28, 0.18, 0.0
    )
    assert math.hypot(*(clipped[:2] - hip)) == pytest.approx(0.18)


def test_srb_forces_support_weight_and_respect_the_cone() -> None:
    feet = np.array([[0.19, -0.13, 0.0], [0.19, 0.13, 0.0], [-0.19, -0.13, 0.0], [-0.19, 0.13, 0.0]])
    com, mass, inertia, w = np.array([0.0, 0.0, 0.28]), 12.7, np.diag([0.14, 0.40, 0.42]), np.ones(6)
    f = srb_forces(feet, com, mass, inertia, np.zeros(3), np.zeros(3), 9.81, 0.6, 2.0, 200.0, w, 1e-4)
    assert f[:, 2].sum() == pytest.approx(mass * 9.81, rel=1e-3)
    np.testing.assert_allclose(f[:, 2], mass * 9.81 / 4, rtol=1e-3)
    f = srb_forces(
        feet, com, mass, inertia, np.array([20.0, 0.0, 0.0]), np.zeros(3), 9.81, 0.6, 2.0, 200.0, w, 1e-4
    )  # asks for more than friction allows
    assert np.all(np.abs(f[:, 0]) <= 0.6 * f[:, 2] + 1e-6)
    assert f[:, 0].sum() == pytest.approx(0.6 * f[:, 2].sum(), rel=1e-3)


def test_wbic_torques_satisfy_the_full_dynamics() -> None:
    robot = load_robot()
    model, data = robot.model, robot.model.createData()
    rng = np.random.default_rng(3)
    q = robot.configuration([0.0, 0.0, 0.28], [0.999, 0.02, -0.03, 0.01], np.tile([0.0, 0.8, -1.6], 4))
    q[3:7] /= np.linalg.norm(q[3:7])
    v = rng.normal(0.0, 0.2, model.nv)
    pin.forwardKinematics(model, data, q, v, np.zeros(model.nv))
    pin.computeJointJacobians(model, data)
    pin.crba(model, data, q)
    pin.nonLinearEffects(model, data, q, v)
    pin.updateFramePlacements(model, data)
    lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    feet = [robot.foot_frames[leg] for leg in ("FR", "RL")]
    jc = np.vstack([pin.getFrameJacobian(model, data, f, lwa)[:3] for f in feet])
    drift = np.concatenate([pin.getFrameClassicalAcceleration(model, data, f, lwa).linear for f in feet])
    j_ori = np.zeros((3, model.nv))
    j_ori[:, 3:6] = np.eye(3)
    m_inv = np.linalg.inv(data.M)
    vdot = prioritised_accelerations(m_inv, jc, drift, [Task(j_ori, np.zeros(3), np.array([0.5, -0.2, 0.1]))])
    np.testing.assert_allclose(jc @ vdot, -drift, atol=1e-8)  # stance feet do not accelerate
    np.testing.assert_allclose(vdot[3:6], [0.5, -0.2, 0.1], atol=1e-6)  # the task holds in the null space
    f_ref = np.array([0.0, 0.0, 62.0, 0.0, 0.0, 62.0])
    res = relax_and_solve(data.M, data.nle, jc, vdot, f_ref, 0.6, 2.0, 200.0, np.full(12, 40.0), np.full(6, 0.1), 1.0)
    tau_full = np.concatenate([np.zeros(6), res.tau])
    np.testing.assert_allclose(data.M @ res.vdot + data.nle, tau_full + jc.T @ res.forces.reshape(-1), atol=1e-8)
    assert np.all(np.abs(res.forces[:, :2]) <= 0.6 * res.forces[:, 2:3] + 1e-9)


def test_controller_step_outputs_and_stance_contract() -> None:
    ctl = WBICController()
    obs = ControllerObs(
        t=0.0,
        base_pos=np.array([0.0, 0.0, 0.28]),
        base_quat_wxyz=np.array([1.0, 0, 0, 0]),
        base_linvel_world=np.zeros(3),
        base_angvel_body=np.zeros(3),
        q=np.tile([0.0, 0.8, -1.6], 4),
        dq=np.zeros(12),
    )
    out = ctl.step(obs, np.zeros(6))
    assert out.tau.shape == (12,) and out.contact_plan.tolist() == [True] * 4 and out.foot_forces.shape == (4, 3)
    assert out.foot_forces[:, 2].sum() == pytest.approx(ctl.robot.total_mass * 9.81, rel=0.15)
    assert np.all(np.abs(out.tau) <= np.tile([23.7, 23.7, 35.55], 4) + 1e-9)
    obs.t = 0.6  # after the settle: a trot pair is in swing and carries no force
    out = ctl.step(obs, np.array([0.5, 0, 0, 0, 0, 0]))
    assert out.contact_plan.sum() == 2
    np.testing.assert_allclose(out.foot_forces[~out.contact_plan], 0.0)


def test_walks_forward_half_a_metre_per_second(loop: ModuleType) -> None:
    res = loop.run_loop("forward 0.5", 5.0)
    assert not res.fell, f"fell at t = {res.t_end:.2f} s"
    assert res.lin_rmse <= 0.10 and res.ang_rmse <= 0.45, (res.lin_rmse, res.ang_rmse)


@pytest.mark.slow
def test_tracking_table_60s(loop: ModuleType) -> None:
    base = {p: loop.run_loop(p, 60.0) for p in ("forward 0.5", "lateral 0.3", "yaw 0.6", "mixed")}
    for profile, r in base.items():
        assert not r.fell, profile
        assert r.lin_rmse <= 0.10 and r.ang_rmse <= 0.45, (profile, r.lin_rmse, r.ang_rmse)
    assert not loop.run_loop("mixed", 60.0, "10 lb centred").fell
    for payload in ("7.5 lb F", "7.5 lb L", "7.5 lb FL"):
        r = loop.run_loop("mixed", 60.0, payload)
        assert not r.fell, payload
        assert r.lin_rmse + r.ang_rmse > base["mixed"].lin_rmse + base["mixed"].ang_rmse, payload
