"""Raibert-style foot placement with a velocity-feedback (capture) term and a yaw-rate correction."""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

Vec = npt.NDArray[np.float64]
GRAVITY = 9.81


def rot_z(yaw: float) -> npt.NDArray[np.float64]:
    """Return the 2x2 rotation matrix by ``yaw`` about z."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s], [s, c]])


def raibert_footstep(
    base_pos: Vec,
    yaw: float,
    hip_xy_body: Vec,
    v_world: Vec,
    v_cmd_world: Vec,
    wz: float,
    wz_cmd: float,
    t_remaining: float,
    stance_time: float,
    k_v: float,
    height: float,
    max_reach: float,
    ground_z: float,
) -> Vec:
    """Return the world touchdown point (3,) of one swing foot.

    Where the hip will be at touchdown (moving with the command), plus half a stance of the hip's velocity
    (Raibert's symmetric stance), plus ``k_v`` times the velocity error (pushes the foot out to catch the body),
    plus the centripetal term sqrt(h/g)/2 * (v x w) for turning; the offset from the hip is clipped to
    ``max_reach`` so the leg stays inside its workspace.
    """
    hx, hy = float(hip_xy_body[0]), float(hip_xy_body[1])
    vx, vy = float(v_world[0]), float(v_world[1])
    cx, cy = float(v_cmd_world[0]), float(v_cmd_world[1])
    yaw_td = yaw + wz_cmd * t_remaining
    c, s = math.cos(yaw_td), math.sin(yaw_td)
    hip_x = float(base_pos[0]) + cx * t_remaining + c * hx - s * hy
    hip_y = float(base_pos[1]) + cy * t_remaining + s * hx + c * hy
    c, s = math.cos(yaw), math.sin(yaw)
    rx, ry = c * hx - s * hy, s * hx + c * hy
    k_turn = 0.5 * math.sqrt(height / GRAVITY) * wz_cmd
    off_x = 0.5 * stance_time * (vx - wz * ry) + k_v * (vx - cx) + k_turn * vy
    off_y = 0.5 * stance_time * (vy + wz * rx) + k_v * (vy - cy) - k_turn * vx
    norm = math.hypot(off_x, off_y)
    if norm > max_reach:
        off_x, off_y = off_x * max_reach / norm, off_y * max_reach / norm
    return np.array([hip_x + off_x, hip_y + off_y, ground_z])
