"""Compiled kernel of the controller's task list: stance-foot contact rows, swing-foot references and task stacking.

The same arithmetic as ``WBICController._tasks`` with :func:`~rina_logs.replay.twin.footstep.raibert_footstep` and
:func:`~rina_logs.replay.twin.swing.swing_reference`, scalar by scalar in the same order, so each step's task list
equals the reference one except in the dot products J v (summed in another order than numpy's; the difference is
rounding, checked in tests/twin/test_fast_controller.py). One call per control step replaces some fifty small
numpy calls, which at 500 Hz cost more than the arithmetic.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from rina_logs.jit import kernel

Mat = npt.NDArray[np.float64]
GRAVITY = 9.81  # footstep.GRAVITY


@kernel
def _smoothstep(s: float) -> tuple[float, float, float]:
    """Return the cubic Bezier blend 3s²-2s³ and its first two derivatives (swing._smoothstep)."""
    return s * s * (3.0 - 2.0 * s), 6.0 * s * (1.0 - s), 6.0 - 12.0 * s


@kernel
def leg_tasks_kernel(
    jacs: Mat,
    drifts: Mat,
    feet: Mat,
    v: Mat,
    stance: npt.NDArray[np.bool_],
    prev_stance: npt.NDArray[np.bool_],
    liftoff: Mat,
    progress: Mat,
    remaining: Mat,
    hips: Mat,
    base_pos: Mat,
    yaw: float,
    v_world_xy: Mat,
    v_cmd_world: Mat,
    w_world_z: float,
    wz_cmd: float,
    stance_time: float,
    swing_time: float,
    params: Mat,
    ori_jac: Mat,
    ori_acc: Mat,
    pos_jac: Mat,
    pos_drift: Mat,
    pos_acc: Mat,
) -> tuple[Mat, Mat, Mat, npt.NDArray[np.int64], Mat, Mat]:
    """Return (task_jac, task_drift, task_acc, task_rows, jc, jc_drift) for the prioritised accelerations.

    ``jacs`` (4, 3, nv) and ``drifts`` (4, 3): the feet's linear LOCAL_WORLD_ALIGNED Jacobians and J̇v. The tasks
    are orientation (``ori_*``, zero drift), base position (``pos_*``), then all swing feet as one task; ``liftoff``
    is updated for the legs that lift off now. ``params`` = (k_v, body_height, max_reach, ground, step_height,
    swing_xy_end, kp_swing, kd_swing).
    """
    k_v, height, max_reach, ground = params[0], params[1], params[2], params[3]
    step_height, xy_end, kp_sw, kd_sw = params[4], params[5], params[6], params[7]
    nv = v.shape[0]
    n_st = 0
    for i in range(4):
        if stance[i]:
            n_st += 1
    n_sw = 4 - n_st
    jc = np.empty((3 * n_st, nv))
    jc_drift = np.empty(3 * n_st)
    n_rows = 6 + 3 * n_sw
    task_jac = np.empty((n_rows, nv))
    task_drift = np.empty(n_rows)
    task_acc = np.empty(n_rows)
    for r in range(3):
        for c in range(nv):
            task_jac[r, c] = ori_jac[r, c]
            task_jac[3 + r, c] = pos_jac[r, c]
        task_drift[r] = 0.0
        task_acc[r] = ori_acc[r]
        task_drift[3 + r] = pos_drift[r]
        task_acc[3 + r] = pos_acc[r]
    rows = np.empty(3 if n_sw else 2, dtype=np.int64)
    rows[0], rows[1] = 3, 3
    if n_sw:
        rows[2] = 3 * n_sw
    i_st, i_sw = 0, 6
    c_yaw, s_yaw = math.cos(yaw), math.sin(yaw)
    k_turn = 0.5 * math.sqrt(height / GRAVITY) * wz_cmd
    vx, vy = v_world_xy[0], v_world_xy[1]
    cx, cy = v_cmd_world[0], v_cmd_world[1]
    for i in range(4):
        if stance[i]:
            for r in range(3):
                for c in range(nv):
                    jc[i_st + r, c] = jacs[i, r, c]
                jc_drift[i_st + r] = drifts[i, r]
            i_st += 3
            continue
        if prev_stance[i]:
            for r in range(3):
                liftoff[i, r] = feet[i, r]
        # raibert_footstep
        t_rem = remaining[i]
        hx, hy = hips[i, 0], hips[i, 1]
        yaw_td = yaw + wz_cmd * t_rem
        c_td, s_td = math.cos(yaw_td), math.sin(yaw_td)
        hip_x = base_pos[0] + cx * t_rem + c_td * hx - s_td * hy
        hip_y = base_pos[1] + cy * t_rem + s_td * hx + c_td * hy
        rx, ry = c_yaw * hx - s_yaw * hy, s_yaw * hx + c_yaw * hy
        off_x = 0.5 * stance_time * (vx - w_world_z * ry) + k_v * (vx - cx) + k_turn * vy
        off_y = 0.5 * stance_time * (vy + w_world_z * rx) + k_v * (vy - cy) - k_turn * vx
        norm = math.hypot(off_x, off_y)
        if norm > max_reach:
            off_x, off_y = off_x * max_reach / norm, off_y * max_reach / norm
        target = (hip_x + off_x, hip_y + off_y, ground)
        # swing_reference
        sp = min(max(progress[i], 0.0), 1.0)
        t_xy = xy_end * swing_time
        b, db, ddb = _smoothstep(min(sp / xy_end, 1.0))
        p_ref = np.empty(3)
        v_ref = np.empty(3)
        a_ref = np.empty(3)
        for r in range(2):
            d = target[r] - liftoff[i, r]
            p_ref[r] = liftoff[i, r] + d * b
            v_ref[r] = d * (db / t_xy)
            a_ref[r] = d * (ddb / t_xy**2)
        z_lift = liftoff[i, 2]
        apex = max(z_lift, target[2]) + step_height
        if sp < 0.5:
            bz, dbz, ddbz = _smoothstep(2.0 * sp)
            z0, z1 = z_lift, apex
        else:
            bz, dbz, ddbz = _smoothstep(2.0 * sp - 1.0)
            z0, z1 = apex, target[2]
        p_ref[2] = z0 + (z1 - z0) * bz
        v_ref[2] = (z1 - z0) * dbz * 2.0 / swing_time
        a_ref[2] = (z1 - z0) * ddbz * 4.0 / swing_time**2
        for r in range(3):
            jv = 0.0
            for c in range(nv):
                task_jac[i_sw + r, c] = jacs[i, r, c]
                jv += jacs[i, r, c] * v[c]
            task_drift[i_sw + r] = drifts[i, r]
            task_acc[i_sw + r] = a_ref[r] + kp_sw * (p_ref[r] - feet[i, r]) + kd_sw * (v_ref[r] - jv)
        i_sw += 3
    return task_jac, task_drift, task_acc, rows, jc, jc_drift


@kernel
def mpc_condense_kernel(
    a: Mat,
    aff: Mat,
    i_world_inv: Mat,
    x0: Mat,
    stance: npt.NDArray[np.bool_],
    r_feet: Mat,
    dt: float,
    mass: float,
    offsets: npt.NDArray[np.int64],
) -> tuple[Mat, Mat]:
    """Return the condensed MPC's (Γ, free): the states x_1..x_N = Γ u + free, stacked (12N, n_var) and (N, 12).

    The loops of ``ConvexMPC.solve`` (powers of A, each step's force-input matrix B_j over its stance legs, the
    blocks Γ_kj = A^(k-j) B_j for j <= k), compiled; the products are summed in another order than numpy's.
    """
    nx = a.shape[0]
    n_steps = stance.shape[0]
    n_var = offsets[n_steps]
    powers = np.empty((n_steps + 1, nx, nx))
    powers[0] = np.eye(nx)
    for k in range(n_steps):
        for r in range(nx):
            for c in range(nx):
                s = 0.0
                for p in range(nx):
                    s += a[r, p] * powers[k, p, c]
                powers[k + 1, r, c] = s
    b_all = np.zeros((nx, n_var))  # B_j in the columns offsets[j]:offsets[j+1]
    for j in range(n_steps):
        col = offsets[j]
        for leg in range(4):
            if not stance[j, leg]:
                continue
            rx, ry, rz = r_feet[j, leg, 0], r_feet[j, leg, 1], r_feet[j, leg, 2]
            sk = ((0.0, -rz, ry), (rz, 0.0, -rx), (-ry, rx, 0.0))
            for r in range(3):
                for c in range(3):
                    s = 0.0
                    for p in range(3):
                        s += i_world_inv[r, p] * sk[p][c]
                    b_all[6 + r, col + c] = s * dt
                b_all[9 + r, col + r] = dt / mass
            col += 3
    gamma = np.zeros((nx * n_steps, n_var))
    free = np.empty((n_steps, nx))
    x = x0.copy()
    for k in range(n_steps):
        xn = np.empty(nx)
        for r in range(nx):
            s = 0.0
            for p in range(nx):
                s += a[r, p] * x[p]
            xn[r] = s + aff[r]
        x = xn
        free[k] = x
        for j in range(k + 1):
            for r in range(nx):
                for c in range(offsets[j], offsets[j + 1]):
                    s = 0.0
                    for p in range(nx):
                        s += powers[k - j, r, p] * b_all[p, c]
                    gamma[nx * k + r, c] = s
    return gamma, free


@kernel
def mpc_schedule_kernel(
    com: Mat,
    v_ref: Mat,
    feet: Mat,
    stance_now: npt.NDArray[np.bool_],
    hips: Mat,
    yaw: float,
    ground: float,
    t_mid: Mat,
    t_gait: float,
    period: float,
    duty: float,
    offsets: Mat,
    stance_time: float,
) -> tuple[npt.NDArray[np.bool_], Mat]:
    """Return the MPC horizon's stance schedule (N, 4) and feet relative to the CoM (N, 4, 3) (``mpc_problem``).

    The trot schedule of ``TrotScheduler.state`` at each step's mid time ``t_mid`` (all legs in stance before the
    gait starts); a foot in stance now and then keeps its place, any other goes under its hip half a stance ahead.
    """
    n_steps = t_mid.shape[0]
    n_legs = offsets.shape[0]
    stance = np.empty((n_steps, n_legs), dtype=np.bool_)
    r_feet = np.empty((n_steps, n_legs, 3))
    c, s = math.cos(yaw), math.sin(yaw)
    half = 0.5 * stance_time
    for j in range(n_steps):
        t = t_mid[j]
        for leg in range(n_legs):
            stance[j, leg] = True if t < 0.0 else (t / period + offsets[leg]) % 1.0 < duty
        dt_j = t - t_gait
        com_j = np.empty(3)
        for r in range(3):
            com_j[r] = com[r] + v_ref[r] * dt_j
        for leg in range(n_legs):
            if stance_now[leg] and stance[j, leg]:
                for r in range(3):
                    r_feet[j, leg, r] = feet[leg, r] - com_j[r]
            else:
                hx, hy = hips[leg, 0], hips[leg, 1]
                r_feet[j, leg, 0] = com_j[0] + (c * hx - s * hy) + v_ref[0] * half - com_j[0]
                r_feet[j, leg, 1] = com_j[1] + (s * hx + c * hy) + v_ref[1] * half - com_j[1]
                r_feet[j, leg, 2] = ground - com_j[2]
    return stance, r_feet
