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

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field, fields

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from rina_logs.errors import ConfigError
from rina_logs.replay.twin.footstep import raibert_footstep
from rina_logs.replay.twin.force_qp import srb_forces
from rina_logs.replay.twin.gait import GaitState, TrotScheduler
from rina_logs.replay.twin.swing import swing_reference
from rina_logs.replay.twin.wbic import Task, prioritised_accelerations, relax_and_solve
from rina_logs.robots.model import RobotModel, load_robot
from rina_logs.run import LEGS

Vec = npt.NDArray[np.float64]
GRAVITY = 9.81
LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
TIMING_PARTS = ("model", "plan", "force_qp", "wbic_tasks", "wbic_qp")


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


def _vec(values: tuple[float, ...]) -> Vec:
    return np.asarray(values, dtype=float)


@dataclass
class ControllerConfig:
    """Gait, gains and limits of the nominal controller; every value is checked in ``__post_init__``."""

    gait_period: float = 0.36  # s, one full trot cycle
    duty: float = 0.5  # fraction of the cycle each leg is in stance
    step_height: float = 0.08  # m, swing apex above lift-off
    touchdown_depth: float = 0.02  # m, the swing ends this far below the expected ground (reaches lower ground)
    swing_xy_end: float = 1.0  # fraction of the swing by which the foot has moved horizontally to its target
    body_height: float = 0.28  # m, base above the ground under the stance feet
    foot_radius: float = 0.02  # m, foot sphere radius (the foot frame is its centre)
    settle_time: float = 0.5  # s, four-leg stance after reset before the trot starts
    mu: float = 0.4  # friction the planner assumes; pyramid faces, so diagonal forces reach mu*sqrt(2) ~ 0.57
    fz_min: float = 2.0  # N, least normal force of a stance foot
    fz_max: float = 200.0  # N, largest normal force of a stance foot
    foot_k_v: float = 0.08  # s, Raibert velocity-feedback gain
    max_reach: float = 0.18  # m, largest horizontal touchdown offset from the hip
    hip_offset_y: float = 0.12675  # m, lateral nominal foot position from the centre line (hip + thigh offset)
    kp_pos: tuple[float, float, float] = (40.0, 40.0, 200.0)  # 1/s², base position (world)
    kd_pos: tuple[float, float, float] = (15.0, 15.0, 25.0)  # 1/s, base velocity (world)
    kp_ori: tuple[float, float, float] = (250.0, 250.0, 120.0)  # 1/s², base orientation (body)
    kd_ori: tuple[float, float, float] = (25.0, 25.0, 20.0)  # 1/s, base angular velocity (body)
    kp_swing: float = 500.0  # 1/s², swing foot position
    kd_swing: float = 40.0  # 1/s, swing foot velocity
    max_pos_error: float = 0.05  # m, horizontal lag of the integrated position target before it is dragged along
    max_yaw_error: float = 0.3  # rad, same for the yaw target
    cmd_slew_lin: float = 4.0  # m/s², slew limit on the commanded linear velocity
    cmd_slew_ang: float = 8.0  # rad/s², slew limit on the commanded yaw rate
    srb_weights: tuple[float, ...] = (1.0, 1.0, 1.0, 20.0, 20.0, 10.0)  # wrench error weights (force, moment)
    srb_regularisation: float = 1e-4
    wbic_w_base: tuple[float, ...] = (0.1, 0.1, 0.1, 0.1, 0.1, 0.1)  # weight of the base-acceleration relaxation
    wbic_w_force: float = 1.0  # weight of the deviation from the planned forces
    tau_max: tuple[float, float, float] = (23.7, 23.7, 35.55)  # N·m, hip, thigh, calf
    hip_xy: tuple[tuple[float, float], ...] = field(
        default=((0.1881, -1.0), (0.1881, 1.0), (-0.1881, -1.0), (-0.1881, 1.0)))  # x, sign of y, FR FL RR RL

    def __post_init__(self) -> None:
        vectors = {"kp_pos": 3, "kd_pos": 3, "kp_ori": 3, "kd_ori": 3, "srb_weights": 6, "wbic_w_base": 6,
                   "tau_max": 3}
        for f in fields(self):
            if f.name in vectors or f.name == "hip_xy":
                continue
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
                raise ConfigError(f"controller config {f.name} must be a finite number, got {value!r}")
        positive = ("gait_period", "step_height", "foot_radius", "mu", "fz_max", "kp_swing", "kd_swing",
                    "max_pos_error", "max_yaw_error", "cmd_slew_lin", "cmd_slew_ang", "wbic_w_force", "max_reach",
                    "srb_regularisation")
        for name in positive:
            if getattr(self, name) <= 0:
                raise ConfigError(f"controller config {name} must be a positive number, got {getattr(self, name)!r}")
        checks = {
            "duty": 0.3 <= self.duty <= 0.8,
            "body_height": 0.22 <= self.body_height <= 0.32,
            "settle_time": 0.0 <= self.settle_time <= 10.0,
            "touchdown_depth": 0.0 <= self.touchdown_depth <= 0.05,
            "swing_xy_end": 0.5 <= self.swing_xy_end <= 1.0,
            "fz_min": 0.0 <= self.fz_min < self.fz_max,
            "foot_k_v": 0.0 <= self.foot_k_v <= 1.0,
            "hip_offset_y": 0.0 < self.hip_offset_y < 0.3,
        }
        for name, ok in checks.items():
            if not ok:
                raise ConfigError(f"controller config {name} is out of range, got {getattr(self, name)!r}")
        for name, n in vectors.items():
            try:
                arr = np.asarray(getattr(self, name), dtype=float)
            except (TypeError, ValueError):
                arr = np.zeros(0)
            if arr.shape != (n,) or not np.all(np.isfinite(arr)) or np.any(arr <= 0):
                raise ConfigError(f"controller config {name} must be {n} positive numbers, got {getattr(self, name)!r}")
        try:
            hips = np.asarray(self.hip_xy, dtype=float)
        except (TypeError, ValueError):
            hips = np.zeros(0)
        if hips.shape != (4, 2) or not np.all(np.isfinite(hips)) or not np.all(np.abs(hips[:, 1]) == 1.0):
            raise ConfigError(f"controller config hip_xy must be 4 pairs (x, ±1), got {self.hip_xy!r}")

    def as_dict(self) -> dict[str, object]:
        """Return the configuration as plain values (for run metadata)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


def rotation_from_quat_wxyz(quat: Vec) -> Vec:
    """Return the 3x3 rotation matrix of a (w, x, y, z) quaternion (normalised first)."""
    w, x, y, z = quat.tolist()
    norm = math.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w / norm, x / norm, y / norm, z / norm
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])  # fmt: skip


class WBICController:
    """Payload-unaware trot controller with whole-body impulse control on the nominal Pinocchio model."""

    dt: float = 0.002

    def __init__(self, robot: RobotModel | None = None, config: ControllerConfig | None = None) -> None:
        self.robot = load_robot() if robot is None else robot
        self.config = ControllerConfig() if config is None else config
        cfg = self.config
        self.model = self.robot.model
        self.data = self.model.createData()
        nv = self.model.nv
        self._q = pin.neutral(self.model)
        self._v = np.zeros(nv)
        self._zero_a = np.zeros(nv)
        self._foot_ids = [self.robot.foot_frames[leg] for leg in LEGS]
        self._joint_cols = self.robot.v_index - 6  # our joint k is column joint_cols[k] of the actuated block
        self._tau_max_model = np.empty(12)
        self._tau_max_model[self._joint_cols] = np.tile(_vec(cfg.tau_max), 4)
        self._j_ori = np.zeros((3, nv))
        self._j_ori[:, 3:6] = np.eye(3)
        self._zero3 = np.zeros(3)
        self._mass = float(sum(inertia.mass for inertia in self.model.inertias))
        self._kp_pos, self._kd_pos = _vec(cfg.kp_pos), _vec(cfg.kd_pos)
        self._kp_ori, self._kd_ori = _vec(cfg.kp_ori), _vec(cfg.kd_ori)
        self._srb_w = _vec(cfg.srb_weights)
        self._w_base = _vec(cfg.wbic_w_base)
        self._hips = np.array([[x, s * cfg.hip_offset_y] for x, s in cfg.hip_xy])
        self.gait = TrotScheduler(cfg.gait_period, cfg.duty)
        self._inertia_body = self._stand_inertia()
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
        self._started = True

    def _update_model(self, obs: ControllerObs, rot: Vec) -> None:
        """Load ``obs`` into Pinocchio's q, v and compute kinematics, Jacobians, M, h and the CoM."""
        q, v = self._q, self._v
        q[:3] = obs.base_pos
        w, x, y, z = obs.base_quat_wxyz
        q[3:7] = (x, y, z, w)
        q[self.robot.q_index] = obs.q
        v[:3] = rot.T @ np.asarray(obs.base_linvel_world, dtype=float)
        v[3:6] = obs.base_angvel_body
        v[self.robot.v_index] = obs.dq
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
        tasks, jc, jc_drift = self._tasks(obs, rot, cmd, v_cmd_world, gait, feet, acc_lin, acc_ang_body)
        t_plan = clock()
        f_plan = self._plan_forces(rot, feet[gait.stance], acc_lin, acc_ang_body, t_gait)
        t_force = clock()
        m_inv = pin.computeMinverse(self.model, self.data, self._q)
        vdot_cmd = prioritised_accelerations(m_inv, jc, jc_drift, tasks)
        t_tasks = clock()
        cfg = self.config
        res = relax_and_solve(self.data.M, self.data.nle, jc, vdot_cmd, f_plan.reshape(-1), cfg.mu, cfg.fz_min,
                              cfg.fz_max, self._tau_max_model, self._w_base, cfg.wbic_w_force)
        t_end = clock()
        for part, dt in zip(TIMING_PARTS, (t_model - t_start, t_plan - t_model, t_force - t_plan,
                                           t_tasks - t_force, t_end - t_tasks), strict=True):
            timing[part] += dt
        self.steps += 1
        forces = np.zeros((4, 3))
        forces[gait.stance] = res.forces
        return ControlOutput(tau=res.tau[self._joint_cols], contact_plan=gait.stance.copy(), foot_forces=forces)

    def _base_accelerations(self, obs: ControllerObs, rot: Vec, cmd: tuple[float, float, float],
                            t_gait: float) -> tuple[Vec, Vec, Vec]:
        """Return the base's commanded world linear and body angular accelerations and the world velocity command.

        Advances the integrated yaw and horizontal position targets, which are dragged along when the robot lags
        them by more than ``max_yaw_error`` / ``max_pos_error``; the height target ramps from the start height to
        ``body_height`` above the ground during the settle.
        """
        cfg, dt = self.config, self.dt
        vx, vy, wz_cmd = cmd
        yaw = math.atan2(rot[1, 0], rot[0, 0])
        c, s = math.cos(yaw), math.sin(yaw)
        v_cmd_world = np.array([c * vx - s * vy, s * vx + c * vy])
        px, py, pz = (float(x) for x in obs.base_pos)
        self.yaw_des += wz_cmd * dt
        yaw_err = math.remainder(self.yaw_des - yaw, math.tau)
        if abs(yaw_err) > cfg.max_yaw_error:
            self.yaw_des = yaw + math.copysign(cfg.max_yaw_error, yaw_err)
        lag_x = self.p_des[0] + v_cmd_world[0] * dt - px
        lag_y = self.p_des[1] + v_cmd_world[1] * dt - py
        lag = math.hypot(lag_x, lag_y)
        if lag > cfg.max_pos_error:
            lag_x, lag_y = lag_x * cfg.max_pos_error / lag, lag_y * cfg.max_pos_error / lag
        self.p_des = np.array([px + lag_x, py + lag_y])
        z_target = self.ground_z + cfg.body_height
        if t_gait < 0.0 and cfg.settle_time > 0:
            blend = min(1.0, (float(obs.t) - self.t0) / cfg.settle_time)
            z_target = self.z_start + (z_target - self.z_start) * blend
        v_world = np.asarray(obs.base_linvel_world, dtype=float)
        acc_lin = (self._kp_pos * np.array([lag_x, lag_y, z_target - pz])
                   + self._kd_pos * (np.array([v_cmd_world[0], v_cmd_world[1], 0.0]) - v_world))
        c, s = math.cos(self.yaw_des), math.sin(self.yaw_des)
        rot_des = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        w_des_body = rot[2] * wz_cmd  # R^T (0, 0, wz): the third row of R
        acc_ang_body = (self._kp_ori * pin.log3(rot.T @ rot_des)
                        + self._kd_ori * (w_des_body - np.asarray(obs.base_angvel_body, dtype=float)))
        return acc_lin, acc_ang_body, v_cmd_world

    def _tasks(self, obs: ControllerObs, rot: Vec, cmd: tuple[float, float, float], v_cmd_world: Vec,
               gait: GaitState, feet: Vec, acc_lin: Vec, acc_ang_body: Vec) -> tuple[list[Task], Vec, Vec]:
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
                obs.base_pos, yaw, self._hips[i], v_world_xy, v_cmd_world, w_world_z, cmd[2],
                float(gait.remaining[i]), self.gait.stance_time, cfg.foot_k_v, cfg.body_height, cfg.max_reach, ground)
            p_ref, v_ref, a_ref = swing_reference(self.liftoff[i], target, cfg.step_height, float(gait.progress[i]),
                                                  self.gait.swing_time, cfg.swing_xy_end)
            sw_jac.append(jac)
            sw_drift.append(drift)
            sw_acc.append(a_ref + cfg.kp_swing * (p_ref - feet[i]) + cfg.kd_swing * (v_ref - jac @ v))
        self.prev_stance = gait.stance
        if sw_jac:  # all swing feet share one priority level (they move disjoint legs)
            tasks.append(Task(np.vstack(sw_jac), np.concatenate(sw_drift), np.concatenate(sw_acc)))
        if not jc_rows:
            return tasks, np.zeros((0, model.nv)), np.zeros(0)
        return tasks, np.vstack(jc_rows), np.concatenate(jc_drift)

    def _plan_forces(self, rot: Vec, stance_feet: Vec, acc_lin: Vec, acc_ang_body: Vec, t_gait: float) -> Vec:
        """Return the single-rigid-body reaction forces (n_stance, 3) for the commanded base accelerations."""
        cfg = self.config
        if not len(stance_feet):
            return np.zeros((0, 3))
        if t_gait < 0.0:  # the ground height is learnt while standing, then held (flat-ground assumption:
            # following the stance feet while walking lets soft ground or a late touchdown drag it down)
            self.ground_z = float(stance_feet[:, 2].mean()) - cfg.foot_radius
        inertia_world = rot @ self._inertia_body @ rot.T  # single rigid body: constant body-frame inertia
        forces: Vec = srb_forces(stance_feet, self.data.com[0], self._mass, inertia_world, acc_lin,
                                 rot @ acc_ang_body, GRAVITY, cfg.mu, cfg.fz_min, cfg.fz_max, self._srb_w,
                                 cfg.srb_regularisation)
        return forces
