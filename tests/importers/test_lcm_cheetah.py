"""Cheetah-software LCM logs (encoded by lcm-gen's own code): a_ex with joint PD and with cartesian PD, estimator."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
import pytest

from rina_logs.importers.pipeline import import_log
from rina_logs.importers.presets import get_preset
from rina_logs.robots.model import load_robot
from rina_logs.run import JOINT_NAMES, LEGS

from .lcm_helpers import BUNDLED, lcm_gen_classes, write_events

T0_US = 1_700_000_000_000_000
N = 120  # control ticks at 500 Hz


def _f32(rng: np.random.Generator, lo: float, hi: float, shape: tuple[int, ...]) -> np.ndarray:
    """Return values that survive float32 exactly (what the log holds), as float64."""
    return rng.uniform(lo, hi, shape).astype(np.float32).astype(np.float64)


def _cheetah_log(tmp_path: Path, *, joint_pd: bool, cartesian: bool) -> tuple[Path, dict[str, np.ndarray]]:
    """Write a log in Cheetah-software's order (command, then the same tick's leg data, IMU, estimate)."""
    gen = lcm_gen_classes(
        tmp_path,
        *(
            BUNDLED / f"{n}.lcm"
            for n in ("leg_control_data_lcmt", "leg_control_command_lcmt", "microstrain_lcmt", "state_estimator_lcmt")
        ),
    )
    rng = np.random.default_rng(7)
    v: dict[str, np.ndarray] = {
        "q": _f32(rng, -0.6, 0.6, (N, 12)) + np.tile([0.0, 0.8, -1.6], 4), "qd": _f32(rng, -2, 2, (N, 12)),
        "p": _f32(rng, -0.1, 0.1, (N, 12)) + np.tile([0.0, 0.0, -0.3], 4), "v": _f32(rng, -0.5, 0.5, (N, 12)),
        "tau_est": _f32(rng, -10, 10, (N, 12)), "tau_ff": _f32(rng, -5, 5, (N, 12)),
        "q_des": _f32(rng, -0.6, 0.6, (N, 12)), "qd_des": _f32(rng, -1, 1, (N, 12)),
        "kp_joint": _f32(rng, 20, 40, (N, 12)) if joint_pd else np.zeros((N, 12)),
        "kd_joint": _f32(rng, 0.5, 1.0, (N, 12)) if joint_pd else np.zeros((N, 12)),
        "f_ff": _f32(rng, -30, 30, (N, 12)) if cartesian else np.zeros((N, 12)),
        "p_des": _f32(rng, -0.1, 0.1, (N, 12)) + np.tile([0.0, 0.0, -0.3], 4),
        "v_des": _f32(rng, -0.5, 0.5, (N, 12)),
        "kp_cartesian": _f32(rng, 200, 500, (N, 12)) if cartesian else np.zeros((N, 12)),
        "kd_cartesian": _f32(rng, 5, 10, (N, 12)) if cartesian else np.zeros((N, 12)),
        "quat": np.tile([1.0, 0.0, 0.0, 0.0], (N, 1)), "omega": _f32(rng, -1, 1, (N, 3)),
        "acc": _f32(rng, -1, 1, (N, 3)) + np.array([0.0, 0.0, 9.81]), "p_est": _f32(rng, -1, 1, (N, 3)),
        "vWorld": _f32(rng, -1, 1, (N, 3)), "omegaBody": _f32(rng, -1, 1, (N, 3)),
    }  # fmt: skip
    v = {k: a.astype(np.float32).astype(np.float64) for k, a in v.items()}  # offsets added after rounding, too
    events: list[tuple[int, str, bytes]] = []
    for k in range(N):
        t = T0_US + 2000 * k
        cmd = gen["leg_control_command_lcmt"]()
        for f in (
            "tau_ff",
            "f_ff",
            "q_des",
            "qd_des",
            "p_des",
            "v_des",
            "kp_cartesian",
            "kd_cartesian",
            "kp_joint",
            "kd_joint",
        ):
            setattr(cmd, f, v[f][k].tolist())
        data = gen["leg_control_data_lcmt"]()
        for f in ("q", "qd", "p", "v", "tau_est"):
            setattr(data, f, v[f][k].tolist())
        imu = gen["microstrain_lcmt"]()
        imu.quat, imu.omega, imu.acc, imu.rpy = (
            v["quat"][k].tolist(),
            v["omega"][k].tolist(),
            v["acc"][k].tolist(),
            [0.0] * 3,
        )
        est = gen["state_estimator_lcmt"]()
        est.p, est.vWorld, est.omegaBody, est.quat = (
            v["p_est"][k].tolist(),
            v["vWorld"][k].tolist(),
            v["omegaBody"][k].tolist(),
            v["quat"][k].tolist(),
        )
        events += [
            (t, "leg_control_command", cmd.encode()),
            (t + 50, "leg_control_data", data.encode()),
            (t + 100, "microstrain", imu.encode()),
            (t + 150, "state_estimator", est.encode()),
        ]
    return write_events(tmp_path / "cheetah.lcm", events), v


def _foot_jacobians_fd(q: np.ndarray) -> list[np.ndarray]:
    """Return each leg's 3x3 foot-position Jacobian (body axes) by central differences of Pinocchio kinematics."""
    robot = load_robot()
    data = robot.new_data()

    def feet(qj: np.ndarray) -> np.ndarray:
        pin.framesForwardKinematics(robot.model, data, robot.configuration(np.zeros(3), (1, 0, 0, 0), qj))
        return np.stack([data.oMf[robot.foot_frames[leg]].translation.copy() for leg in LEGS])

    h = 1e-6
    jac = [np.zeros((3, 3)) for _ in LEGS]
    for j in range(12):
        dq = np.zeros(12)
        dq[j] = h
        d = (feet(q + dq) - feet(q - dq)) / (2 * h)
        jac[j // 3][:, j % 3] = d[j // 3]
    return jac


def _column(run: Any, group: str) -> np.ndarray:
    return np.asarray(run.table[[f"{group}_{j}" for j in JOINT_NAMES]].to_numpy(), dtype=np.float64)


def test_joint_pd_gives_tau_ff_plus_pd(tmp_path: Path) -> None:
    path, v = _cheetah_log(tmp_path, joint_pd=True, cartesian=False)
    run = import_log(path, get_preset("cheetah-lcm"))
    assert len(run.table) == N
    expected = v["tau_ff"] + v["kp_joint"] * (v["q_des"] - v["q"]) + v["kd_joint"] * (v["qd_des"] - v["qd"])
    np.testing.assert_allclose(_column(run, "tau_cmd"), expected, rtol=1e-12, atol=1e-12)
    assert float(np.abs(expected - v["tau_ff"]).max()) > 10.0  # the PD part is not small: the test can fail
    for group, key in (
        ("tau_ff", "tau_ff"),
        ("kp", "kp_joint"),
        ("kd", "kd_joint"),
        ("q_des", "q_des"),
        ("dq_des", "qd_des"),
        ("q", "q"),
        ("dq", "qd"),
        ("tau_meas", "tau_est"),
    ):
        np.testing.assert_array_equal(_column(run, group), v[key], err_msg=group)
    assert float(np.abs(_column(run, "tau_cart")).max()) == 0.0  # no cartesian command: no cartesian torque
    # the IMU and the estimate arrive 50 and 100 µs after the leg data: linearly interpolated onto its clock
    for cols, key, lag in (
        (["imu_gyro_x", "imu_gyro_y", "imu_gyro_z"], "omega", 50),
        (["imu_acc_x", "imu_acc_y", "imu_acc_z"], "acc", 50),
        (["est_linvel_x", "est_linvel_y", "est_linvel_z"], "vWorld", 100),
        (["est_pos_x", "est_pos_y", "est_pos_z"], "p_est", 100),
    ):
        w = 1.0 - lag / 2000
        expected_rows = v[key][:-1] + w * (v[key][1:] - v[key][:-1])
        np.testing.assert_allclose(run.table[cols].to_numpy()[1:], expected_rows, rtol=1e-9, atol=1e-9, err_msg=key)


def test_cartesian_pd_goes_through_the_leg_jacobian(tmp_path: Path) -> None:
    path, v = _cheetah_log(tmp_path, joint_pd=True, cartesian=True)
    run = import_log(path, get_preset("cheetah-lcm"))
    f = v["f_ff"] + v["kp_cartesian"] * (v["p_des"] - v["p"]) + v["kd_cartesian"] * (v["v_des"] - v["v"])
    f_cols = run.table[[f"f_cart_{leg}_{a}" for leg in LEGS for a in "xyz"]].to_numpy()
    np.testing.assert_allclose(f_cols, f, rtol=1e-12, atol=1e-9)  # paired with the leg data of the same tick
    tau_cart = np.zeros((N, 12))
    for k in range(N):
        for leg, jac in enumerate(_foot_jacobians_fd(v["q"][k])):
            tau_cart[k, 3 * leg : 3 * leg + 3] = jac.T @ f[k, 3 * leg : 3 * leg + 3]
    np.testing.assert_allclose(_column(run, "tau_cart"), tau_cart, rtol=1e-6, atol=1e-6)
    joint = v["tau_ff"] + v["kp_joint"] * (v["q_des"] - v["q"]) + v["kd_joint"] * (v["qd_des"] - v["qd"])
    np.testing.assert_allclose(_column(run, "tau_cmd"), joint + tau_cart, rtol=1e-6, atol=1e-6)
    assert float(np.abs(tau_cart).max()) > 5.0


@pytest.mark.parametrize("late_data", [False, True])
def test_command_pairs_with_the_nearest_leg_data(tmp_path: Path, late_data: bool) -> None:
    from rina_logs.importers.lcm_cartesian import CommandPairing

    pairing = CommandPairing({"cmd"}, "data")
    zero = [0.0] * 12
    cmd = {"f_ff": zero, "p_des": [1.0] * 12, "v_des": zero, "kp_cartesian": [1.0] * 12, "kd_cartesian": zero}
    out = list(pairing.route("data", 0, {"p": [0.0] * 12, "v": zero}))
    out += list(pairing.route("cmd", 1900 if late_data else 100, cmd))
    out += list(pairing.route("data", 2000, {"p": [0.5] * 12, "v": zero}))
    out += list(pairing.flush())
    (routed,) = [m for ch, _, m in out if ch == "cmd"]
    assert routed["f_cart"] == [0.5 if late_data else 1.0] * 12  # p_des - p of the data nearer in time
