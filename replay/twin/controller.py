"""Nominal, payload-unaware whole-body controller Φ of the twin: trot + Raibert steps + SRB forces + WBIC.

Per control step (500 Hz): the trot scheduler says which legs are in stance; swing feet follow a Bezier
trajectory to a Raibert touchdown point; a single-rigid-body QP over friction pyramids plans the stance
reaction forces for the commanded base motion; whole-body impulse control (rina_logs.replay.twin.wbic) turns the
task hierarchy (contact, body orientation, body position, swing feet) and the planned forces into joint torques
with the full nominal dynamics M v̇ + h = Sᵀτ + J_cᵀ f. The controller only knows the nominal model: a payload
or any other effect of the plant shows up as tracking error and as a torque residual.

Both QPs use quadprog (dense Goldfarb-Idnani active set): they have at most 12 variables and ~50 inequalities,
are new every step (no structure worth caching), and quadprog solves such a problem in about 10 µs with no set-up
or sparse factorisation, where OSQP's set-up and wrapper cost more per call; at 500 Hz in Python that matters.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from rina_logs.replay.twin.controller_config import ControllerConfig, vec
from rina_logs.replay.twin.footstep import raibert_footstep
from rina_logs.replay.twin.force_qp import srb_forces
from rina_logs.replay.twin.gait import GaitState, TrotScheduler
from rina_logs.replay.twin.mpc import ConvexMPC, mass_scaled_alpha, mpc_problem
from rina_logs.replay.twin.swing import swing_reference
from rina_logs.replay.twin.task_kernels import leg_tasks_kernel
from rina_logs.replay.twin.wbic import (
    Task,
    fast_relax_and_solve,
    prioritised_accelerations,
    relax_and_solve,
)
from rina_logs.replay.twin.wbic_kernels import prioritised_accelerations_kernel
from rina_logs.robots.model import RobotModel, load_robot
from rina_logs.run import LEGS
from rina_logs.spatial import quat_to_matrix

Vec = npt.NDArray[np.float64]
GRAVITY = 9.81
LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
TIMING_PARTS = ("model", "plan", "force_qp", "wbic_tasks", "wbic_qp")
__all__ = ["ControlOutput", "ControllerConfig", "ControllerObs", "WBICController", "rotation_from_quat_wxyz"]


@dataclass
class ControllerObs:
    """What the controller sees each control step (true or noisy state)."""

    t: float
    base_pos: Vec  # (3,) world
    base_quat_wxyz: Vec  # (4,) world from base
    base_linvel_world: Vec  # (3,)
    base_angvel_body: Vec  # (3,)
    q: Vec  # (12,) Unitree order (rina_logs.run.JOINT_NAMES)
    dq: Vec  # (12,)
    foot_force: Vec | None = None  # (4,) FR FL RR RL sensed normal foot forces (N), None without foot sensors


@dataclass
class ControlOutput:
    """One control step's result."""

    tau: Vec  # (12,) a_ex: the torque command the motors should apply (before any compensation)
    contact_plan: npt.NDArray[np.bool_]  # (4,) FR FL RR RL: legs scheduled in stance
    foot_forces: Vec  # (4, 3) planned stance reaction forces, world
    q_des: Vec | None = None  # (12,) joint position targets for the motors' joint PD (None: torque only)
    dq_des: Vec | None = None  # (12,) joint velocity targets


def _as_slice(index: npt.NDArray[np.int64]) -> slice | npt.NDArray[np.int64]:
    """Return a slice equal to ``index`` when it is a contiguous ascending run, else ``index`` itself."""
    if len(index) and np.array_equal(index, np.arange(index[0], index[0] + len(index))):
        return slice(int(index[0]), int(index[0]) + len(index))
    return index


def with_armature(robot: RobotModel, armature: tuple[float, float, float]) -> RobotModel:
    """Return ``robot`` itself without armature, else a copy whose Pinocchio model has it (hip, thigh, calf)."""
    if not any(armature):
        return robot
    model = pin.Model(robot.model)  # a copy: load_robot's model is shared
    for k, vi in enumerate(robot.v_index):
        model.armature[int(vi)] = float(armature[k % 3])
    return dataclasses.replace(robot, model=model)


def rotation_from_quat_wxyz(quat: Vec) -> Vec:
    """Return the 3x3 rotation matrix of a (w, x, y, z) quaternion (normalised first)."""
    return quat_to_matrix(quat)


class WBICController:
    """Payload-unaware trot controller with whole-body impulse control on the nominal Pinocchio model."""

    dt: float = 0.002

    def __init__(
        self, robot: RobotModel | None = None, config: ControllerConfig | None = None, *, reference: bool = False
    ) -> None:
        # reference=True: every step through the plain numpy code (the specification the compiled kernels of the
        # default path are checked against, tests/twin/test_fast_controller.py); the same results to rounding
        self.reference = reference
        self.config = ControllerConfig() if config is None else config
        cfg = self.config
        self.robot = with_armature(load_robot() if robot is None else robot, cfg.armature)
        self.model = self.robot.model
        self.data = self.model.createData()
        nv = self.model.nv
        self._q = pin.neutral(self.model)
        self._v = np.zeros(nv)
        self._zero_a = np.zeros(nv)
        self._foot_ids = [self.robot.foot_frames[leg] for leg in LEGS]
        self._joint_cols = self.robot.v_index - 6  # our joint k is column joint_cols[k] of the actuated block
        # the same selections as slices where they are contiguous runs (the bundled Go1): a view, not a gather
        self._q_sel, self._v_sel = _as_slice(self.robot.q_index), _as_slice(self.robot.v_index)
        self._joint_sel = _as_slice(self._joint_cols)
        self._tau_max_model = np.empty(12)
        self._tau_max_model[self._joint_cols] = np.tile(vec(cfg.tau_max), 4)
        self._j_ori = np.zeros((3, nv))
        self._j_ori[:, 3:6] = np.eye(3)
        self._zero3 = np.zeros(3)
        self._foot_jacs = np.zeros((4, 3, nv))
        self._foot_drifts = np.zeros((4, 3))
        self._j_pos = np.zeros((3, nv))
        self._task_params = np.array([
            cfg.foot_k_v, cfg.body_height, cfg.max_reach, 0.0, cfg.step_height, cfg.swing_xy_end,
            cfg.kp_swing, cfg.kd_swing,
        ])  # fmt: skip
        self._mass = float(sum(inertia.mass for inertia in self.model.inertias))
        self._kp_pos, self._kd_pos = vec(cfg.kp_pos), vec(cfg.kd_pos)
        self._kp_ori, self._kd_ori = vec(cfg.kp_ori), vec(cfg.kd_ori)
        self._kp_pos_f, self._kd_pos_f = tuple(self._kp_pos.tolist()), tuple(self._kd_pos.tolist())
        self._kp_ori_f, self._kd_ori_f = tuple(self._kp_ori.tolist()), tuple(self._kd_ori.tolist())
        self._srb_w = vec(cfg.srb_weights)
        self._w_base = vec(cfg.wbic_w_base)
        self._hips = np.array([[x, s * cfg.hip_offset_y] for x, s in cfg.hip_xy])
        self.gait = TrotScheduler(cfg.gait_period, cfg.duty)
        self._inertia_body = self._stand_inertia()
        self.mpc = (
            ConvexMPC(
                self._mass,
                self._inertia_body,
                horizon=cfg.mpc_horizon,
                dt=cfg.mpc_dt,
                alpha=mass_scaled_alpha(self._mass) if cfg.mpc_alpha is None else cfg.mpc_alpha,
                mu=cfg.mu,
                fz_max=cfg.fz_max,
                gravity=GRAVITY,
            )
            if cfg.force_planner == "mpc"
            else None
        )
        if self.mpc is not None:
            self.mpc.reference = reference
        self._mpc_block: int | None = None
        self._mpc_forces = np.zeros((4, 3))
        self._z_target = cfg.body_height
        # (6,) known external wrench on the trunk (world force, moment about the CoM): the MPC's single-body dynamics
        # and the whole-body step's unactuated rows both hold it
        self.disturbance: Vec | None = None
        self._started = False
        self.t0 = 0.0
        self.yaw_des = 0.0
        self.p_des = np.zeros(2)
        self.z_start = cfg.body_height
        self.cmd = (0.0, 0.0, 0.0)
        self.prev_stance: npt.NDArray[np.bool_] = np.ones(4, dtype=bool)
        self.liftoff = np.zeros((4, 3))
        self.ground_z = 0.0
        self.timing: dict[str, float] = dict.fromkeys(TIMING_PARTS, 0.0)  # seconds spent per part, summed
        self.steps = 0
        self.clock: Callable[[], float] = time.perf_counter  # a benchmark may use time.thread_time

    def _stand_inertia(self) -> Vec:
        """Return the whole robot's rotational inertia about its CoM in the base frame, legs at the stand pose."""
        q_stand = self.robot.configuration([0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0], np.tile([0.0, 0.8, -1.6], 4))
        pin.ccrba(self.model, self.data, q_stand, np.zeros(self.model.nv))
        return np.array(self.data.Ig.inertia)

    # --- state ----------------------------------------------------------------------------
    def reset(self, obs: ControllerObs) -> None:
        """Start over from ``obs``: targets at the current pose, four-leg stance for ``settle_time``."""
        rot = rotation_from_quat_wxyz(np.asarray(obs.base_quat_wxyz, dtype=float))
        self._update_model(obs, rot)
        self.t0 = float(obs.t)
        self.yaw_des = math.atan2(rot[1, 0], rot[0, 0])
        self.p_des = np.asarray(obs.base_pos[:2], dtype=float).copy()
        feet = self._feet()
        self.ground_z = float(np.mean(feet[:, 2])) - self.config.foot_radius
        self.z_start = float(obs.base_pos[2])
        self.cmd = (0.0, 0.0, 0.0)
        self.prev_stance = np.ones(4, dtype=bool)
        self.liftoff = feet.copy()
        self._mpc_block = None
        self._started = True

    def _update_model(self, obs: ControllerObs, rot: Vec) -> None:
        """Load ``obs`` into Pinocchio's q, v and compute kinematics, Jacobians, M, h and the CoM."""
        q, v = self._q, self._v
        q[:3] = obs.base_pos
        w, x, y, z = obs.base_quat_wxyz
        q[3:7] = (x, y, z, w)
        q[self._q_sel] = obs.q
        v[:3] = rot.T @ np.asarray(obs.base_linvel_world, dtype=float)
        v[3:6] = obs.base_angvel_body
        v[self._v_sel] = obs.dq
        model, data = self.model, self.data
        # only the terms used below (computeAllTerms would add energies, CoM Jacobian, centroidal terms)
        pin.forwardKinematics(model, data, q, v, self._zero_a)  # data.a = 0 -> classical acceleration = J̇v
        pin.computeJointJacobians(model, data)
        pin.crba(model, data, q)
        pin.nonLinearEffects(model, data, q, v)
        pin.centerOfMass(model, data, q, False)
        pin.updateFramePlacements(model, data)

    def _feet(self) -> Vec:
        """Return the four foot centres (4, 3), world frame, from the last kinematics update."""
        return np.array([self.data.oMf[f].translation for f in self._foot_ids])

    def _slew_command(self, b_ex: Vec) -> tuple[float, float, float]:
        """Return the commanded (vx, vy, wz) moved towards ``b_ex`` by at most the slew limits."""
        cfg = self.config
        lin, ang = cfg.cmd_slew_lin * self.dt, cfg.cmd_slew_ang * self.dt
        out = []
        for cur, target, lim in zip(self.cmd, (b_ex[0], b_ex[1], b_ex[5]), (lin, lin, ang), strict=True):
            out.append(cur + min(max(float(target) - cur, -lim), lim))
        self.cmd = (out[0], out[1], out[2])
        return self.cmd

    # --- control step -----------------------------------------------------------------------
    def step(self, obs: ControllerObs, b_ex: Vec) -> ControlOutput:
        """Return the joint torques, contact plan and planned forces for one 500 Hz step.

        ``b_ex`` = (vx, vy, vz, wx, wy, wz), base frame; vx, vy and wz are tracked, the rest held at zero.
        """
        if not self._started:
            self.reset(obs)
        timing, clock = self.timing, self.clock
        t_start = clock()
        rot = rotation_from_quat_wxyz(np.asarray(obs.base_quat_wxyz, dtype=float))
        self._update_model(obs, rot)
        t_model = clock()
        cmd = self._slew_command(b_ex)
        t_gait = float(obs.t) - self.t0 - self.config.settle_time
        gait = self.gait.state(t_gait)
        acc_lin, acc_ang_body, v_cmd_world = self._base_accelerations(obs, rot, cmd, t_gait)
        feet = self._feet()
        if self.reference:
            tasks, jc, jc_drift = self._tasks(obs, rot, cmd, v_cmd_world, gait, feet, acc_lin, acc_ang_body)
        else:
            stacked = self._stacked_tasks(obs, rot, cmd, v_cmd_world, gait, feet, acc_lin, acc_ang_body)
            jc, jc_drift = stacked[4], stacked[5]
        t_plan = clock()
        if self.mpc is not None:
            f_plan = self._mpc_plan(obs, rot, cmd, v_cmd_world, feet, gait, t_gait)
        else:
            f_plan = self._plan_forces(rot, feet[gait.stance], acc_lin, acc_ang_body, t_gait)
        t_force = clock()
        m_inv = pin.computeMinverse(self.model, self.data, self._q)
        if self.reference:
            vdot_cmd = prioritised_accelerations(m_inv, jc, jc_drift, tasks)
        else:
            vdot_cmd = self._prioritised(m_inv, stacked)
        t_tasks = clock()
        cfg = self.config
        res = (relax_and_solve if self.reference else fast_relax_and_solve)(
            self.data.M,
            self.data.nle if self.disturbance is None else self._disturbed_nle(rot, self.disturbance),
            jc,
            vdot_cmd,
            f_plan.reshape(-1),
            cfg.mu,
            cfg.fz_min,
            cfg.fz_max,
            self._tau_max_model,
            self._w_base,
            cfg.wbic_w_force,
        )
        t_end = clock()
        timing["model"] += t_model - t_start  # TIMING_PARTS
        timing["plan"] += t_plan - t_model
        timing["force_qp"] += t_force - t_plan
        timing["wbic_tasks"] += t_tasks - t_force
        timing["wbic_qp"] += t_end - t_tasks
        self.steps += 1
        forces = np.zeros((4, 3))
        forces[gait.stance] = res.forces
        ddq = res.vdot[6:][self._joint_sel]  # the whole-body step's joint accelerations: next tick's targets
        dq = np.asarray(obs.dq, dtype=float)
        dt = self.dt
        return ControlOutput(
            tau=res.tau[self._joint_cols],
            contact_plan=gait.stance.copy(),
            foot_forces=forces,
            q_des=np.asarray(obs.q, dtype=float) + dq * dt + 0.5 * ddq * dt * dt,
            dq_des=dq + ddq * dt,
        )

    def _base_accelerations(
        self, obs: ControllerObs, rot: Vec, cmd: tuple[float, float, float], t_gait: float
    ) -> tuple[Vec, Vec, Vec]:
        """Return the base's commanded world linear and body angular accelerations and the world velocity command.

        Advances the integrated yaw and horizontal position targets, which are dragged along when the robot lags
        them by more than ``max_yaw_error`` / ``max_pos_error``; the height target ramps from the start height to
        ``body_height`` above the ground during the settle.
        """
        # scalar float arithmetic (the same IEEE operations, in the same order, as the elementwise numpy form kept
        # for reference=True: bit-identical), because a dozen 2- and 3-vector ufunc calls cost more than the sums
        cfg, dt = self.config, self.dt
        vx, vy, wz_cmd = cmd
        yaw = math.atan2(rot[1, 0], rot[0, 0])
        c, s = math.cos(yaw), math.sin(yaw)
        vwx, vwy = c * vx - s * vy, s * vx + c * vy
        v_cmd_world = np.array([vwx, vwy])
        px, py, pz = (float(x) for x in obs.base_pos)
        self.yaw_des += wz_cmd * dt
        yaw_err = math.remainder(self.yaw_des - yaw, math.tau)
        if abs(yaw_err) > cfg.max_yaw_error:
            self.yaw_des = yaw + math.copysign(cfg.max_yaw_error, yaw_err)
        if cfg.hold_xy_position:
            pdx, pdy = self.p_des.tolist()
            lag_x = pdx + vwx * dt - px
            lag_y = pdy + vwy * dt - py
            lag = math.hypot(lag_x, lag_y)
            if lag > cfg.max_pos_error:
                lag_x, lag_y = lag_x * cfg.max_pos_error / lag, lag_y * cfg.max_pos_error / lag
        else:  # a pure velocity loop: no integrated position target, so nothing integrates a steady payload away
            lag_x = lag_y = 0.0
        self.p_des = np.array([px + lag_x, py + lag_y])
        z_target = self.ground_z + cfg.body_height
        if t_gait < 0.0 and cfg.settle_time > 0:
            blend = min(1.0, (float(obs.t) - self.t0) / cfg.settle_time)
            z_target = self.z_start + (z_target - self.z_start) * blend
        self._z_target = z_target
        c, s = math.cos(self.yaw_des), math.sin(self.yaw_des)
        rot_des = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        if self.reference:  # the elementwise numpy form: the specification of the scalar form below
            v_world = np.asarray(obs.base_linvel_world, dtype=float)
            acc_lin = self._kp_pos * np.array([lag_x, lag_y, z_target - pz]) + self._kd_pos * (
                np.array([v_cmd_world[0], v_cmd_world[1], 0.0]) - v_world
            )
            acc_ang_body = self._kp_ori * pin.log3(rot.T @ rot_des) + self._kd_ori * (
                rot[2] * wz_cmd - np.asarray(obs.base_angvel_body, dtype=float)
            )
            return acc_lin, acc_ang_body, v_cmd_world
        ux, uy, uz = np.asarray(obs.base_linvel_world, dtype=float).tolist()
        (kpx, kpy, kpz), (kdx, kdy, kdz) = self._kp_pos_f, self._kd_pos_f
        acc_lin = np.array([
            kpx * lag_x + kdx * (vwx - ux), kpy * lag_y + kdy * (vwy - uy), kpz * (z_target - pz) + kdz * (0.0 - uz),
        ])  # fmt: skip
        lx, ly, lz = pin.log3(rot.T @ rot_des).tolist()
        r20, r21, r22 = rot[2].tolist()  # R^T (0, 0, wz) = wz times the third row of R
        gx, gy, gz = np.asarray(obs.base_angvel_body, dtype=float).tolist()
        (kox, koy, koz), (kwx, kwy, kwz) = self._kp_ori_f, self._kd_ori_f
        acc_ang_body = np.array([
            kox * lx + kwx * (r20 * wz_cmd - gx),
            koy * ly + kwy * (r21 * wz_cmd - gy),
            koz * lz + kwz * (r22 * wz_cmd - gz),
        ])  # fmt: skip
        return acc_lin, acc_ang_body, v_cmd_world

    def _tasks(
        self,
        obs: ControllerObs,
        rot: Vec,
        cmd: tuple[float, float, float],
        v_cmd_world: Vec,
        gait: GaitState,
        feet: Vec,
        acc_lin: Vec,
        acc_ang_body: Vec,
    ) -> tuple[list[Task], Vec, Vec]:
        """Return the task list (orientation, position, swing feet), stance Jacobian and its drift J̇v."""
        cfg, model, data, v = self.config, self.model, self.data, self._v
        j_pos = np.zeros((3, model.nv))
        j_pos[:, :3] = rot  # world linear velocity of the base = R v_lin; its drift is R (w x v_lin)
        wx, wy, wz = (float(x) for x in v[3:6])
        ux, uy, uz = (float(x) for x in v[:3])
        w_cross_v = np.array([wy * uz - wz * uy, wz * ux - wx * uz, wx * uy - wy * ux])
        tasks = [Task(self._j_ori, self._zero3, acc_ang_body), Task(j_pos, rot @ w_cross_v, acc_lin)]
        jc_rows, jc_drift, sw_jac, sw_drift, sw_acc = [], [], [], [], []
        yaw = math.atan2(rot[1, 0], rot[0, 0])
        w_world_z = float(rot[2] @ v[3:6])
        v_world_xy = np.asarray(obs.base_linvel_world, dtype=float)[:2]
        ground = self.ground_z + cfg.foot_radius - cfg.touchdown_depth
        for i, fid in enumerate(self._foot_ids):
            jac = pin.getFrameJacobian(model, data, fid, LWA)[:3]
            drift = pin.getFrameClassicalAcceleration(model, data, fid, LWA).linear
            if gait.stance[i]:
                jc_rows.append(jac)
                jc_drift.append(drift)
                continue
            if self.prev_stance[i]:
                self.liftoff[i] = feet[i]
            target = raibert_footstep(
                obs.base_pos,
                yaw,
                self._hips[i],
                v_world_xy,
                v_cmd_world,
                w_world_z,
                cmd[2],
                float(gait.remaining[i]),
                self.gait.stance_time,
                cfg.foot_k_v,
                cfg.body_height,
                cfg.max_reach,
                ground,
            )
            p_ref, v_ref, a_ref = swing_reference(
                self.liftoff[i],
                target,
                cfg.step_height,
                float(gait.progress[i]),
                self.gait.swing_time,
                cfg.swing_xy_end,
            )
            sw_jac.append(jac)
            sw_drift.append(drift)
            sw_acc.append(a_ref + cfg.kp_swing * (p_ref - feet[i]) + cfg.kd_swing * (v_ref - jac @ v))
        self.prev_stance = gait.stance
        if sw_jac:  # all swing feet share one priority level (they move disjoint legs)
            tasks.append(Task(np.vstack(sw_jac), np.concatenate(sw_drift), np.concatenate(sw_acc)))
        if not jc_rows:
            return tasks, np.zeros((0, model.nv)), np.zeros(0)
        return tasks, np.vstack(jc_rows), np.concatenate(jc_drift)

    def _stacked_tasks(
        self,
        obs: ControllerObs,
        rot: Vec,
        cmd: tuple[float, float, float],
        v_cmd_world: Vec,
        gait: GaitState,
        feet: Vec,
        acc_lin: Vec,
        acc_ang_body: Vec,
    ) -> tuple[Vec, Vec, Vec, npt.NDArray[np.int64], Vec, Vec]:
        """Return :meth:`_tasks`' tasks stacked (jac, drift, acc, rows per task), stance Jacobian and drift (kernel)."""
        cfg, model, data, v = self.config, self.model, self.data, self._v
        jacs, drifts = self._foot_jacs, self._foot_drifts
        for i, fid in enumerate(self._foot_ids):
            jacs[i] = pin.getFrameJacobian(model, data, fid, LWA)[:3]
            drifts[i] = pin.getFrameClassicalAcceleration(model, data, fid, LWA).linear
        j_pos = self._j_pos
        j_pos[:, :3] = rot
        ux, uy, uz, wx, wy, wz = v[:6].tolist()
        w_cross_v = np.array([wy * uz - wz * uy, wz * ux - wx * uz, wx * uy - wy * ux])
        params = self._task_params
        params[3] = self.ground_z + cfg.foot_radius - cfg.touchdown_depth
        out = leg_tasks_kernel(
            jacs, drifts, feet, v, gait.stance, self.prev_stance, self.liftoff, gait.progress, gait.remaining,
            self._hips, np.asarray(obs.base_pos, dtype=float), math.atan2(rot[1, 0], rot[0, 0]),
            np.asarray(obs.base_linvel_world, dtype=float)[:2], v_cmd_world, float(rot[2] @ v[3:6]), cmd[2],
            self.gait.stance_time, self.gait.swing_time, params, self._j_ori, acc_ang_body, j_pos, rot @ w_cross_v,
            acc_lin,
        )  # fmt: skip
        self.prev_stance = gait.stance
        return out

    def _prioritised(self, m_inv: Vec, stacked: tuple[Vec, Vec, Vec, npt.NDArray[np.int64], Vec, Vec]) -> Vec:
        """Return the prioritised v̇ of stacked tasks (kernel; the numpy reference if a solve is not definite)."""
        jac, drift, acc, rows, jc, jc_drift = stacked
        vdot = np.empty(m_inv.shape[0])
        if prioritised_accelerations_kernel(m_inv, jc, jc_drift, jac, drift, acc, rows, 1e-8, vdot):
            return vdot
        ends = np.cumsum(rows)
        tasks = [Task(jac[e - k : e], drift[e - k : e], acc[e - k : e]) for k, e in zip(rows, ends, strict=True)]
        return prioritised_accelerations(m_inv, jc, jc_drift, tasks)

    def _plan_forces(self, rot: Vec, stance_feet: Vec, acc_lin: Vec, acc_ang_body: Vec, t_gait: float) -> Vec:
        """Return the single-rigid-body reaction forces (n_stance, 3) for the commanded base accelerations."""
        cfg = self.config
        if not len(stance_feet):
            return np.zeros((0, 3))
        if t_gait < 0.0:  # the ground height is learnt while standing, then held (flat-ground assumption:
            # following the stance feet while walking lets soft ground or a late touchdown drag it down)
            self.ground_z = float(stance_feet[:, 2].mean()) - cfg.foot_radius
        inertia_world = rot @ self._inertia_body @ rot.T  # single rigid body: constant body-frame inertia
        forces: Vec = srb_forces(
            stance_feet,
            self.data.com[0],
            self._mass,
            inertia_world,
            acc_lin,
            rot @ acc_ang_body,
            GRAVITY,
            cfg.mu,
            cfg.fz_min,
            cfg.fz_max,
            self._srb_w,
            cfg.srb_regularisation,
        )
        return forces

    def _mpc_plan(
        self,
        obs: ControllerObs,
        rot: Vec,
        cmd: tuple[float, float, float],
        v_cmd_world: Vec,
        feet: Vec,
        gait: GaitState,
        t_gait: float,
    ) -> Vec:
        """Return the MPC's forces (n_stance, 3) for this tick, re-solving at each new MPC step of the schedule."""
        assert self.mpc is not None
        cfg, mpc = self.config, self.mpc
        if t_gait < 0.0:
            self.ground_z = float(feet[:, 2].mean()) - cfg.foot_radius  # learnt while standing, as the SRB path
        block = math.floor(t_gait / mpc.dt)
        if block != self._mpc_block:
            self._mpc_block = block
            yaw = math.atan2(rot[1, 0], rot[0, 0])
            gait_now = float(obs.t) - self.t0 - cfg.settle_time
            problem = mpc_problem(
                rot,
                np.asarray(self.data.com[0], dtype=float),
                obs,
                (cmd[0], cmd[1], cmd[2]),
                v_cmd_world,
                yaw + math.remainder(self.yaw_des - yaw, math.tau),
                self._z_target,
                feet,
                gait.stance,
                self.gait,
                block * mpc.dt,
                gait_now,
                self._hips,
                self.ground_z + cfg.foot_radius,
                mpc.horizon,
                mpc.dt,
                self.disturbance,
                self.reference,
            )
            self._mpc_forces = mpc.solve(problem)[0]
        out: Vec = self._mpc_forces[gait.stance]
        missing = gait.stance & (self._mpc_forces[:, 2] <= 0.0)
        if missing.any():  # a leg in stance that the plan had in swing (schedule edge): share the weight
            out = out.copy()
            out[missing[gait.stance], 2] = self._mass * GRAVITY / int(gait.stance.sum())
        return out

    def _disturbed_nle(self, rot: Vec, wrench: Vec) -> Vec:
        """Return h with the trunk wrench ``wrench`` (world force, moment about the CoM) moved into its base rows.

        M v̇ + h = Sᵀτ + J_cᵀ f + J_bᵀ w: the free-flyer rows of J_bᵀ w are the body-frame force and the body-frame
        moment about the base origin, so the whole-body step plans forces that hold the disturbance.
        """
        out = np.array(self.data.nle, dtype=float)
        force = np.asarray(wrench[:3], dtype=float)
        lever = np.asarray(self.data.com[0], dtype=float) - self._q[:3]
        out[:3] -= rot.T @ force
        out[3:6] -= rot.T @ (np.asarray(wrench[3:], dtype=float) + np.cross(lever, force))
        return out

    def stance_wrench(self, yhat: Vec, stance: npt.NDArray[np.bool_]) -> Vec:
        """Return the base wrench (6,: world force, moment about the CoM) that the stance legs' share of ``yhat`` holds.

        ``yhat`` (12, our joint order) is a predicted residual torque: the motors would get a_ex − ŷ. On a stance leg
        that extra torque −ŷ_i pushes the foot with Δf_i = J_i⁻ᵀ ŷ_i (τ = −J_iᵀ f for a ground reaction f), so the
        disturbance it compensates is the wrench −Σ [Δf_i; (p_i − c) × Δf_i]. Uses the last step's kinematics.
        """
        model, data = self.model, self.data
        com = np.asarray(data.com[0], dtype=float)
        out = np.zeros(6)
        for leg, fid in enumerate(self._foot_ids):
            if not stance[leg]:
                continue
            cols = 6 + self._joint_cols[3 * leg : 3 * leg + 3]
            jac = pin.getFrameJacobian(model, data, fid, LWA)[:3, cols]
            try:
                df = np.linalg.solve(jac.T, np.asarray(yhat[3 * leg : 3 * leg + 3], dtype=float))
            except np.linalg.LinAlgError:  # a stretched-out leg: it cannot hold a force offset
                continue
            out[:3] -= df
            out[3:] -= np.cross(data.oMf[fid].translation - com, df)
        return out
