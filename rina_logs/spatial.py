"""Rotations below every stage: the one quaternion -> rotation-matrix formula of the project.

Quaternions are (w, x, y, z), Hamilton convention, world-from-base (the Run's ``*_quat`` columns).
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]


def quat_to_matrix(quat_wxyz: npt.ArrayLike) -> FloatArray:
    """Return the rotation matrices world-from-base of (w, x, y, z) quaternions, normalised first.

    Shape (3, 3) for one quaternion (4,), (..., 3, 3) for (..., 4); an all-zero quaternion gives the identity.
    """
    q = np.asarray(quat_wxyz, dtype=np.float64)
    if q.shape[-1:] != (4,):
        raise ValueError(f"quaternions need a last axis of 4 (w, x, y, z), got shape {q.shape}")
    if q.ndim == 1:  # one quaternion per control step in the twin: plain floats are ~5x faster than the array path
        w, x, y, z = q.tolist()
        n = math.sqrt(w * w + x * x + y * y + z * z) or 1.0
        w, x, y, z = w / n, x / n, y / n, z / n
        return np.array([
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ])  # fmt: skip
    norm = np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = np.moveaxis(q / np.where(norm > 0, norm, 1.0), -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], axis=-1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], axis=-1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], axis=-1),
        ],
        axis=-2,
    )


def quat_to_rpy(quat_wxyz: npt.ArrayLike) -> tuple[float, float, float]:
    """Return (roll, pitch, yaw) in rad, Z-Y-X Tait-Bryan angles, of one unit quaternion (w, x, y, z).

    Plain floats: the twin's loop calls this once per control step. Pitch is clipped to ±π/2 (asin's domain), so a
    quaternion a rounding error off unit length cannot give NaN.
    """
    w, x, y, z = np.asarray(quat_wxyz, dtype=np.float64).tolist()
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


def quat_rotate(q_wxyz: npt.ArrayLike, v: npt.ArrayLike) -> FloatArray:
    """Return ``v`` rotated by the unit quaternions ``q`` (w, x, y, z), row by row (body -> world)."""
    q = np.asarray(q_wxyz, dtype=np.float64)
    vec = np.asarray(v, dtype=np.float64)
    w = q[..., :1]
    u = q[..., 1:]
    t = 2.0 * np.cross(u, vec)
    return np.asarray(vec + w * t + np.cross(u, t), dtype=np.float64)
