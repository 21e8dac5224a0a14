"""Base orientation: quaternion hygiene, rotation matrices, and gyro integration when the IMU gives no attitude."""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from rina_logs.jit import kernel
from rina_logs.spatial import quat_to_matrix

FloatArray = npt.NDArray[np.float64]


def normalize_quaternions(quat_wxyz: FloatArray) -> FloatArray:
    """Return unit quaternions (N, 4) with signs made continuous (no flips between neighbours)."""
    q = np.asarray(quat_wxyz, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    flips = np.einsum("ij,ij->i", q[1:], q[:-1]) < 0
    sign = np.concatenate([[1.0], np.where(np.cumsum(flips) % 2 == 1, -1.0, 1.0)])
    return np.asarray(q * sign[:, None], dtype=np.float64)


def rotation_matrices(quat_wxyz: FloatArray) -> FloatArray:
    """Return rotation matrices world-from-base (N, 3, 3) from quaternions (w, x, y, z)."""
    return quat_to_matrix(quat_wxyz)


def tilt_from_gravity(specific_force: FloatArray) -> FloatArray:
    """Return the quaternion (w, x, y, z) with zero yaw whose roll and pitch put ``specific_force`` (3,) on +z."""
    f = np.asarray(specific_force, dtype=np.float64)
    f = f / np.linalg.norm(f)
    roll = math.atan2(f[1], f[2])
    pitch = math.atan2(-f[0], math.hypot(f[1], f[2]))
    cr, sr, cp, sp = math.cos(roll / 2), math.sin(roll / 2), math.cos(pitch / 2), math.sin(pitch / 2)
    return np.array([cr * cp, sr * cp, cr * sp, -sr * sp])


def integrate_gyro(gyro: FloatArray, dt: float, q0_wxyz: FloatArray) -> FloatArray:
    """Return orientations (N, 4) integrating body-frame rates ``gyro`` (N, 3) from ``q0`` (exact per-step rotation).

    A sequential recursion (each step multiplies the last), written with plain floats: about a
    microsecond per sample. Yaw drifts with gyro bias; roll and pitch are only as good as the start.
    """
    n = gyro.shape[0]
    out = np.empty((n, 4))
    rates = np.asarray(gyro, dtype=np.float64).tolist()
    w, x, y, z = (float(v) for v in q0_wxyz)
    out[0] = (w, x, y, z)
    for k in range(1, n):
        (ax, ay, az), (bx, by, bz) = rates[k - 1], rates[k]
        gx, gy, gz = 0.5 * (ax + bx) * dt, 0.5 * (ay + by) * dt, 0.5 * (az + bz) * dt
        angle = math.sqrt(gx * gx + gy * gy + gz * gz)
        if angle > 1e-12:
            s = math.sin(angle / 2) / angle
            dw, dx, dy, dz = math.cos(angle / 2), gx * s, gy * s, gz * s
        else:
            dw, dx, dy, dz = 1.0, gx / 2, gy / 2, gz / 2
        w, x, y, z = (w * dw - x * dx - y * dy - z * dz, w * dx + x * dw + y * dz - z * dy,
                      w * dy - x * dz + y * dw + z * dx, w * dz + x * dy - y * dx + z * dw)  # fmt: skip
        norm = math.sqrt(w * w + x * x + y * y + z * z)
        w, x, y, z = w / norm, x / norm, y / norm, z / norm
        out[k] = (w, x, y, z)
    return out


@kernel
def _rotate_into(rot: FloatArray, vec: FloatArray, inverse: bool, out: FloatArray) -> None:  # pragma: no cover
    """Write ``R_n v_nl`` (or ``R_nᵀ v_nl``) for rotations (N, 3, 3) and vectors (N, L, 3) into ``out``."""
    for t in range(vec.shape[0]):
        for leg in range(vec.shape[1]):
            x, y, z = vec[t, leg, 0], vec[t, leg, 1], vec[t, leg, 2]
            for i in range(3):
                if inverse:
                    out[t, leg, i] = rot[t, 0, i] * x + rot[t, 1, i] * y + rot[t, 2, i] * z
                else:
                    out[t, leg, i] = rot[t, i, 0] * x + rot[t, i, 1] * y + rot[t, i, 2] * z


def rotate(rot: FloatArray, vec: FloatArray, *, inverse: bool = False) -> FloatArray:
    """Return ``R v`` (``Rᵀ v`` with ``inverse``) per sample: rotations (N, 3, 3), vectors (N, 3) or (N, L, 3).

    (numpy's einsum and stacked matmul loop over the tiny products; this compiled loop is ~10× faster.)
    """
    v = np.ascontiguousarray(vec, dtype=np.float64)
    if v.shape[0] != rot.shape[0] or v.shape[-1] != 3 or rot.shape[1:] != (3, 3):  # the compiled loop does not check
        raise ValueError(f"rotate needs rotations (N, 3, 3) and vectors (N, ..., 3), got {rot.shape} and {v.shape}")
    v3 = v.reshape(v.shape[0], -1, 3)
    out = np.empty_like(v3)
    _rotate_into(np.ascontiguousarray(rot, dtype=np.float64), v3, inverse, out)
    return out.reshape(v.shape)


def reframe_quaternions(quat_wxyz: FloatArray, mount: FloatArray) -> FloatArray:
    """Return the orientations (N, 4, w x y z) of a frame fixed to the body by ``mount`` (3, 3, body from frame).

    World-from-frame is ``R_n · mount``: an IMU mounted with ``mount`` reads ``mountᵀ v`` for a body-frame ``v``,
    and its orientation is this. Signs are kept continuous.
    """
    from scipy.spatial.transform import Rotation

    rot = rotation_matrices(normalize_quaternions(quat_wxyz)) @ np.asarray(mount, dtype=np.float64)
    xyzw = Rotation.from_matrix(rot).as_quat()
    return normalize_quaternions(np.concatenate([xyzw[:, 3:], xyzw[:, :3]], axis=1))


def mount_rotation(roll: float, pitch: float) -> FloatArray:
    """Return ``R_x(roll) R_y(pitch)`` (3, 3): the body-from-sensor rotation of a sensor tilted by roll, then pitch
    (rad)."""
    cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    return np.asarray(rx @ ry, dtype=np.float64)
