"""The run-time parts of a twin preset: plant additions, the joint drive (1 kHz PD, torque-speed limit), the estimate.

Kept out of sim.py so the loop stays readable; each part is a no-op for a preset that does not ask for it (legacy).
"""

from __future__ import annotations

import math

import numpy as np

from rina_logs._optional import requires_extra
from rina_logs.jit import kernel
from rina_logs.replay.twin.effects import PlantIndex
from rina_logs.replay.twin.presets import EstimateError, TwinPreset

with requires_extra("twin"):
    import mujoco


def apply_plant_preset(model: mujoco.MjModel, index: PlantIndex, preset: TwinPreset) -> None:
    """Add the preset's joint armature, Coulomb and viscous friction to the plant's joints (on top of any effects)."""
    arm = np.tile(np.asarray(preset.armature, dtype=float), 4)
    model.dof_armature[index.dofadr] += arm
    model.dof_frictionloss[index.dofadr] += preset.coulomb
    model.dof_damping[index.dofadr] += preset.viscous


class JointDrive:
    """Motor torque at each physics step: feed-forward + joint PD on the controller's targets, then torque-speed limit.

    The PD runs at the physics rate (1 kHz) on targets that the controller sets at 500 Hz. The limit is the usual
    DC-motor envelope: full torque up to ``full_torque_speed`` of the no-load speed, then falling linearly to zero at
    the no-load speed, when the motor drives the joint (torque and speed of the same sign); braking is not limited.
    """

    def __init__(self, preset: TwinPreset, tau_max: np.ndarray) -> None:
        self.kp, self.kd = float(preset.joint_kp), float(preset.joint_kd)
        self.tau_max = np.asarray(tau_max, dtype=float)
        self.w_max = None if preset.no_load_speed is None else np.tile(np.asarray(preset.no_load_speed, float), 4)
        self.knee = float(preset.full_torque_speed)
        self._inv_span = 1.0 / (1.0 - self.knee)
        self.active = self.kp > 0 or self.kd > 0 or self.w_max is not None
        self._zeros = np.zeros(len(self.tau_max))

    def torque(
        self, tau_ff: np.ndarray, q: np.ndarray, dq: np.ndarray, q_des: np.ndarray | None, dq_des: np.ndarray | None
    ) -> np.ndarray:
        """Return the joint torques (12,) for this physics step (one compiled call: the same operations per joint)."""
        zeros = self._zeros
        pd = bool(self.kp or self.kd)
        if q_des is None or dq_des is None:
            q_des, dq_des, pd = zeros, zeros, False
        return _drive_torque(
            tau_ff, q, dq, q_des, dq_des, pd, self.kp, self.kd,
            zeros if self.w_max is None else self.w_max, self.w_max is not None, self.tau_max, self._inv_span,
        )  # fmt: skip


@kernel
def _drive_torque(
    tau_ff: np.ndarray,
    q: np.ndarray,
    dq: np.ndarray,
    q_des: np.ndarray,
    dq_des: np.ndarray,
    pd: bool,
    kp: float,
    kd: float,
    w_max: np.ndarray,
    limited: bool,
    tau_max: np.ndarray,
    inv_span: float,
) -> np.ndarray:
    """Return feed-forward + joint PD, clipped to the torque-speed envelope (see :class:`JointDrive`)."""
    n = tau_ff.shape[0]
    tau = np.empty(n)
    for i in range(n):
        t = tau_ff[i]
        if pd:
            t += kp * (q_des[i] - q[i]) + kd * (dq_des[i] - dq[i])
        if limited:
            frac = min(max((1.0 - abs(dq[i]) / w_max[i]) * inv_span, 0.0), 1.0)
            lim = tau_max[i] * frac if t * dq[i] > 0 else tau_max[i]
            t = min(max(t, -lim), lim)
        tau[i] = t
    return tau


class EstimatedState:
    """The robot's base-velocity and heading estimate: the truth with lag, correlated noise and yaw drift."""

    def __init__(self, spec: EstimateError, dt: float, n: int, rng: np.random.Generator) -> None:
        self.spec, self.dt = spec, float(dt)
        self.lag = max(0, round(spec.lag_s / dt))
        self._hist = np.zeros((self.lag + 1, 3))
        self._k = 0
        a = math.exp(-dt / spec.tau_s) if spec.tau_s > 0 else 0.0
        sig = np.array([spec.sigma, spec.sigma, spec.sigma_z])
        white = rng.normal(0.0, 1.0, (n, 3)) * sig * math.sqrt(1.0 - a * a)
        noise = np.empty((n, 3))
        state = rng.normal(0.0, 1.0, 3) * sig  # start in the stationary distribution
        for k in range(n):  # AR(1): x_k = a x_{k-1} + sqrt(1 - a²) σ w_k
            state = a * state + white[k]
            noise[k] = state
        self.noise = noise

    def estimate(self, k: int, t: float, quat: np.ndarray, linvel_world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Return the estimated (quaternion wxyz, world linear velocity) at control step ``k``."""
        if self._k == 0:
            self._hist[:] = linvel_world
        self._hist[self._k % (self.lag + 1)] = linvel_world
        self._k += 1
        lagged = self._hist[self._k % (self.lag + 1)] if self.lag else linvel_world
        psi = self.spec.yaw_drift * t
        if psi == 0.0:
            return quat, lagged + self.noise[k]
        c, s = math.cos(psi), math.sin(psi)
        dq = np.array([math.cos(psi / 2), 0.0, 0.0, math.sin(psi / 2)])
        out = np.empty(4)
        mujoco.mju_mulQuat(out, dq, quat)  # world-frame yaw rotation of the estimated heading
        v = np.array([c * lagged[0] - s * lagged[1], s * lagged[0] + c * lagged[1], lagged[2]])
        return out, v + self.noise[k]
