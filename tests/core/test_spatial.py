"""The one quaternion -> rotation formula (rina_logs.spatial) and that no module writes its own."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from rina_logs.spatial import quat_to_matrix, quat_to_rpy

ROOT = Path(__file__).resolve().parents[2]


def test_matches_scipy_batched_and_single() -> None:
    rng = np.random.default_rng(0)
    q = rng.normal(size=(50, 4)) * rng.uniform(0.1, 3.0, size=(50, 1))  # not unit: normalised inside
    expected = Rotation.from_quat(q[:, [1, 2, 3, 0]]).as_matrix()  # scipy takes (x, y, z, w)
    np.testing.assert_allclose(quat_to_matrix(q), expected, atol=1e-12)
    np.testing.assert_allclose(quat_to_matrix(q[7]), expected[7], atol=1e-12)
    np.testing.assert_allclose(quat_to_matrix(q.reshape(5, 10, 4)), expected.reshape(5, 10, 3, 3), atol=1e-12)
    np.testing.assert_array_equal(quat_to_matrix(np.zeros(4)), np.eye(3))
    np.testing.assert_array_equal(quat_to_matrix(np.zeros((2, 4))), np.stack([np.eye(3)] * 2))
    with pytest.raises(ValueError, match=r"last axis of 4.*\(3,\)"):
        quat_to_matrix(np.zeros(3))


def test_no_other_module_reimplements_it() -> None:
    offenders = []
    for base in ("rina_logs", "importers", "replay"):
        for py in (ROOT / base).rglob("*.py"):
            # R[0, 1] of the matrix formula (a quaternion -> roll-pitch-yaw conversion does not contain it)
            text = py.read_text()
            # ... nor its own quaternion -> roll-pitch-yaw (the roll formula's denominator)
            if py.name != "spatial.py" and ("2 * (x * y - w * z)" in text or "1 - 2 * (x * x + y * y))" in text):
                offenders.append(str(py.relative_to(ROOT)))
    assert offenders == []


def test_roll_pitch_yaw_match_scipy_and_pitch_stays_finite_at_the_pole() -> None:
    rng = np.random.default_rng(1)
    q = rng.normal(size=(50, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    expected = Rotation.from_quat(q[:, [1, 2, 3, 0]]).as_euler("ZYX")[:, ::-1]  # yaw, pitch, roll -> roll, pitch, yaw
    np.testing.assert_allclose([quat_to_rpy(row) for row in q], expected, atol=1e-9)
    half = np.sqrt(0.5) * (1 + 1e-12)  # pitch +90 deg, a rounding error off unit length: asin would see > 1
    roll, pitch, yaw = quat_to_rpy([half, 0.0, half, 0.0])
    assert pitch == pytest.approx(np.pi / 2) and np.isfinite(roll) and np.isfinite(yaw)
