"""Physically exact synthetic Runs for testing the diagnosis without a simulator.

A smooth base and joint trajectory (sums of sinusoids, a crawl gait with three or four feet always in stance)
is given; the plant's true dynamics (nominal model plus the chosen effects) fix, per sample, the joint
torques and stance forces that produce it (minimum-norm solve of ``M v̇ + h = Sᵀ τ + J_cᵀ f``). The
commanded torque is what the motors must have been told for that torque to appear (undoing scale, bias
and delay). Everything is exact up to the noise that is added on purpose.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from rina_logs.diagnose.effects import COULOMB_SMOOTHING_RAD_S
from rina_logs.diagnose.regressors import contact_point_jacobian, foot_radius, link_joint_ids
from rina_logs.robots.model import RobotModel, load_robot
from rina_logs.run import JOINT_NAMES, LEGS, Run, RunMeta, make_run

FloatArray = npt.NDArray[np.float64]
STAND = np.tile([0.0, 0.8, -1.6], 4)


@dataclass
class TruePlant:
    """The effects the synthetic plant has (all zero: the nominal model)."""

    payload_mass: float = 0.0
    payload_com: tuple[float, float, float] = (0.0, 0.0, 0.0)
    link_mass: dict[int, float] = field(default_factory=dict)  # joint index -> mass at the link's own COM
    viscous: FloatArray = field(default_factory=lambda: np.zeros(12))
    coulomb: FloatArray = field(default_factory=lambda: np.zeros(12))
    scale: FloatArray = field(default_factory=lambda: np.ones(12))
    bias: FloatArray = field(default_factory=lambda: np.zeros(12))
    stiffness: FloatArray = field(default_factory=lambda: np.zeros(12))
    rest: FloatArray = field(default_factory=lambda: np.zeros(12))
    delay_steps: int = 0


def _trajectory(t: FloatArray, rng: np.random.Generator) -> dict[str, FloatArray]:
    """Return base and joint trajectories with analytic first and second derivatives."""

    def sines(n: int, amp: float, fmin: float, fmax: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        a = rng.uniform(0.5, 1.0, (3, n)) * amp / 3
        w = 2 * np.pi * rng.uniform(fmin, fmax, (3, n))
        ph = rng.uniform(0, 2 * np.pi, (3, n))
        arg = t[:, None, None] * w[None] + ph[None]
        return ((a * np.sin(arg)).sum(1), (a * w * np.cos(arg)).sum(1), (-a * w * w * np.sin(arg)).sum(1))

    pos, vel, acc = sines(3, 0.04, 0.3, 1.5)
    pos[:, 2] += 0.28
    rpy, drpy, ddrpy = sines(3, 0.08, 0.3, 1.5)
    q, dq, ddq = sines(12, 0.3, 0.5, 3.0)
    return {
        "pos": pos,
        "vel": vel,
        "acc": acc,
        "rpy": rpy,
        "drpy": drpy,
        "ddrpy": ddrpy,
        "q": q + STAND,
        "dq": dq,
        "ddq": ddq,
    }


def _rpy_to_body_rates(rpy: FloatArray, drpy: FloatArray, ddrpy: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Return body angular velocity and acceleration (N, 3) of ZYX Euler angles and their derivatives."""

    def omega(r: FloatArray, dr: FloatArray) -> FloatArray:
        roll, pitch = r[:, 0], r[:, 1]
        sr, cr, sp, cp = np.sin(roll), np.cos(roll), np.sin(pitch), np.cos(pitch)
        return np.stack(
            [dr[:, 0] - sp * dr[:, 2], cr * dr[:, 1] + sr * cp * dr[:, 2], -sr * dr[:, 1] + cr * cp * dr[:, 2]], axis=1
        )

    h = 1e-6  # central difference of the analytic map along the trajectory's tangent
    w = omega(rpy, drpy)
    dw = (omega(rpy + h * drpy, drpy + h * ddrpy) - omega(rpy - h * drpy, drpy - h * ddrpy)) / (2 * h)
    return w, dw


def _crawl_contacts(t: FloatArray, period: float = 1.0) -> npt.NDArray[np.bool_]:
    """Return (N, 4) stance flags: one leg at a time swings for a fifth of the period, never two."""
    phase = (t / period) % 1.0
    contact = np.ones((len(t), 4), dtype=bool)
    for k, start in enumerate((0.0, 0.5, 0.25, 0.75)):
        contact[:, k] = ~((phase >= start) & (phase < start + 0.2))
    return contact


def synthetic_run(
    plant: TruePlant | None = None,
    *,
    duration: float = 6.0,
    rate_hz: float = 500.0,
    seed: int = 0,
    accel_noise: float = 0.5,
    robot: RobotModel | None = None,
) -> Run:
    """Return a Run whose residual against the nominal model is exactly the plant's effects plus noise."""
    plant = plant or TruePlant()
    robot = robot or load_robot()
    rng = np.random.default_rng(seed)
    n = int(duration * rate_hz)
    t = np.arange(n) / rate_hz
    tr = _trajectory(t, rng)
    quat = np.array([pin.Quaternion(pin.rpy.rpyToMatrix(*r)).coeffs() for r in tr["rpy"]])  # x y z w
    rot = np.array([pin.rpy.rpyToMatrix(*r) for r in tr["rpy"]])
    angvel, angacc = _rpy_to_body_rates(tr["rpy"], tr["drpy"], tr["ddrpy"])
    v_body = np.einsum("nji,nj->ni", rot, tr["vel"])
    a_spatial = np.einsum("nji,nj->ni", rot, tr["acc"]) - np.cross(angvel, v_body)
    contact = _crawl_contacts(t)
    model = robot.model
    true_model = model.copy()
    if plant.payload_mass > 0:
        true_model.inertias[1] = true_model.inertias[1] + pin.Inertia(
            plant.payload_mass, np.asarray(plant.payload_com), np.zeros((3, 3))
        )
    for j, mass in plant.link_mass.items():
        jid = link_joint_ids(robot)[j]
        old = true_model.inertias[jid]
        true_model.inertias[jid] = old + pin.Inertia(mass, old.lever, np.zeros((3, 3)))
    data = true_model.createData()
    rho = foot_radius(robot)
    tau_joint = np.empty((n, 12))
    for i in range(n):
        qp = pin.neutral(model)
        qp[:3], qp[3:7], qp[robot.q_index] = tr["pos"][i], quat[i], tr["q"][i]
        v = np.zeros(model.nv)
        v[:3], v[3:6], v[robot.v_index] = v_body[i], angvel[i], tr["dq"][i]
        a = np.zeros(model.nv)
        a[:3], a[3:6], a[robot.v_index] = a_spatial[i], angacc[i], tr["ddq"][i]
        tau = pin.rnea(true_model, data, qp, v, a)
        pin.computeJointJacobians(true_model, data, qp)
        pin.updateFramePlacements(true_model, data)
        jc = [
            contact_point_jacobian(
                pin.getFrameJacobian(true_model, data, robot.foot_frames[leg], pin.LOCAL_WORLD_ALIGNED), rho
            )
            for k, leg in enumerate(LEGS)
            if contact[i, k]
        ]
        sel = np.zeros((12, model.nv))
        sel[np.arange(12), robot.v_index] = 1.0
        lhs = np.vstack([sel, *jc]).T  # tau = Sᵀ τ_joint + J_cᵀ f
        sol = np.linalg.lstsq(lhs, tau, rcond=None)[0]
        tau_joint[i] = sol[:12]
    q, dq = tr["q"], tr["dq"]
    passive = -plant.viscous * dq - plant.coulomb * np.tanh(dq / COULOMB_SMOOTHING_RAD_S)
    passive -= plant.stiffness * (q - plant.rest)
    applied = tau_joint - passive
    delayed_cmd = (applied - plant.bias) / plant.scale
    k = plant.delay_steps
    tau_cmd = np.vstack([delayed_cmd[k:], np.repeat(delayed_cmd[-1:], k, axis=0)]) if k else delayed_cmd
    # measurement noise on the accelerations (as from differentiating encoders); the command itself is exact
    ddq_meas = tr["ddq"] + rng.normal(0.0, accel_noise, tr["ddq"].shape)
    angacc_meas = angacc + rng.normal(0.0, 0.2 * accel_noise, angacc.shape)
    acc_meas = tr["acc"] + rng.normal(0.0, 0.2 * accel_noise, tr["acc"].shape)
    values: dict[str, FloatArray] = {}
    for i, name in enumerate(JOINT_NAMES):
        values[f"q_{name}"], values[f"dq_{name}"], values[f"ddq_{name}"] = q[:, i], dq[:, i], ddq_meas[:, i]
        values[f"tau_cmd_{name}"] = tau_cmd[:, i]
    wxyz = quat[:, [3, 0, 1, 2]]
    for ax, axis in enumerate("xyz"):
        values[f"est_pos_{axis}"], values[f"est_linvel_{axis}"] = tr["pos"][:, ax], tr["vel"][:, ax]
        values[f"est_linacc_{axis}"], values[f"est_angvel_{axis}"] = acc_meas[:, ax], angvel[:, ax]
        values[f"est_angacc_{axis}"] = angacc_meas[:, ax]
    for ax, axis in enumerate("wxyz"):
        values[f"est_quat_{axis}"] = wxyz[:, ax]
    for k_leg, leg in enumerate(LEGS):
        values[f"contact_{leg}"] = contact[:, k_leg].astype(np.float64)
    meta = RunMeta(robot=robot.info(), sample_rate_hz=rate_hz, notes=["synthetic (rina_logs.diagnose.synthetic)"])
    return make_run((t * 1e9).astype(np.int64) + 1_000_000_000, values, meta)
