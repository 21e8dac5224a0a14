"""The twin's accelerometer gain and offset (issue 15): recorded readings scaled per axis, written as ground truth."""

from __future__ import annotations

import numpy as np
import pytest

from rina_logs.errors import ConfigError
from rina_logs.replay.twin.effects import accelerometer_gain, parse_effect
from rina_logs.replay.twin.scenarios import get_scenario
from rina_logs.replay.twin.sim import simulate


def test_accelerometer_scale_and_bias_act_on_the_recorded_readings_only() -> None:
    effects = (parse_effect("accelerometer_scale:z=1.04,x=0.98", declared=False),
               parse_effect("accelerometer_bias:y=0.2", declared=False))  # fmt: skip
    clean = simulate(get_scenario("mount").with_overrides(twin="legacy"), duration=0.4, seed=4)
    scaled = simulate(get_scenario("mount").with_overrides(twin="legacy", effects=effects), duration=0.4, seed=4)
    # the physics is untouched; the accelerometer reads scale * f + offset, the gyro and orientation as before
    np.testing.assert_array_equal(scaled.q, clean.q)
    np.testing.assert_array_equal(scaled.imu_gyro, clean.imu_gyro)
    np.testing.assert_allclose(scaled.imu_acc, clean.imu_acc * [0.98, 1.0, 1.04] + [0.0, 0.2, 0.0], atol=1e-12)
    # standing, the z axis reads 4 % more than gravity
    assert abs(float(np.mean(scaled.imu_acc[100:, 2])) / float(np.mean(clean.imu_acc[100:, 2])) - 1.04) < 1e-9
    truth = {e["name"]: e["params"] for e in scaled.metadata["effects"]}  # type: ignore[union-attr, index, call-overload]
    assert truth["accelerometer_scale"] == {"x": 0.98, "y": 1.0, "z": 1.04, "declared": False}
    assert truth["accelerometer_bias"] == {"x": 0.0, "y": 0.2, "z": 0.0, "declared": False}
    assert accelerometer_gain([]) is None


def test_accelerometer_effects_out_of_range_are_errors() -> None:
    with pytest.raises(ConfigError, match=r"effect 'accelerometer_scale': z='1.5' outside \[0.8, 1.2\]"):
        parse_effect("accelerometer_scale:z=1.5")
    with pytest.raises(ConfigError, match="has no parameter 'w'"):
        parse_effect("accelerometer_bias:w=1")
