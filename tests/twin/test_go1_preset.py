"""The go1 twin preset: convex MPC, joint drive, velocity-estimate error, plant armature, the paper's metrics."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from rina_logs.errors import ConfigError
from rina_logs.replay.twin.controller import ControllerConfig, WBICController
from rina_logs.replay.twin.gait import TrotScheduler
from rina_logs.replay.twin.mpc import ConvexMPC, MPCProblem
from rina_logs.replay.twin.preset_models import EstimatedState, JointDrive
from rina_logs.replay.twin.presets import DEFAULT_PRESET, EstimateError, controller_config, get_preset
from rina_logs.replay.twin.scenarios import Scenario, load_scenarios
from rina_logs.replay.twin.sim import simulate
from rina_logs.replay.twin.twinlog import TwinLog

MASS = 12.0
INERTIA = np.diag([0.05, 0.2, 0.22])


def _standing_problem(x_ref_shift: np.ndarray | None = None, n: int = 10) -> MPCProblem:
    feet = np.array([[0.19, -0.13, -0.3], [0.19, 0.13, -0.3], [-0.19, -0.13, -0.3], [-0.19, 0.13, -0.3]])
    x0 = np.zeros(12)
    x0[5] = 0.3
    x_ref = np.tile(x0, (n, 1))
    if x_ref_shift is not None:
        x_ref = x_ref + x_ref_shift
    return MPCProblem(x0=x0, x_ref=x_ref, stance=np.ones((n, 4), dtype=bool), r_feet=np.tile(feet, (n, 1, 1)))


def test_mpc_holds_the_weight_standing_and_pushes_towards_a_commanded_velocity() -> None:
    mpc = ConvexMPC(MASS, INERTIA, mu=0.4)
    f = mpc.solve(_standing_problem())
    assert f.shape == (10, 4, 3)
    assert abs(f[0, :, 2].sum() - MASS * 9.81) < 0.01 * MASS * 9.81  # weight carried, not front-loaded
    assert np.abs(f[0, :, :2]).max() < 1.0  # nothing to push against
    shift = np.zeros((10, 12))
    shift[:, 9] = 0.5  # 0.5 m/s forward
    f = mpc.solve(_standing_problem(shift))
    assert f[0, :, 0].sum() > 5.0  # forward push
    assert np.all(np.abs(f[..., :2]) <= 0.4 * f[..., 2:3] + 1e-6)  # friction pyramid
    assert mpc.solves == 2


def test_go1_mpc_regularisation_is_the_cheetah_value_scaled_to_the_mass() -> None:
    from rina_logs.replay.twin.mpc import mass_scaled_alpha

    assert mass_scaled_alpha(9.0) == pytest.approx(4e-5) and mass_scaled_alpha(18.0) == pytest.approx(1e-5)
    ctl = WBICController(config=controller_config("go1"))
    assert ctl.mpc is not None and ctl.mpc.alpha == pytest.approx(4e-5 * (9.0 / ctl._mass) ** 2)
    assert 1.9e-5 < ctl.mpc.alpha < 2.1e-5  # the Go1's 12.7 kg
    fixed = WBICController(config=ControllerConfig(force_planner="mpc", mpc_alpha=1e-6))
    assert fixed.mpc is not None and fixed.mpc.alpha == 1e-6  # the earlier go1 value stays reachable
    # the real controller's plan carries a little more than mg in its first step standing and little at the end
    f = ConvexMPC(MASS, INERTIA, alpha=mass_scaled_alpha(MASS)).solve(_standing_problem())
    assert 1.0 < f[0, :, 2].sum() / (MASS * 9.81) < 1.1 and f[-1, :, 2].sum() < 0.5 * MASS * 9.81
    for bad in (0.0, -1e-5, float("nan"), True, "1e-5"):
        with pytest.raises(ConfigError, match="mpc_alpha must be a positive number or null"):
            ControllerConfig(mpc_alpha=bad)  # type: ignore[arg-type]


def test_mpc_gives_swing_legs_no_force() -> None:
    prob = _standing_problem()
    stance = np.ones((10, 4), dtype=bool)
    stance[:, [1, 2]] = False  # FL, RR in swing: a trot pair
    f = ConvexMPC(MASS, INERTIA).solve(MPCProblem(prob.x0, prob.x_ref, stance, prob.r_feet))
    assert np.all(f[:, [1, 2]] == 0.0) and f[0, :, 2].sum() > 0.8 * MASS * 9.81


def test_joint_drive_torque_speed_limit_and_pd() -> None:
    preset = get_preset("go1")
    drive = JointDrive(preset, np.full(12, 20.0))
    w_max = np.tile(np.asarray(preset.no_load_speed), 4)
    ff = np.full(12, 10.0)
    zero = np.zeros(12)
    assert np.allclose(drive.torque(ff, zero, w_max, None, None), 0.0)  # motoring at no-load speed: nothing
    assert np.allclose(drive.torque(ff, zero, -w_max, None, None), 10.0)  # braking is not limited
    assert np.allclose(drive.torque(ff, zero, zero, None, None), 10.0)
    pd = drive.torque(zero, zero, zero, np.full(12, 0.1), np.full(12, 1.0))
    assert np.allclose(pd, preset.joint_kp * 0.1 + preset.joint_kd * 1.0)
    assert not JointDrive(get_preset("legacy"), np.full(12, 20.0)).active


def test_estimated_state_lags_and_has_correlated_noise_of_the_given_size() -> None:
    lagged = EstimatedState(EstimateError(lag_s=0.02), 0.002, 50, np.random.default_rng(0))
    out = [lagged.estimate(k, k * 0.002, np.array([1.0, 0, 0, 0]), np.array([k, 0.0, 0.0]))[1][0] for k in range(50)]
    assert out[30] == pytest.approx(20.0) and out[5] == pytest.approx(0.0)  # 10 steps late, held at the start
    n = 200_000
    noisy = EstimatedState(EstimateError(sigma=0.04, tau_s=0.1), 0.002, n, np.random.default_rng(1))
    x = noisy.noise[:, 0]
    assert np.std(x) == pytest.approx(0.04, rel=0.1)
    corr = np.corrcoef(x[:-50], x[50:])[0, 1]  # 50 steps = 0.1 s = one correlation time
    assert corr == pytest.approx(math.exp(-1.0), abs=0.08)
    drift = EstimatedState(EstimateError(yaw_drift=0.01), 0.002, 10, np.random.default_rng(2))
    quat, vel = drift.estimate(0, 10.0, np.array([1.0, 0, 0, 0]), np.array([1.0, 0.0, 0.0]))
    assert 2 * math.atan2(quat[3], quat[0]) == pytest.approx(0.1)  # 0.01 rad/s for 10 s
    assert vel[:2] == pytest.approx([math.cos(0.1), math.sin(0.1)])


def test_presets_default_and_bad_names() -> None:
    assert DEFAULT_PRESET == "go1" and Scenario("s").twin == "go1"
    legacy = controller_config("legacy")
    assert (
        legacy.force_planner == "srb"
        and legacy.hold_xy_position
        and legacy == ControllerConfig(force_planner="srb", hold_xy_position=True)
    )  # the old defaults, unchanged
    go1 = controller_config("go1")
    assert go1.force_planner == "mpc" and not go1.hold_xy_position and go1.armature == (0.01, 0.01, 0.02)
    with pytest.raises(ConfigError, match="unknown twin preset 'nope'; known: legacy, go1"):
        Scenario("s", twin="nope")
    with pytest.raises(ConfigError, match="force_planner must be 'srb' or 'mpc', got 'lqr'"):
        ControllerConfig(force_planner="lqr")
    with pytest.raises(ConfigError, match="armature must be 3 numbers"):
        ControllerConfig(armature=(0.1, -1.0, 0.0))


def test_scenario_toml_selects_the_twin(tmp_path: Path) -> None:
    path = tmp_path / "s.toml"
    path.write_text('[scenario.old]\npayload = "5lb"\ntwin = "legacy"\n')
    assert load_scenarios(path)["old"].twin == "legacy"
    path.write_text('[scenario.bad]\ntwin = "go2"\n')
    with pytest.raises(ConfigError, match="unknown twin preset 'go2'"):
        load_scenarios(path)


def test_controller_model_knows_the_armature_the_shared_model_does_not() -> None:
    ctl = WBICController(config=controller_config("go1"))
    arm = ctl.model.armature[ctl.robot.v_index]
    assert np.allclose(arm, np.tile([0.01, 0.01, 0.02], 4))
    assert np.allclose(WBICController().model.armature, 0.0)


def test_go1_run_uses_estimate_armature_and_reports_both_metrics() -> None:
    log = simulate(Scenario("go1", payload="mount", profile="forward"), duration=2.5)
    assert not log.fell
    meta = log.metadata["scenario"]
    assert isinstance(meta, dict) and meta["twin"] == "go1"
    err = np.linalg.norm(log.est_linvel - log.gt_linvel, axis=1)[log.t > 0.5]
    assert 0.01 < float(np.sqrt(np.mean(err**2))) < 0.2  # the controller ran on an estimate, not the truth
    truth, est = log.paper_rmse(reference="truth"), log.paper_rmse(reference="estimate")
    assert truth.linear != est.linear and np.isfinite([truth.linear, truth.angular, est.linear]).all()
    assert truth.linear >= log.tracking_rmse().linear * 0.5


def test_paper_metric_is_the_norm_over_three_axes_in_the_world_frame() -> None:
    n = 1000
    log = TwinLog.allocate(Scenario("m"), n)
    log.t = np.arange(n) * 0.002 + 1.0
    yaw = math.pi / 2  # facing +y: a forward command is a +y world velocity
    log.gt_quat[:] = [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]
    log.b_ex[:, 0] = 0.5
    log.gt_linvel[:] = [0.1, 0.5, 0.2]  # errors 0.1 (x) and 0.2 (z) in the world frame
    log.gt_angvel[:, 0] = 0.3  # roll rate error
    log.b_ex[:, 5] = 0.4
    log.gt_angvel[:, 2] = 0.0  # yaw rate error 0.4
    r = log.paper_rmse()
    assert r.linear == pytest.approx(math.hypot(0.1, 0.2)) and r.angular == pytest.approx(0.5)
    lin, ang = log.paper_axis_rmse()
    assert lin == pytest.approx([0.1, 0.0, 0.2], abs=1e-12) and ang == pytest.approx([0.3, 0.0, 0.4], abs=1e-12)
    with pytest.raises(ConfigError, match="reference='odom'"):
        log.paper_rmse(reference="odom")


def test_trot_schedule_lines_up_with_mpc_steps() -> None:
    # the go1 preset re-solves at each 30 ms step of the gait clock: a 0.36 s trot is 12 steps, a stance 6
    cfg = controller_config("go1")
    gait = TrotScheduler(cfg.gait_period, cfg.duty)
    assert (gait.period / cfg.mpc_dt) == pytest.approx(12) and (gait.stance_time / cfg.mpc_dt) == pytest.approx(6)


def test_mpc_carries_a_known_disturbance_wrench() -> None:
    mpc = ConvexMPC(MASS, INERTIA)
    prob = _standing_problem()
    push = MPCProblem(prob.x0, prob.x_ref, prob.stance, prob.r_feet, wrench=np.array([0.0, 0.0, -30.0, 0, 0, 0]))
    f = mpc.solve(push)
    assert f[0, :, 2].sum() == pytest.approx(MASS * 9.81 + 30.0, rel=0.01)  # holds the extra load at once


class _ConstantMpcFeed:
    """A compensator whose ŷ (constant) is to reach the MPC as a wrench on stance legs."""

    name = "const-mpc"
    feed = "mpc"

    def __init__(self, yhat: np.ndarray) -> None:
        self.yhat = yhat

    def reset(self) -> None:
        """Nothing to forget."""

    def update(self, obs: object, a_ex: np.ndarray, y_prev: np.ndarray | None) -> np.ndarray:
        """Return the constant."""
        return self.yhat


def test_mpc_feed_sends_stance_legs_prediction_to_the_planner_not_the_motors() -> None:
    yhat = np.tile([0.0, 0.5, 1.0], 4)
    log = simulate(
        Scenario("feed", payload="mount", profile="forward"), duration=1.2, compensator=_ConstantMpcFeed(yhat)
    )
    assert not log.fell
    stance = np.repeat(log.contact_plan, 3, axis=1)
    sent = log.a_ex - log.tau_cmd  # what the motors got on top of the controller
    assert np.allclose(sent[stance], 0.0) and np.allclose(sent[~stance], np.broadcast_to(yhat, sent.shape)[~stance])
    assert (~stance).any()  # the trot started: swing legs still got the torque


def test_a_feed_without_swing_torque_sends_the_motors_nothing() -> None:
    yhat = np.tile([0.0, 0.5, 1.0], 4)
    comp = _ConstantMpcFeed(yhat)
    comp.feed_swing_torque = False  # type: ignore[attr-defined]
    log = simulate(Scenario("feed", payload="mount", profile="forward"), duration=1.2, compensator=comp)
    assert not log.fell
    stance = np.repeat(log.contact_plan, 3, axis=1)
    assert (~stance).any() and np.allclose(log.a_ex, log.tau_cmd)  # swing legs too: the wrench is all that is sent


def test_rina_kalman_sends_no_swing_torque_and_the_recorder_says_so() -> None:
    from rina_logs.replay.closed_loop import RecordingCompensator
    from rina_logs.replay.twin.compensator import WrenchFeed

    assert WrenchFeed.feed_swing_torque is True  # rina, mlp, physics: swing legs get their ŷ
    assert RecordingCompensator(_ConstantMpcFeed(np.zeros(12))).feed_swing_torque is True
    quiet = _ConstantMpcFeed(np.zeros(12))
    quiet.feed_swing_torque = False  # type: ignore[attr-defined]
    assert RecordingCompensator(quiet).feed_swing_torque is False


def test_stance_wrench_inverts_the_leg_jacobians() -> None:
    import pinocchio as pin

    from rina_logs.replay.twin.controller import LWA, ControllerObs

    ctl = WBICController(config=controller_config("go1"))
    obs = ControllerObs(
        0.0,
        np.array([0.0, 0.0, 0.3]),
        np.array([1.0, 0, 0, 0]),
        np.zeros(3),
        np.zeros(3),
        np.tile([0.0, 0.8, -1.6], 4),
        np.zeros(12),
    )
    ctl.reset(obs)
    df = np.array([[1.0, 0.0, 5.0], [0.0, -2.0, 5.0], [0.0, 0.0, 7.0], [3.0, 0.0, 0.0]])
    yhat = np.zeros(12)
    for leg, fid in enumerate(ctl._foot_ids):
        cols = 6 + ctl._joint_cols[3 * leg : 3 * leg + 3]
        yhat[3 * leg : 3 * leg + 3] = pin.getFrameJacobian(ctl.model, ctl.data, fid, LWA)[:3, cols].T @ df[leg]
    stance = np.array([True, False, False, True])
    w = ctl.stance_wrench(yhat, stance)
    assert w[:3] == pytest.approx(-(df[0] + df[3]), abs=1e-9)
    com = ctl.data.com[0]
    moment = -sum(np.cross(ctl.data.oMf[ctl._foot_ids[i]].translation - com, df[i]) for i in (0, 3))
    assert w[3:] == pytest.approx(moment, abs=1e-9)


def test_compare_tables_average_the_paper_metric_against_truth_and_estimate() -> None:
    from rina_logs.replay.compare import TrialResult
    from rina_logs.replay.tables import table_data, table_markdown

    def trial(label: str, seed: int, lin: float) -> TrialResult:
        return TrialResult(
            "7.5lb-FL",
            "concrete",
            label.lower(),
            label,
            seed,
            0.1,
            0.2,
            [0.1, 0.0, 0.0],
            [0.0, 0.0, 0.2],
            False,
            None,
            10.0,
            1.0,
            extra={
                "paper_linear": lin,
                "paper_angular": 0.4,
                "paper_linear_est": lin + 0.01,
                "paper_angular_est": 0.41,
            },
        )

    results = [trial("WBIC", 0, 0.10), trial("WBIC", 1, 0.12), trial("RINA", 0, 0.088), trial("RINA", 1, 0.088)]
    data = table_data(results, ["7.5lb-FL"], ["WBIC", "RINA"])
    ood = data["averages"]["ood"]  # type: ignore[index,call-overload]
    assert ood["WBIC"]["paper_linear"] == pytest.approx(0.11)
    assert ood["RINA"]["paper_linear_improvement_pct"] == pytest.approx(20.0)
    assert ood["RINA"]["paper_linear_est"] == pytest.approx(0.098)
    md = table_markdown(results, ["7.5lb-FL"], ["WBIC", "RINA"])
    assert "The paper's definition" in md and "20.00%" in md and "robot's own estimate" in md


def test_mpc_fed_compensation_stays_with_what_the_stance_feet_can_do() -> None:
    """The wrench feed: ŷ on stance legs becomes a trunk wrench for the MPC and the WBIC, within the contacts."""
    import pinocchio as pin

    from rina_logs.replay.twin.controller import LWA, ControllerObs

    def standing_controller() -> WBICController:
        ctl = WBICController(config=controller_config("go1"))
        obs = ControllerObs(0.0, np.array([0.0, 0.0, 0.3]), np.array([1.0, 0, 0, 0]), np.zeros(3), np.zeros(3),
                            np.tile([0.0, 0.8, -1.6], 4), np.zeros(12))  # fmt: skip
        ctl.reset(obs)
        return ctl

    obs = ControllerObs(0.002, np.array([0.0, 0.0, 0.3]), np.array([1.0, 0, 0, 0]), np.zeros(3), np.zeros(3),
                        np.tile([0.0, 0.8, -1.6], 4), np.zeros(12))  # fmt: skip
    plain = standing_controller().step(obs, np.zeros(6))
    ctl = standing_controller()
    # a residual that is 15 N more load on each front foot (what a front payload does), as joint torques
    df = np.array([0.0, 0.0, 15.0])
    yhat = np.zeros(12)
    for leg in (0, 1):
        cols = 6 + ctl._joint_cols[3 * leg : 3 * leg + 3]
        jac = pin.getFrameJacobian(ctl.model, ctl.data, ctl._foot_ids[leg], LWA)[:3, cols]
        yhat[3 * leg : 3 * leg + 3] = jac.T @ df
    stance = np.ones(4, dtype=bool)  # the settle: four feet down
    ctl.disturbance = ctl.stance_wrench(yhat, stance)
    assert ctl.disturbance[2] == pytest.approx(-30.0, abs=1e-6)  # the feet carry 30 N the model does not know
    fed = ctl.step(obs, np.zeros(6))
    f_plain, f_fed = plain.foot_forces, fed.foot_forces
    # the extra load is planned as more normal force, mostly on the front feet that carry it
    assert f_fed[:, 2].sum() - f_plain[:, 2].sum() == pytest.approx(30.0, rel=0.15)
    assert (f_fed[:2, 2] - f_plain[:2, 2]).sum() > (f_fed[2:, 2] - f_plain[2:, 2]).sum()
    mu = controller_config("go1").mu
    assert np.all(np.abs(f_fed[:, :2]) <= mu * f_fed[:, 2:3] + 1e-6)  # inside the friction pyramid
    assert np.all(f_fed[:, 2] >= 0.0)  # feet only push


def test_the_whole_body_step_holds_the_trunk_wrench_as_pinocchio_applies_it() -> None:
    """h of the WBIC's unactuated rows with a known trunk wrench = rnea with that wrench as an external force."""
    import pinocchio as pin

    from rina_logs.replay.twin.controller import ControllerObs
    from rina_logs.spatial import quat_to_matrix

    ctl = WBICController(config=controller_config("go1"))
    quat = np.array([0.98, 0.05, -0.1, 0.15]) / np.linalg.norm([0.98, 0.05, -0.1, 0.15])
    obs = ControllerObs(0.0, np.array([0.3, -0.2, 0.31]), quat, np.array([0.2, 0.1, 0.0]), np.array([0.1, -0.2, 0.3]),
                        np.tile([0.1, 0.8, -1.6], 4), np.linspace(-1, 1, 12))  # fmt: skip
    ctl.reset(obs)
    rot = quat_to_matrix(quat)
    wrench = np.array([3.0, -2.0, -33.0, 1.5, -4.0, 0.7])  # world force, moment about the CoM
    got = ctl._disturbed_nle(rot, wrench)
    com = np.asarray(ctl.data.com[0])
    at_origin = pin.Force(wrench[:3], wrench[3:] + np.cross(com, wrench[:3]))  # the same wrench about the world origin
    fext = [pin.Force.Zero() for _ in range(ctl.model.njoints)]
    fext[1] = ctl.data.oMi[1].actInv(at_origin)  # in the trunk joint's frame
    want = pin.rnea(ctl.model, ctl.model.createData(), ctl._q, ctl._v, np.zeros(ctl.model.nv), fext)
    np.testing.assert_allclose(got, want, atol=1e-9)
    assert not np.allclose(got, ctl.data.nle)


def test_calibrated_preset_changes_the_base_relaxation_and_the_feet_on_concrete_only() -> None:
    from rina_logs.replay.twin.plant import build_plant
    from rina_logs.replay.twin.presets import TwinPreset
    from rina_logs.replay.twin.terrain import get_terrain

    cal, go1 = get_preset("go1-calibrated"), get_preset("go1")
    assert controller_config("go1-calibrated").wbic_w_base == (0.001,) * 6
    assert controller_config("go1").wbic_w_base == (0.1,) * 6
    assert {k: v for k, v in cal.controller.items() if k != "wbic_w_base"} == go1.controller
    assert cal.ground_contact("concrete") == (0.02, 0.35) and cal.ground_contact("grass") is None
    assert cal.as_dict()["ground_solref"] == {"concrete": [0.02, 0.35]} and go1.as_dict()["ground_solref"] == {}
    for terrain, want in (("concrete", (0.02, 0.35)), ("grass", get_terrain("grass").solref)):
        plant = build_plant(Scenario("x", payload="0lb", terrain=terrain, twin="go1-calibrated"))
        assert tuple(plant.model.geom_solref[plant.index.floor_geom]) == pytest.approx(want)
    plain = build_plant(Scenario("x", payload="0lb", terrain="concrete"))
    assert tuple(plain.model.geom_solref[plain.index.floor_geom]) == pytest.approx(get_terrain("concrete").solref)
    with pytest.raises(ConfigError, match=r"ground_solref for 'concrete' must be two positive numbers"):
        TwinPreset("bad", "", ground_solref=(("concrete", (0.02, 0.0)),))
