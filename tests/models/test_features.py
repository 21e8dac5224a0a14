"""Feature specs: dimensions, frames, the a_ex(t-1) shift, source fallbacks and errors."""

from __future__ import annotations

import numpy as np
import pytest

from rina_logs.datasets import build_features
from rina_logs.errors import ConfigError, MissingField
from rina_logs.features import FEATURES, feature_sources, feature_spec, paper_features_one, quat_to_matrix
from rina_logs.run import JOINT_NAMES, Run, RunMeta, columns, make_run


def _run(n: int = 5, quat: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0), drop: str = "") -> Run:
    rng = np.random.default_rng(0)
    values: dict[str, np.ndarray] = {}
    groups = {"q": 12, "dq": 12, "tau_cmd": 12, "est_linvel": 3, "est_angvel": 3, "imu_gyro": 3}
    for prefix, k in groups.items():
        arr = rng.normal(size=(n, k))
        values.update({c: arr[:, i] for i, c in enumerate(columns(prefix))})
    values.update({c: np.full(n, v) for c, v in zip(columns("est_quat"), quat, strict=True)})
    values = {k: v for k, v in values.items() if not k.startswith(drop + "_")} if drop else values
    return make_run(np.arange(n, dtype=np.int64) * 2_000_000, values, RunMeta())


def test_dimensions_and_names() -> None:
    run = _run()
    assert build_features(run, "paper").shape == (5, 45)
    assert build_features(run, "qdq_tau").shape == (5, 36)
    assert FEATURES["paper"].names(JOINT_NAMES)[:3] == ["linvel_b_x", "linvel_b_y", "linvel_b_z"]
    assert feature_spec("paper").dim(JOINT_NAMES) == 45


def test_previous_command_shift_repeats_first_row() -> None:
    run = _run()
    x = build_features(run, "paper")
    tau = run.array("tau_cmd")
    np.testing.assert_array_equal(x[1:, 33:], tau[:-1])
    np.testing.assert_array_equal(x[0, 33:], tau[0])
    np.testing.assert_array_equal(build_features(run, "qdq_tau")[:, 24:], tau)  # public code: tau_cmd(t)


def test_gravity_and_velocity_are_in_the_base_frame() -> None:
    level = build_features(_run(), "paper")
    np.testing.assert_allclose(level[:, 3:6], np.tile([0.0, 0.0, -1.0], (5, 1)), atol=1e-12)
    # yawed 90° left: world x is body -y; gravity unchanged
    c = np.sqrt(0.5)
    run = _run(quat=(c, 0.0, 0.0, c))
    x = build_features(run, "paper")
    v_world = run.array("est_linvel")
    np.testing.assert_allclose(x[:, 0], v_world[:, 1], atol=1e-12)
    np.testing.assert_allclose(x[:, 1], -v_world[:, 0], atol=1e-12)
    np.testing.assert_allclose(x[:, 3:6], np.tile([0.0, 0.0, -1.0], (5, 1)), atol=1e-12)
    # pitched nose-down by 0.3 rad (about +y): gravity gains a +x component sin(0.3)
    pitched = build_features(_run(quat=(np.cos(0.15), 0.0, np.sin(0.15), 0.0)), "paper")
    np.testing.assert_allclose(pitched[0, 3:6], [np.sin(0.3), 0.0, -np.cos(0.3)], atol=1e-12)


def test_quat_to_matrix_is_a_rotation() -> None:
    q = np.random.default_rng(1).normal(size=(20, 4))
    r = quat_to_matrix(q)
    np.testing.assert_allclose(r @ np.transpose(r, (0, 2, 1)), np.broadcast_to(np.eye(3), (20, 3, 3)), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(r), 1.0, atol=1e-12)


def test_angular_velocity_falls_back_to_the_gyro() -> None:
    run = _run(drop="est_angvel")
    assert feature_sources(run, "paper")[2] == "imu_gyro"
    np.testing.assert_array_equal(build_features(run, "paper")[:, 6:9], run.array("imu_gyro"))


def test_one_sample_builder_matches_batch() -> None:
    run = _run()
    x = build_features(run, "paper")
    tau = run.array("tau_cmd")
    one = paper_features_one(x[2, :3], x[2, 3:6], x[2, 6:9], run.array("q")[2], run.array("dq")[2], tau[1])
    np.testing.assert_array_equal(one, x[2])


def test_errors_name_what_is_missing() -> None:
    with pytest.raises(ConfigError, match=r"unknown feature set 'nope'; known: paper, qdq_tau"):
        build_features(_run(), "nope")
    with pytest.raises(MissingField, match=r"base linear velocity.*est_linvel"):
        build_features(_run(drop="est_linvel"), "paper")
    run = _run()
    run.table.loc[3, "dq_FL_calf"] = np.nan
    with pytest.raises(MissingField, match=r"feature 'dq_FL_calf' is not finite at row 3"):
        build_features(run, "paper")
