"""The bundled Go1 MJCF: published masses, Pinocchio/MuJoCo agreement, clean 1 s of simulation."""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from rina_logs.robots.model import RobotModel, default_model_path, load_robot
from rina_logs.run import JOINT_NAMES, LEGS

# Unitree's published link masses (kg), as in mujoco_menagerie unitree_go1/go1.xml (BSD-3); see SOURCES.md.
PUBLISHED_MASS = {"trunk": 5.204, "hip": 0.68, "thigh": 1.009, "calf": 0.195862}
PUBLISHED_TOTAL = 5.204 + 4 * (0.68 + 1.009 + 0.195862)  # 12.743448 kg


@pytest.fixture(scope="module")
def robot() -> RobotModel:
    return load_robot()


@pytest.fixture(scope="module")
def mj_model() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(str(default_model_path()))


def _mj_indices(m: mujoco.MjModel) -> tuple[list[int], list[int]]:
    ids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"{j}_joint") for j in JOINT_NAMES]
    return [int(m.jnt_qposadr[i]) for i in ids], [int(m.jnt_dofadr[i]) for i in ids]


def test_total_mass_matches_published(robot: RobotModel, mj_model: mujoco.MjModel) -> None:
    assert robot.total_mass == pytest.approx(PUBLISHED_TOTAL, abs=1e-9)
    assert float(mj_model.body_mass.sum()) == pytest.approx(PUBLISHED_TOTAL, abs=1e-9)


@pytest.mark.parametrize("link", ["trunk", *[f"{leg}_{part}" for leg in LEGS for part in ("hip", "thigh", "calf")]])
def test_link_mass_matches_published(link: str, robot: RobotModel, mj_model: mujoco.MjModel) -> None:
    expected = PUBLISHED_MASS[link.split("_")[-1]]
    bid = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_BODY, link)
    assert mj_model.body_mass[bid] == pytest.approx(expected, abs=1e-9)
    # Pinocchio: the trunk is the free-flyer body; each leg link hangs on the joint of the same name.
    jname = "root" if link == "trunk" else f"{link}_joint"
    jid = robot.model.getJointId(jname)
    assert robot.model.inertias[jid].mass == pytest.approx(expected, abs=1e-9)


# COM (body frame) and principal inertia of the FR leg and the trunk, as published (see SOURCES.md)
PUBLISHED_INERTIAL = {
    "trunk": ((0.0223, 0.002, -0.0005), (0.0716565, 0.0630105, 0.0168101)),
    "FR_hip": ((-0.0049166, 0.00762615, -8.865e-05), (0.000734064, 0.000468438, 0.000398719)),
    "FR_thigh": ((-0.00304722, 0.019315, -0.0305004), (0.00478717, 0.00460903, 0.000709268)),
    "FR_calf": ((0.00429862, 0.000976676, -0.146197), (0.00149767, 0.00148468, 3.58427e-05)),
}


@pytest.mark.parametrize("body", list(PUBLISHED_INERTIAL))
def test_com_and_inertia_match_published(body: str, mj_model: mujoco.MjModel) -> None:
    bid = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_BODY, body)
    com, inertia = PUBLISHED_INERTIAL[body]
    np.testing.assert_allclose(mj_model.body_ipos[bid], com, atol=1e-9)
    np.testing.assert_allclose(np.sort(mj_model.body_inertia[bid]), np.sort(inertia), rtol=1e-6)


def test_geometry_and_motor_limits(mj_model: mujoco.MjModel) -> None:
    hip = mj_model.body_pos[mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_BODY, "FL_hip")]
    thigh = mj_model.body_pos[mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_BODY, "FL_thigh")]
    calf = mj_model.body_pos[mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_BODY, "FL_calf")]
    np.testing.assert_allclose(hip, [0.1881, 0.04675, 0.0])
    np.testing.assert_allclose(thigh, [0.0, 0.08, 0.0])
    np.testing.assert_allclose(calf, [0.0, 0.0, -0.213])
    limits = np.abs(mj_model.actuator_ctrlrange[:, 1])
    np.testing.assert_allclose(limits, [23.7, 23.7, 35.55] * 4)


def test_rnea_matches_mj_inverse_without_contact(robot: RobotModel, mj_model: mujoco.MjModel) -> None:
    """Pinocchio rnea and MuJoCo mj_inverse give the same generalised forces on random states (1e-8)."""
    m = mujoco.MjModel.from_xml_path(str(default_model_path()))
    m.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONSTRAINT  # no contacts, no joint-limit forces
    d = mujoco.MjData(m)
    qadr, vadr = _mj_indices(m)
    pdata = robot.new_data()
    rng = np.random.default_rng(7)
    for _ in range(20):
        pos = rng.normal(size=3)
        quat = rng.normal(size=4)
        quat /= np.linalg.norm(quat)
        qj, dq, ddq = rng.uniform(-1.0, 1.0, 12), rng.normal(size=12) * 3, rng.normal(size=12) * 10
        vlin_world, omega, alin_world, domega = (rng.normal(size=3) for _ in range(4))
        d.qpos[:3], d.qpos[3:7], d.qpos[qadr] = pos, quat, qj
        d.qvel[:3], d.qvel[3:6], d.qvel[vadr] = vlin_world, omega, dq
        d.qacc[:3], d.qacc[3:6], d.qacc[vadr] = alin_world, domega, ddq
        mujoco.mj_inverse(m, d)
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, quat)
        rot = rot.reshape(3, 3)
        # MuJoCo's free-joint qvel/qacc linear part is the world-frame velocity of the body origin and its plain
        # time derivative; Pinocchio's is the base-frame velocity, whose derivative is R^T a_world - omega x v_body.
        v_body = rot.T @ vlin_world
        qp = robot.configuration(pos, quat, qj)
        vp = robot.velocity(v_body, omega, dq)
        ap = np.zeros(robot.model.nv)
        ap[:3] = rot.T @ alin_world - np.cross(omega, v_body)
        ap[3:6] = domega
        ap[robot.v_index] = ddq
        tau = pin.rnea(robot.model, pdata, qp, vp, ap)
        np.testing.assert_allclose(tau[robot.v_index], d.qfrc_inverse[vadr], atol=1e-8, rtol=0)
        np.testing.assert_allclose(tau[:3], rot.T @ d.qfrc_inverse[:3], atol=1e-8, rtol=0)  # force: world -> base
        np.testing.assert_allclose(tau[3:6], d.qfrc_inverse[3:6], atol=1e-8, rtol=0)


def test_loads_and_steps_one_second_without_warnings(mj_model: mujoco.MjModel) -> None:
    """One second from the 'stand' keyframe under a joint PD: no MuJoCo warnings, the trunk stays up."""
    m = mj_model
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, "stand"))
    qadr, vadr = _mj_indices(m)
    q0 = d.qpos[qadr].copy()
    for _ in range(round(1.0 / m.opt.timestep)):
        d.ctrl[:] = 60.0 * (q0 - d.qpos[qadr]) - 2.0 * d.qvel[vadr]
        mujoco.mj_step(m, d)
    assert [int(w.number) for w in d.warning] == [0] * len(d.warning)
    assert np.all(np.isfinite(d.qpos))
    assert d.qpos[2] > 0.2
