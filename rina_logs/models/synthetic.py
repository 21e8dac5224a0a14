"""Synthetic residual Runs: trotting-like Go1 motion with a physically shaped payload residual.

Used by the tests and the training benchmark until twin + estimation Runs exist. The motion is a trot
(diagonal legs in phase, 2 Hz, ~56 % duty) driven by operator-style piecewise commands. The residual is
what a payload of mass m at offset r (base frame) adds to the joint torques: its weight and inertial force
m (g − a_base), rotated into the base frame, must be carried by the stance feet; the extra foot forces
Δf are the min-norm solution of the 6 base-wrench equations, and the joints supply −J_legᵀ Δf
(Pinocchio leg Jacobians). A payload-independent joint friction term and white noise are added, as a
real nominal model would leave. The payload also sags the stance posture slightly, so x carries a weak
trace of the condition (what the RINA discriminator works against).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from scipy.signal import lfilter

from rina_logs.errors import ConfigError
from rina_logs.robots.model import RobotModel, load_robot
from rina_logs.run import (
    JOINT_NAMES,
    LEGS,
    FloatArray,
    PayloadInfo,
    Run,
    RunMeta,
    StageInfo,
    columns,
    make_run,
)  # fmt: skip
from rina_logs.spatial import quat_to_matrix

LB_KG = 0.45359237
INCH_M = 0.0254
MOUNT_KG = 1.50  # mounting hardware, always on (paper: 3.31 lb)
PAYLOAD_HEIGHT_M = 0.08  # payload centre above the trunk origin
GRAVITY = 9.81
# Paper protocol placements (ARCHITECTURE.md): C centred, F 3 in forward, L 1.5 in left, FL 3.5 in fwd + 1 in left.
PLACEMENTS: dict[str, tuple[float, float]] = {
    "C": (0.0, 0.0), "F": (3.0 * INCH_M, 0.0), "L": (0.0, 1.5 * INCH_M), "FL": (3.5 * INCH_M, 1.0 * INCH_M),
}  # fmt: skip


def paper_payload(label: str) -> PayloadInfo:
    """Return the payload of a paper-protocol label such as ``5lb_C`` or ``7.5lb_FL`` (mass incl. mounting)."""
    try:
        lb_text, place = label.split("_")
        lb = float(lb_text.removesuffix("lb"))
        dx, dy = PLACEMENTS[place]
    except (ValueError, KeyError):
        raise ConfigError(
            f"payload label {label!r} is not '<lb>lb_<place>' with place one of {sorted(PLACEMENTS)}"
        ) from None
    return PayloadInfo(label=label, mass_kg=MOUNT_KG + lb * LB_KG, offset_m=[dx, dy, PAYLOAD_HEIGHT_M])


@dataclass(frozen=True)
class SyntheticOptions:
    """Knobs of the synthetic generator."""

    duration_s: float = 60.0
    rate_hz: float = 200.0
    gait_hz: float = 2.0
    noise_nm: float = 0.2
    seed: int = 0

    def __post_init__(self) -> None:
        if self.duration_s <= 0 or self.rate_hz <= 0 or self.gait_hz <= 0 or self.noise_nm < 0:
            raise ConfigError(f"synthetic options must be positive: {self}")


def _commands(n: int, dt: float, rng: np.random.Generator) -> FloatArray:
    """Return (n, 3) operator-style commands vx, vy, wz: random holds of 1.5-4 s, first-order smoothed."""
    out = np.zeros((n, 3))
    i = 0
    while i < n:
        hold = int(rng.uniform(1.5, 4.0) / dt)
        out[i : i + hold] = rng.uniform([-0.4, -0.3, -0.8], [0.8, 0.3, 0.8]) * (rng.random() > 0.15)
        i += hold
    alpha = dt / 0.5
    return np.asarray(lfilter([alpha], [1.0, alpha - 1.0], out, axis=0))


def _rpy_to_quat(roll: FloatArray, pitch: FloatArray, yaw: FloatArray) -> FloatArray:
    cr, sr, cp, sp, cy, sy = (
        np.cos(roll / 2),
        np.sin(roll / 2),
        np.cos(pitch / 2),
        np.sin(pitch / 2),
        np.cos(yaw / 2),
        np.sin(yaw / 2),
    )
    return np.stack(
        [
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        ],
        axis=1,
    )


def _leg_kinematics(robot: RobotModel, q: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Return foot positions (N, 4, 3) and leg Jacobians (N, 4, 3, 3) in the base frame (base at identity)."""
    n = len(q)
    pos = np.empty((n, 4, 3))
    jac = np.empty((n, 4, 3, 3))
    model, data = robot.model, robot.new_data()
    qpin = robot.configuration(np.zeros(3), (1.0, 0.0, 0.0, 0.0), np.zeros(12))
    frames = [robot.foot_frames[leg] for leg in LEGS]
    cols = [robot.v_index[3 * k : 3 * k + 3] for k in range(4)]
    frame = pin.LOCAL_WORLD_ALIGNED
    for i in range(n):  # Pinocchio is per sample; ~8 µs a sample (measured), the algebra below is batched
        qpin[robot.q_index] = q[i]
        pin.computeJointJacobians(model, data, qpin)
        pin.updateFramePlacements(model, data)
        for k, fid in enumerate(frames):
            pos[i, k] = data.oMf[fid].translation
            jac[i, k] = pin.getFrameJacobian(model, data, fid, frame)[:3, cols[k]]
    return pos, jac


def _skew(v: FloatArray) -> FloatArray:
    z = np.zeros(v.shape[:-1])
    x, y, w = v[..., 0], v[..., 1], v[..., 2]
    return np.stack([np.stack([z, -w, y], -1), np.stack([w, z, -x], -1), np.stack([-y, x, z], -1)], -2)


def stance_torques(
    pos: FloatArray, jac: FloatArray, contact: FloatArray, force_b: FloatArray, point_b: FloatArray
) -> FloatArray:
    """Return (N, 12) joint torques −J_legᵀ Δf carrying force ``force_b`` applied at ``point_b`` (base frame)."""
    n = len(pos)
    a = np.zeros((n, 6, 12))
    for k in range(4):
        on = contact[:, k, None, None]
        a[:, :3, 3 * k : 3 * k + 3] = np.eye(3) * on
        a[:, 3:, 3 * k : 3 * k + 3] = _skew(pos[:, k]) * on
    wrench = np.concatenate([-force_b, -np.cross(point_b, force_b)], axis=1)
    f = np.einsum("nij,nj->ni", np.linalg.pinv(a), wrench).reshape(n, 4, 3)
    return np.asarray(-np.einsum("nkji,nkj->nki", jac, f).reshape(n, 12))


def synthetic_residual_run(
    payload: PayloadInfo | str, options: SyntheticOptions | None = None, robot: RobotModel | None = None
) -> Run:
    """Return a residual Run (q, dq, tau_cmd, est_*, imu_*, contact_*, a_act, res) for one payload condition."""
    opts = options or SyntheticOptions()
    pay = paper_payload(payload) if isinstance(payload, str) else payload
    if pay.mass_kg is None or pay.offset_m is None:
        raise ConfigError(f"payload {pay.label!r} needs mass_kg and offset_m for the synthetic residual")
    robot = robot or load_robot()
    rng = np.random.default_rng(opts.seed)
    dt = 1.0 / opts.rate_hz
    n = int(opts.duration_s * opts.rate_hz)
    t = np.arange(n) * dt
    cmd = _commands(n, dt, rng)
    speed = np.linalg.norm(cmd[:, :2], axis=1) + 0.3 * np.abs(cmd[:, 2])
    m, r = float(pay.mass_kg), np.asarray(pay.offset_m, dtype=np.float64)
    phase = 2 * np.pi * opts.gait_hz * t[:, None] + np.array([0.0, np.pi, np.pi, 0.0])  # FR, FL, RR, RL
    s = np.sin(phase)
    contact = (s > -0.2).astype(np.float64)
    lift = np.maximum(0.0, -s)
    sag = 0.004 * m  # heavier payload -> deeper stance
    q = np.empty((n, 12))
    side = np.array([-1.0, 1.0, -1.0, 1.0])
    q[:, 0::3] = side * (0.04 + 0.05 * cmd[:, 1:2] * side) + 0.02 * np.cos(phase)
    q[:, 1::3] = 0.75 + sag + (0.15 + 0.25 * speed[:, None]) * np.cos(phase) * 0.5 + 0.25 * lift
    q[:, 2::3] = -1.45 - 1.5 * sag - 0.45 * lift
    q += rng.normal(0.0, 0.002, q.shape)
    dq: FloatArray = np.asarray(np.gradient(q, dt, axis=0))
    roll = 0.015 * np.sin(4 * np.pi * opts.gait_hz * t) - 0.4 * m * r[1] / 15.0
    pitch = 0.01 * np.cos(4 * np.pi * opts.gait_hz * t) + 0.4 * m * r[0] / 15.0
    yaw = np.cumsum(cmd[:, 2]) * dt
    quat = _rpy_to_quat(roll, pitch, yaw)
    rot = quat_to_matrix(quat)
    v_body = np.column_stack([cmd[:, 0], cmd[:, 1], 0.02 * np.sin(4 * np.pi * opts.gait_hz * t)])
    v_body += rng.normal(0.0, 0.01, v_body.shape)
    v_world = np.einsum("nij,nj->ni", rot, v_body)
    w_body = np.column_stack([np.gradient(roll, dt), np.gradient(pitch, dt), cmd[:, 2]])
    acc_world: FloatArray = np.asarray(np.gradient(v_world, dt, axis=0))
    pos, jac = _leg_kinematics(robot, q)
    g_world = np.array([0.0, 0.0, -GRAVITY])
    rot_t = np.transpose(rot, (0, 2, 1))
    f_nominal = np.einsum("nij,j->ni", rot_t, robot.total_mass * g_world)
    tau_stance = stance_torques(pos, jac, contact, f_nominal, np.zeros((n, 3)))
    pd_term = 2.0 * np.repeat(lift, 3, axis=1) * np.tile([0.2, 1.0, -1.0], 4) + rng.normal(0.0, 0.3, (n, 12))
    tau_cmd = tau_stance + pd_term
    f_payload = np.einsum("nij,nj->ni", rot_t, m * (g_world - acc_world))
    y = stance_torques(pos, jac, contact, f_payload, np.broadcast_to(r, (n, 3)))
    y += 0.3 * np.tanh(dq / 0.2) + 0.02 * dq + rng.normal(0.0, opts.noise_nm, (n, 12))
    gyro = w_body + rng.normal(0.0, 0.005, w_body.shape)
    spec_force = np.einsum("nij,nj->ni", rot_t, acc_world - g_world)
    values: dict[str, FloatArray] = {}
    for prefix, arr in (
        ("q", q),
        ("dq", dq),
        ("tau_cmd", tau_cmd),
        ("a_act", tau_cmd + y),
        ("res", y),
        ("est_linvel", v_world),
        ("est_quat", quat),
        ("est_angvel", w_body),
        ("imu_quat", quat),
        ("imu_gyro", gyro),
        ("imu_acc", spec_force),
        ("cmd", np.column_stack([cmd[:, 0], cmd[:, 1], np.zeros(n), np.zeros(n), np.zeros(n), cmd[:, 2]])),
    ):
        values.update({c: arr[:, i] for i, c in enumerate(columns(prefix, JOINT_NAMES))})
    values.update({f"contact_{leg}": contact[:, k] for k, leg in enumerate(LEGS)})
    meta = RunMeta(robot=robot.info(), payload=pay, sample_rate_hz=opts.rate_hz, terrain="flat (synthetic)")
    meta.stages.append(
        StageInfo(
            "synthetic",
            {
                "duration_s": opts.duration_s,
                "rate_hz": opts.rate_hz,
                "gait_hz": opts.gait_hz,
                "noise_nm": opts.noise_nm,
                "seed": opts.seed,
            },
        )
    )
    meta.notes.append("synthetic residual: payload weight/inertia carried by stance feet + joint friction + noise")
    return make_run(np.round(t * 1e9).astype(np.int64), values, meta)
