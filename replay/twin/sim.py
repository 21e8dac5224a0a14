"""The closed loop: controller at 500 Hz, MuJoCo at 1 kHz, sensors with noise, effects, optional compensator.

Per control step k (dt = 2 ms): read the plant state, add sensor noise, the controller turns (noisy state, b_ex)
into a_ex, a compensator (if any) gives ŷ, the motors get a_ex − ŷ through the motor model (delay, scale, bias)
and the actuator limits, then two 1 ms physics steps. The controller sees the noisy encoders and IMU (orientation,
gyro) and the true base position and linear velocity (a stand-in for a state estimator). Contact forces and the
accelerometer come from the last physics step's forward pass (1 ms before the sample); everything else is exact
at the sample time. The log (:class:`TwinLog`) holds the measured signals, the commands, and the ground truth.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from rina_logs._optional import requires_extra
from rina_logs.errors import ConfigError
from rina_logs.orientation import reframe_quaternions
from rina_logs.replay.twin.compensator import Compensator
from rina_logs.replay.twin.controller import ControllerObs, ControlOutput
from rina_logs.replay.twin.effects import MotorModel, accelerometer_gain, imu_mount_rotation
from rina_logs.replay.twin.plant import Plant, build_plant
from rina_logs.replay.twin.preset_models import EstimatedState, JointDrive, apply_plant_preset
from rina_logs.replay.twin.presets import controller_config, get_preset
from rina_logs.replay.twin.scenarios import Scenario
from rina_logs.replay.twin.twinlog import TwinLog, twin_metadata
from rina_logs.robots.model import RobotModel, load_robot
from rina_logs.spatial import quat_to_rpy
from rina_logs.threads import one_blas_thread

with requires_extra("twin"):
    import mujoco

FALL_HEIGHT = 0.15  # m, trunk height above the ground under it below which the robot has fallen (~half standing)
FALL_TILT = 1.0  # rad, |roll| or |pitch| above which the robot has fallen at once
FALL_TILT_SUSTAINED = 0.8  # rad, |roll| or |pitch| above which the robot has fallen when it lasts FALL_TILT_HOLD_S
FALL_TILT_HOLD_S = 0.1
FALL_GEOM_PARTS = ("trunk", "hip", "thigh")  # a ground contact on a geom of these bodies is a fall
CONTACT_THRESHOLD_N = 1.0  # a foot is in contact when its normal force exceeds this
_GRAVITY = np.array([0.0, 0.0, -9.81])


class Controller(Protocol):
    """What the loop needs of a controller (WBICController is one)."""

    dt: float

    def reset(self, obs: ControllerObs) -> None:
        """Start from ``obs``."""

    def step(self, obs: ControllerObs, b_ex: np.ndarray) -> ControlOutput:
        """Return the torque command for this step."""
        ...


class FallDetector:
    """Tells when the robot has fallen: trunk low over the ground, tilted over, or lying on trunk, hip or thigh; or
    when the controller's orientation safety check stops it (``safety_tilt``, rad, on the estimated attitude)."""

    def __init__(self, dt: float, safety_tilt: float | None = None) -> None:
        self.hold_steps = max(1, round(FALL_TILT_HOLD_S / dt))
        self.tilted_steps = 0
        self.safety_tilt = safety_tilt

    def check(
        self,
        height: float,
        roll: float,
        pitch: float,
        body_contact: str | None,
        estimated: tuple[float, float] | None = None,
    ) -> str | None:
        """Return why the run has failed (None while it has not); call once per control step. ``estimated`` is the
        (roll, pitch) the controller sees, for its safety check (default: the true ones)."""
        tilt = max(abs(roll), abs(pitch))
        self.tilted_steps = self.tilted_steps + 1 if tilt > FALL_TILT_SUSTAINED else 0
        if not height >= FALL_HEIGHT:  # NaN height falls too
            return f"trunk {height:.3f} m above the ground (< {FALL_HEIGHT} m)"
        if body_contact is not None:
            return f"{body_contact} touches the ground"
        if tilt > FALL_TILT or self.tilted_steps >= self.hold_steps:
            name, value = ("roll", roll) if abs(roll) >= abs(pitch) else ("pitch", pitch)
            return f"{name} {value:+.2f} rad"
        if self.safety_tilt is not None:
            e_roll, e_pitch = (roll, pitch) if estimated is None else estimated
            if max(abs(e_roll), abs(e_pitch)) >= self.safety_tilt:
                name, value = ("roll", e_roll) if abs(e_roll) >= abs(e_pitch) else ("pitch", e_pitch)
                return (
                    f"safety stop: estimated {name} {value:+.2f} rad (the controller stops at {self.safety_tilt} rad)"
                )
        return None


def _fall_geoms(m: mujoco.MjModel) -> list[str | None]:
    """Return, per geom, the name of its body when a ground contact there is a fall (trunk, hips, thighs)."""
    out: list[str | None] = []
    for g in range(m.ngeom):
        body = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, int(m.geom_bodyid[g])) or ""
        out.append(body if any(body == p or body.endswith("_" + p) for p in FALL_GEOM_PARTS) else None)
    return out


def _body_on_ground(d: mujoco.MjData, fall_geom: list[str | None], floor: int) -> str | None:
    """Return the body of a trunk/hip/thigh geom that touches the floor, if any."""
    for g0, g1 in d.contact.geom[: d.ncon].tolist():
        other = g1 if g0 == floor else g0 if g1 == floor else -1
        if other >= 0 and fall_geom[other] is not None:
            return fall_geom[other]
    return None


def _noisy_quat(quat: np.ndarray, rotvec: np.ndarray) -> np.ndarray:
    out = np.empty(4)
    dq = np.empty(4)
    angle = float(np.linalg.norm(rotvec))
    mujoco.mju_axisAngle2Quat(dq, rotvec / (angle or 1.0), angle)
    mujoco.mju_mulQuat(out, quat, dq)
    return out


def _foot_normal_forces(
    m: mujoco.MjModel, d: mujoco.MjData, foot_of_geom: list[int], elliptic: bool, out: np.ndarray
) -> None:
    """Write the summed normal contact force on each foot (FR FL RR RL) into ``out``."""
    out[:] = 0.0
    if d.ncon == 0:
        return
    contact = d.contact
    if elliptic:
        # elliptic cones: a contact's first constraint row is its normal force (what mj_contactForce reads);
        # a plain loop over the few contacts is ~5x faster than numpy masks at this size
        efc = d.efc_force
        for (g0, g1), adr in zip(contact.geom.tolist(), contact.efc_address.tolist(), strict=True):
            leg = foot_of_geom[g0] if foot_of_geom[g0] >= 0 else foot_of_geom[g1]
            if leg >= 0 and adr >= 0:
                out[leg] += efc[adr]
        return
    f6 = np.empty(6)
    for i, (g0, g1) in enumerate(contact.geom.tolist()):
        leg = foot_of_geom[g0] if foot_of_geom[g0] >= 0 else foot_of_geom[g1]
        if leg >= 0:
            mujoco.mj_contactForce(m, d, i, f6)
            out[leg] += f6[0]


def _as_slice(index: np.ndarray) -> slice | np.ndarray:
    """Return a slice equal to ``index`` when it is a contiguous ascending run, else ``index`` itself."""
    if len(index) and np.array_equal(index, np.arange(index[0], index[0] + len(index))):
        return slice(int(index[0]), int(index[0]) + len(index))
    return index


class _ResidualProbe:
    """y(t−1) = a_act(t−1) − a_ex(t−1) from the measured motion and the NOMINAL model (rina_logs.dynamics)."""

    def __init__(self, robot: RobotModel, dt: float, base_acc: str = "diff") -> None:
        from rina_logs.dynamics import actual_torque_sample

        self._a_act: Callable[..., np.ndarray] = actual_torque_sample
        self.robot, self.data, self.dt = robot, robot.new_data(), dt
        self.base_acc = base_acc  # "imu": the base's linear acceleration from the accelerometer; "diff": v steps
        self.prev: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None

    def update(
        self,
        obs: ControllerObs,
        a_ex: np.ndarray,
        contact: np.ndarray,
        foot_force: np.ndarray | None = None,
        imu_acc: np.ndarray | None = None,
    ) -> np.ndarray | None:
        """Return y(t−1) (None on the first step) and remember this step.

        ``foot_force``: the feet's normal forces over the step just simulated (the robot's foot sensors), which
        settle how the load splits between stance feet in a_act(t−1). ``imu_acc``: the accelerometer's specific
        force (base frame) over that step; with it the base's linear acceleration is the IMU's, as on the real
        robot (paper Sec. III: p̈ from the IMU), instead of the difference of two velocity estimates, whose
        error's increments (a 20 ms-lagged, correlated estimate) would put several N·m of noise on every joint.
        """
        rot = np.empty(9)
        mujoco.mju_quat2Mat(rot, obs.base_quat_wxyz)
        rot_m = rot.reshape(3, 3)
        q = self.robot.configuration(obs.base_pos, obs.base_quat_wxyz, obs.q)
        v = self.robot.velocity(rot_m.T @ obs.base_linvel_world, obs.base_angvel_body, obs.dq)
        y = None
        if self.prev is not None:
            q0, v0, a0, c0, r0 = self.prev
            vdot = (v - v0) / self.dt
            if imu_acc is not None:
                # Pinocchio's free-flyer v̇ is the derivative of the body twist: R0ᵀ p̈ − ω × v_b, p̈ = R0 f + g
                vdot[:3] = np.asarray(imu_acc, dtype=np.float64) + r0.T @ _GRAVITY - np.cross(v0[3:6], v0[:3])
            y = self._a_act(self.robot, self.data, q0, v0, vdot, c0, foot_force) - a0
        self.prev = (q, v, a_ex.copy(), contact.copy(), rot_m.copy())
        return y


@one_blas_thread  # bit-reproducible wherever it runs: a batch worker, the serial CLI, a notebook
def simulate(
    scenario: Scenario,
    *,
    duration: float | None = None,
    plant: str | Path | None = None,
    compensator: Compensator | None = None,
    seed: int | None = None,
    progress: bool = False,
    controller: Controller | None = None,
) -> TwinLog:
    """Return the log of one closed-loop run of ``scenario`` (stops early, ``fell=True``, if the robot falls)."""
    seed = scenario.seed if seed is None else seed
    sim_plant: Plant = build_plant(scenario, plant, seed=seed)
    m, d, idx = sim_plant.model, sim_plant.data, sim_plant.index
    preset = get_preset(scenario.twin)
    apply_plant_preset(m, idx, preset)
    if controller is None:
        from rina_logs.replay.twin.controller import WBICController

        controller = WBICController(config=controller_config(scenario.twin))
    dt = float(controller.dt)
    n_sub = max(1, round(dt / m.opt.timestep))
    total = scenario.command_profile.duration if duration is None else float(duration)
    if not (math.isfinite(total) and total > 0):
        raise ConfigError(f"duration={duration!r} must be a positive number of seconds")
    n = max(1, round(total / dt))
    t = np.arange(n) * dt
    b_ex = scenario.command_profile.sample(t)
    noise = scenario.noise
    # one generator per signal (the terrain uses `seed` alone), so a shorter run's noise is a prefix of a longer one's
    nz = {
        k: np.random.default_rng([seed, i]).normal(0.0, float(getattr(noise, k)), (n, w))
        for i, (k, w) in enumerate((("q", 12), ("dq", 12), ("tau", 12), ("gyro", 3), ("acc", 3), ("quat", 3)))
    }
    motor = MotorModel(scenario.all_effects())
    tau_lim = (
        np.abs(m.actuator_ctrlrange[idx.actuator]).max(axis=1)
        if m.actuator_ctrllimited[idx.actuator].all()
        else np.full(12, np.inf)
    )
    drive = JointDrive(preset, tau_lim)
    estimator = EstimatedState(preset.estimate, dt, n, np.random.default_rng([seed, 100]))
    events = sorted(scenario.payload_events, key=lambda e: e.t)
    acc_adr = int(m.sensor_adr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SENSOR, "imu_acc")])
    foot_of_geom = [-1] * m.ngeom
    for leg, geom in enumerate(idx.foot_geom):
        foot_of_geom[int(geom)] = leg
    elliptic = m.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC
    probe = None
    if compensator is not None:
        compensator.reset()
        probe = _ResidualProbe(getattr(controller, "robot", None) or load_robot(), dt, preset.residual_base_acc)

    # A compensator with feed "mpc" hands its stance-leg prediction to the controller as a known trunk wrench (the
    # MPC's and the whole-body step's dynamics hold it) instead of a torque added after the controller; a controller
    # without an MPC gets the torque. The wrench keeps the axes feed_wrench_axes (None: all six) and is low-passed
    # over feed_smoothing_s.
    feed_mpc = (
        compensator is not None
        and getattr(compensator, "feed", "torque") == "mpc"
        and getattr(controller, "mpc", None) is not None
        and hasattr(controller, "stance_wrench")
    )
    smooth = float(getattr(compensator, "feed_smoothing_s", 0.0) or 0.0)
    wrench_axes = np.asarray(getattr(compensator, "feed_wrench_axes", None) or (1.0,) * 6, dtype=float)
    swing_torque = bool(getattr(compensator, "feed_swing_torque", True))
    log = TwinLog.allocate(scenario, n)
    timing = {"physics": 0.0, "controller": 0.0, "compensator": 0.0, "logging": 0.0}
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=round(n * dt, 1), unit="sim s", desc=scenario.name, leave=False)
    fell_at: float | None = None
    fall_reason: str | None = None
    falls, fall_geom = FallDetector(dt, preset.safety_tilt), _fall_geoms(m)
    k_end = n
    qpos, qvel = d.qpos, d.qvel
    qsel, vsel = _as_slice(idx.qadr), _as_slice(idx.dofadr)  # a view instead of a gather when contiguous (Go1)
    noisy = any(float(getattr(noise, k)) > 0 for k in ("q", "dq", "gyro", "acc"))
    quat_noise = noise.quat > 0
    # the loop runs 500 times a simulated second: MjData's arrays (pybind11 views of fixed buffers), the noise
    # rows and the clock are looked up once here rather than per step
    ctrl, sensordata, qfrc_actuator = d.ctrl, d.sensordata, d.qfrc_actuator
    act = _as_slice(idx.actuator)
    nz_q, nz_dq, nz_tau, nz_gyro, nz_acc, nz_quat = (nz[k] for k in ("q", "dq", "tau", "gyro", "acc", "quat"))
    t_list = t.tolist()
    no_yhat = np.zeros(12)
    t_logging = t_controller = t_compensator = t_physics = 0.0
    perf_counter = time.perf_counter
    for k in range(n):
        t0 = perf_counter()
        tk = t_list[k]
        while events and events[0].t <= tk:
            sim_plant.set_plates(events.pop(0).action == "attach")
        pos, quat, linvel, angvel = qpos[:3].copy(), qpos[3:7].copy(), qvel[:3].copy(), qvel[3:6].copy()
        q_meas, dq_meas, gyro = qpos[qsel].copy(), qvel[vsel].copy(), angvel.copy()
        acc = sensordata[acc_adr : acc_adr + 3].copy()
        if noisy:
            q_meas += nz_q[k]
            dq_meas += nz_dq[k]
            gyro += nz_gyro[k]
            acc += nz_acc[k]
        quat_meas = _noisy_quat(quat, nz_quat[k]) if quat_noise else quat
        linvel_est = linvel
        if preset.estimate.active:
            quat_meas, linvel_est = estimator.estimate(k, tk, quat_meas, linvel)
        foot_force = log.foot_force[k]
        _foot_normal_forces(m, d, foot_of_geom, elliptic, foot_force)
        obs = ControllerObs(
            t=tk,
            base_pos=pos,
            base_quat_wxyz=quat_meas,
            base_linvel_world=linvel_est,
            base_angvel_body=gyro,
            q=q_meas,
            dq=dq_meas,
            foot_force=foot_force,
        )
        log.record_state(k, obs, quat, angvel, acc, linvel=linvel)
        t1 = perf_counter()
        if k == 0:
            controller.reset(obs)
        out = controller.step(obs, b_ex[k])
        a_ex = np.asarray(out.tau, dtype=float)
        t2 = perf_counter()
        yhat = no_yhat
        if compensator is not None and probe is not None:
            imu = acc if probe.base_acc == "imu" else None
            y_prev = probe.update(obs, a_ex, np.asarray(out.contact_plan, dtype=bool), foot_force, imu)
            yhat = np.asarray(compensator.update(obs, a_ex, y_prev), dtype=float)
        command = a_ex - yhat
        if feed_mpc:  # stance legs' share goes to the controller as a known trunk wrench (next tick); swing: torque
            # A payload is one wrench on the trunk whichever feet carry it, while its joint-torque footprint
            # jumps from one diagonal to the other: the wrench is low-passed over feed_smoothing_s, so it holds
            # across a stance switch and the new stance legs take it up at once.
            planner: Any = controller
            wrench = planner.stance_wrench(yhat, out.contact_plan) * wrench_axes
            if planner.disturbance is None or smooth <= 0.0:
                planner.disturbance = wrench
            else:
                planner.disturbance = planner.disturbance + min(dt / smooth, 1.0) * (wrench - planner.disturbance)
            torque_part = np.where(np.repeat(out.contact_plan, 3), 0.0, yhat) if swing_torque else no_yhat
            command = a_ex - torque_part
            applied_mpc = getattr(compensator, "applied", None)
            if applied_mpc is not None:  # the next residual is left by the swing legs' torque only
                applied_mpc(torque_part)
        if k == 0:
            motor.reset(command)
        tau_ff = motor.apply(command)
        t3 = perf_counter()
        if drive.active:  # the joint PD and the torque-speed limit act at the physics rate
            for _ in range(n_sub):
                ctrl[act] = drive.torque(tau_ff, qpos[qsel], qvel[vsel], out.q_des, out.dq_des)
                mujoco.mj_step(m, d)
        else:
            ctrl[act] = tau_ff
            mujoco.mj_step(m, d, n_sub)
        t4 = perf_counter()
        log.record_command(k, a_ex, yhat, command, qfrc_actuator[vsel] + nz_tau[k], out.contact_plan)
        roll, pitch, _ = quat_to_rpy(quat)
        fall_reason = falls.check(
            pos[2] - sim_plant.ground_height(pos[0], pos[1]),
            roll,
            pitch,
            _body_on_ground(d, fall_geom, idx.floor_geom) if d.ncon else None,
            quat_to_rpy(quat_meas)[:2] if quat_meas is not quat else None,
        )
        if fall_reason is not None:
            fell_at, k_end = tk, k + 1
        if bar is not None and k % 250 == 249:
            bar.update(round(250 * dt, 1))
        t5 = perf_counter()
        t_logging += (t1 - t0) + (t5 - t4)
        t_controller += t2 - t1
        t_compensator += t3 - t2
        t_physics += t4 - t3
        if fell_at is not None:
            break
    timing.update(physics=t_physics, controller=t_controller, compensator=t_compensator, logging=t_logging)
    if bar is not None:
        bar.close()
    log = log.truncated(k_end)
    log.t, log.b_ex = t[:k_end], b_ex[:k_end]
    log.contact = log.foot_force > CONTACT_THRESHOLD_N
    mount = imu_mount_rotation(scenario.all_effects())
    if mount is not None:
        # a tilted IMU: the log records the readings in the IMU's frame (the controller was fed the trunk's; a
        # real robot's own estimator would read the tilted IMU too, which only makes its gait lean slightly)
        log.imu_gyro, log.imu_acc = log.imu_gyro @ mount, log.imu_acc @ mount  # rows: (mountᵀ v)ᵀ = vᵀ mount
        log.imu_quat = reframe_quaternions(log.imu_quat, mount)
    gain = accelerometer_gain(scenario.all_effects())
    if gain is not None:  # the accelerometer's own gain and offset, in its frame (the controller read the true one)
        log.imu_acc = log.imu_acc * gain[0] + gain[1]
    log.fell, log.fell_at, log.fall_reason = fell_at is not None, fell_at, fall_reason
    log.timing = timing
    warnings = {mujoco.mjtWarning(i).name: int(w.number) for i, w in enumerate(d.warning) if w.number}
    log.metadata = twin_metadata(
        scenario,
        sim_plant,
        seed=seed,
        duration=float(k_end * dt),
        compensator=None if compensator is None else compensator.name,
        fell_at=fell_at,
        fall_reason=fall_reason,
        contact_threshold=CONTACT_THRESHOLD_N,
        warnings=warnings,
    )
    return log
