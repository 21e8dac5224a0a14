"""The one quaternion -> rotation formula (rina_logs.spatial) and that no module writes its own."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from rina_logs.spatial import quat_to_matrix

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
            if py.name != "spatial.py" and "2 * (x * y - w * z)" in py.read_text():
                offenders.append(str(py.relative_to(ROOT)))
    assert offenders == []
