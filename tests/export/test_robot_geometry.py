"""Batched forward kinematics and model geometry against Pinocchio and MuJoCo themselves."""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin
import pytest
from scipy.spatial.transform import Rotation

from rina_logs.errors import SchemaError
from rina_logs.export.robot_geometry import link_poses, model_geoms, quat_apply, quat_mul
from rina_logs.robots.model import RobotModel, load_robot
from rina_logs.run import LEGS


@pytest.fixture(scope="module")
def robot() -> RobotModel:
    """Return the bundled Go1 model."""
    return load_robot()


def _random_states(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    quat = rng.normal(size=(n, 4))
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    return rng.normal(size=(n, 3)), quat, rng.uniform(-1.5, 1.5, size=(n, 12))


def test_geoms_come_from_the_mjcf(robot: RobotModel) -> None:
    shapes, skipped = model_geoms(robot.path)
    assert skipped == 0
    kinds = {(s.body, s.kind) for s in shapes}
    assert ("trunk", "box") in kinds and ("FR_calf", "sphere") in kinds and ("RL_thigh", "capsule") in kinds
    trunk = next(s for s in shapes if s.kind == "box")
    assert trunk.size == pytest.approx((0.1881, 0.04675, 0.057))
    thigh = next(s for s in shapes if s.name == "FR_thigh_geom")  # fromto 0 0 0 -> 0 0 -0.2: centre at -0.1
    assert thigh.size[:2] == pytest.approx((0.015, 0.1)) and thigh.pos == pytest.approx((0.0, 0.0, -0.1))
    assert all(s.body != "world" for s in shapes)  # the floor plane is not part of the robot


def test_batched_fk_matches_pinocchio(robot: RobotModel) -> None:
    pos, quat, q = _random_states(200)
    links = ["trunk", "FR_calf", "RL_thigh", "FL_hip"]
    poses = link_poses(robot, pos, quat, q, links)
    data = robot.new_data()
    for i in (0, 57, 199):
        pin.framesForwardKinematics(robot.model, data, robot.configuration(pos[i], quat[i], q[i]))
        for k, name in enumerate(links):
            placement = data.oMf[robot.model.getFrameId(name)]
            np.testing.assert_allclose(poses.pos[k, i], placement.translation, atol=1e-12)
            np.testing.assert_allclose(Rotation.from_quat(poses.quat_xyzw[k, i]).as_matrix(), placement.rotation,
                                       atol=1e-12)  # fmt: skip
        for leg in LEGS:
            np.testing.assert_allclose(poses.feet[leg][i], data.oMf[robot.foot_frames[leg]].translation, atol=1e-12)


def test_geometry_placed_by_fk_matches_mujoco(robot: RobotModel) -> None:
    """Body pose from our FK times the geom's local pose equals MuJoCo's own geom_xpos / geom_xmat."""
    mj = mujoco.MjModel.from_xml_path(str(robot.path))
    d = mujoco.MjData(mj)
    pos, quat, q = _random_states(3, seed=4)
    shapes, _ = model_geoms(robot.path)
    bodies = sorted({s.body for s in shapes})
    poses = link_poses(robot, pos, quat, q, bodies)
    for i in range(3):
        d.qpos[:3], d.qpos[3:7] = pos[i], quat[i]
        for j, joint in enumerate(robot.joint_names):
            d.qpos[mj.jnt_qposadr[mj.joint(f"{joint}_joint").id]] = q[i, j]
        mujoco.mj_kinematics(mj, d)
        for s in shapes:
            k = bodies.index(s.body)
            body_q = poses.quat_xyzw[k, i][[3, 0, 1, 2]]
            centre = poses.pos[k, i] + quat_apply(body_q, np.array(s.pos))
            g = mj.geom(s.name).id
            np.testing.assert_allclose(centre, d.geom_xpos[g], atol=1e-9)
            geom_q = quat_mul(body_q, np.array(s.quat_wxyz))
            np.testing.assert_allclose(Rotation.from_quat(geom_q[[1, 2, 3, 0]]).as_matrix(),
                                       d.geom_xmat[g].reshape(3, 3), atol=1e-9)  # fmt: skip


def test_zero_quaternion_is_rejected_with_its_row(robot: RobotModel) -> None:
    pos, quat, q = _random_states(5)
    quat[3] = 0.0
    with pytest.raises(SchemaError, match=r"base orientation: quaternion at row 3 is \[0.0, 0.0, 0.0, 0.0\]"):
        link_poses(robot, pos, quat, q, ["trunk"])
