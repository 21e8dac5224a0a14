"""The twin's tilted IMU (issue 15): readings in a frame tilted against the trunk, recorded as ground truth."""

from __future__ import annotations

import numpy as np
import pytest

from rina_logs.errors import ConfigError
from rina_logs.orientation import rotation_matrices
from rina_logs.replay.twin.effects import imu_mount_rotation, parse_effect
from rina_logs.replay.twin.scenarios import get_scenario
from rina_logs.replay.twin.sim import simulate

TILT = "imu_mount_tilt:roll=2,pitch=-3"


def test_tilted_imu_reads_the_trunk_readings_in_its_own_frame() -> None:
    effect = parse_effect(TILT, declared=False)
    clean = simulate(get_scenario("mount").with_overrides(twin="legacy"), duration=0.6, seed=4)
    tilted = simulate(get_scenario("mount").with_overrides(twin="legacy", effects=(effect,)), duration=0.6, seed=4)
    mount = imu_mount_rotation([effect])
    assert mount is not None
    # R_x(2°) R_y(−3°): roll 2° about the trunk's x axis, then pitch −3° about the rolled y axis
    np.testing.assert_allclose(mount @ mount.T, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(np.rad2deg(np.arcsin(mount[0, 2])), -3.0, atol=1e-9)
    np.testing.assert_allclose(np.rad2deg(np.arctan2(-mount[1, 2], mount[2, 2])), 2.0, atol=1e-9)
    # the physics is untouched (the controller is fed the trunk's state): the same motion, the readings rotated
    np.testing.assert_array_equal(tilted.q, clean.q)
    np.testing.assert_array_equal(tilted.gt_quat, clean.gt_quat)
    np.testing.assert_allclose(tilted.imu_acc, clean.imu_acc @ mount, atol=1e-12)
    np.testing.assert_allclose(tilted.imu_gyro, clean.imu_gyro @ mount, atol=1e-12)
    # the IMU's orientation is world-from-IMU: the trunk's times the mount
    np.testing.assert_allclose(rotation_matrices(tilted.imu_quat), rotation_matrices(clean.imu_quat) @ mount,
                               atol=1e-9)  # fmt: skip
    # standing still, gravity shows the tilt: +g sin 3° along the IMU's x, +g sin 2° cos 3° along its y
    f = tilted.imu_acc[100:].mean(axis=0) / np.linalg.norm(tilted.imu_acc[100:].mean(axis=0))
    trunk_up = clean.imu_acc[100:].mean(axis=0) / np.linalg.norm(clean.imu_acc[100:].mean(axis=0))
    np.testing.assert_allclose(f, mount.T @ trunk_up, atol=1e-3)
    effects = tilted.metadata["effects"]
    assert isinstance(effects, list)
    truth = [e for e in effects if isinstance(e, dict) and e["name"] == "imu_mount_tilt"]
    assert truth == [{"name": "imu_mount_tilt", "params": {"roll": 2.0, "pitch": -3.0, "declared": False}}]
    assert imu_mount_rotation([]) is None


def test_tilt_out_of_range_is_an_error() -> None:
    with pytest.raises(ConfigError, match=r"effect 'imu_mount_tilt': pitch='40' outside \[-15.0, 15.0\]"):
        parse_effect("imu_mount_tilt:pitch=40")
    with pytest.raises(ConfigError, match="has no parameter 'yaw'"):
        parse_effect("imu_mount_tilt:yaw=1")
