"""Convex model-predictive control of the stance forces over the gait schedule (after Di Carlo et al. 2018).

The base is a single rigid body with the controller's nominal mass and stand-pose inertia. Its state
x = (roll, pitch, yaw, p, ω_world, v) evolves, linearised about the current yaw, as
    Θ̇ = R_z(ψ)ᵀ ω,  ṗ = v,  ω̇ = I_w⁻¹ Σ r_i × f_i,  v̇ = Σ f_i / m + g
and is discretised with forward Euler over ``horizon`` steps of ``dt`` (10 x 30 ms by default). Only the legs that
the trot schedule puts in stance at a step get force variables there, so the condensed QP has 3·Σ n_stance
variables (60 in a trot, 120 standing), the friction pyramid and normal-force bounds as inequalities, and is solved
densely with quadprog once per ``dt`` (the controller holds the first step's forces in between). quadprog needs no
warm start: the problem is rebuilt every solve (new foot positions, new schedule) and a dense Goldfarb-Idnani solve
of 60-120 variables takes about a millisecond, which at one solve per 15 control ticks is a small share of the loop.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from rina_logs.replay.twin.force_qp import friction_constraints, solve_dense_qp
from rina_logs.replay.twin.task_kernels import mpc_condense_kernel, mpc_schedule_kernel

if TYPE_CHECKING:
    from rina_logs.replay.twin.controller import ControllerObs
    from rina_logs.replay.twin.gait import TrotScheduler

Mat = npt.NDArray[np.float64]
NX = 12
# Di Carlo et al. 2018's weights for the MIT Mini Cheetah: soft roll/pitch, strong yaw and height.
DEFAULT_WEIGHTS = (0.25, 0.25, 10.0, 2.0, 2.0, 50.0, 0.0, 0.0, 0.3, 0.2, 0.2, 0.1)
# Force regularisation of ConvexMPC when none is given: at 1e-6 a standing plan's first step carries mg within
# 0.1 % (tests/twin/test_go1_preset.py). It makes the plan stiff: state errors cost far more than forces.
DEFAULT_ALPHA = 1e-6
# The real controller's regularisation: Cheetah-Software's ConvexMPCLocomotion uses alpha = 4e-5 with these weights
# for the 9 kg Mini Cheetah (Katz et al. 2019). Forces scale with the mass and the cost is quadratic in them, so the
# same balance of force effort against state error on a robot of mass m is 4e-5 (9 / m)²: 2.0e-5 for the Go1's
# 12.7 kg. With it the last steps of a horizon carry little force and the first step a little more than mg
# (standing: 106 %), as in the real controller; only the first step is ever applied.
CHEETAH_ALPHA, CHEETAH_MASS = 4e-5, 9.0


def mass_scaled_alpha(mass: float) -> float:
    """Return Cheetah-Software's MPC force regularisation scaled to a robot of ``mass`` kg: 4e-5 (9 / mass)²."""
    return CHEETAH_ALPHA * (CHEETAH_MASS / float(mass)) ** 2


@dataclass(frozen=True)
class MPCProblem:
    """One solve's inputs: current state, reference, stance schedule and foot positions relative to the CoM."""

    x0: Mat  # (12,) roll, pitch, yaw, p (world), ω (world), v (world)
    x_ref: Mat  # (N, 12) reference at steps 1..N
    stance: npt.NDArray[np.bool_]  # (N, 4) legs in stance at each step
    r_feet: Mat  # (N, 4, 3) foot position minus CoM, world frame, at each step
    wrench: Mat | None = None  # (6,) known external force and moment about the CoM on the base, world frame


def skew(v: Mat) -> Mat:
    """Return the cross-product matrix [v]x of a 3-vector."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


class ConvexMPC:
    """Plans the stance reaction forces over a horizon of the gait schedule by one condensed QP."""

    def __init__(
        self,
        mass: float,
        inertia_body: Mat,
        *,
        horizon: int = 10,
        dt: float = 0.03,
        weights: tuple[float, ...] = DEFAULT_WEIGHTS,
        alpha: float = DEFAULT_ALPHA,
        mu: float = 0.4,
        fz_max: float = 200.0,
        gravity: float = 9.81,
    ) -> None:
        if horizon < 1 or not dt > 0 or mass <= 0 or len(weights) != NX:
            raise ValueError("ConvexMPC needs horizon >= 1, dt > 0, mass > 0 and 12 weights")
        self.mass, self.inertia_body = float(mass), np.asarray(inertia_body, dtype=float)
        self.horizon, self.dt = int(horizon), float(dt)
        self.q_diag = np.tile(np.asarray(weights, dtype=float), self.horizon)
        self.alpha, self.mu, self.fz_max, self.gravity = float(alpha), float(mu), float(fz_max), float(gravity)
        self.solves = 0
        self.reference = False  # True: condense with the numpy loops below instead of the compiled kernel

    def _dynamics(self, yaw: float) -> tuple[Mat, Mat]:
        """Return the discrete A (12, 12) and affine term c (12,) linearised about ``yaw``."""
        c, s = math.cos(yaw), math.sin(yaw)
        rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        a = np.eye(NX)
        a[0:3, 6:9] = rz.T * self.dt
        a[3:6, 9:12] = np.eye(3) * self.dt
        aff = np.zeros(NX)
        aff[11] = -self.gravity * self.dt
        return a, aff

    def solve(self, prob: MPCProblem) -> Mat:
        """Return the planned reaction forces (N, 4, 3), world frame, zero for legs in swing."""
        n_steps = self.horizon
        yaw = float(prob.x0[2])
        a, aff = self._dynamics(yaw)
        c, s = math.cos(yaw), math.sin(yaw)
        rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        i_world_inv = np.linalg.inv(rz @ self.inertia_body @ rz.T)
        if prob.wrench is not None:  # a known disturbance, held over the horizon
            aff = aff.copy()
            aff[6:9] += i_world_inv @ prob.wrench[3:] * self.dt
            aff[9:12] += prob.wrench[:3] * (self.dt / self.mass)
        counts = prob.stance.sum(axis=1)
        offsets = np.concatenate([[0], np.cumsum(3 * counts)])
        n_var = int(offsets[-1])
        forces = np.zeros((n_steps, 4, 3))
        if n_var == 0:
            return forces
        if self.reference:
            gamma, free = self._condense(a, aff, i_world_inv, prob, counts, offsets)
        else:
            gamma, free = mpc_condense_kernel(
                a, aff, i_world_inv, prob.x0.astype(float), prob.stance, prob.r_feet, self.dt, self.mass,
                offsets.astype(np.int64),
            )  # fmt: skip
        gq = gamma.T * self.q_diag
        hess = gq @ gamma
        hess.flat[:: n_var + 1] += self.alpha
        grad = gq @ (free - prob.x_ref).reshape(-1)
        c_fr, d_fr = friction_constraints(n_var // 3, self.mu, 0.0, self.fz_max)
        u = solve_dense_qp(hess, grad, c_fr, d_fr)
        self.solves += 1
        if u is None:  # the pyramid with 0 <= fz <= fz_max always holds u = 0; kept as a safe fallback
            u = np.zeros(n_var)
            u[2::3] = self.mass * self.gravity / max(1, int(counts[0]))
        for j in range(n_steps):
            legs = np.flatnonzero(prob.stance[j])
            forces[j, legs] = u[offsets[j] : offsets[j + 1]].reshape(-1, 3)
        return forces

    def _condense(
        self,
        a: Mat,
        aff: Mat,
        i_world_inv: Mat,
        prob: MPCProblem,
        counts: npt.NDArray[np.int64],
        offsets: npt.NDArray[np.int64],
    ) -> tuple[Mat, Mat]:
        """Return (Γ, free) with x_1..x_N = Γ u + free: the reference (numpy) of ``mpc_condense_kernel``."""
        n_steps, n_var = self.horizon, int(offsets[-1])
        powers = [np.eye(NX)]
        for _ in range(n_steps):
            powers.append(a @ powers[-1])
        # B_j: the force inputs of step j (stance legs only) -> state increment
        b_steps = []
        for j in range(n_steps):
            legs = np.flatnonzero(prob.stance[j])
            b = np.zeros((NX, 3 * len(legs)))
            for col, leg in enumerate(legs):
                b[6:9, 3 * col : 3 * col + 3] = i_world_inv @ skew(prob.r_feet[j, leg]) * self.dt
                b[9:12, 3 * col : 3 * col + 3] = np.eye(3) * (self.dt / self.mass)
            b_steps.append(b)
        gamma = np.zeros((NX * n_steps, n_var))
        free = np.empty((n_steps, NX))
        x = prob.x0.astype(float)
        for k in range(n_steps):  # x_{k+1} = A x_k + B_k u_k + c
            x = a @ x + aff
            free[k] = x
            for j in range(k + 1):
                if counts[j]:
                    gamma[NX * k : NX * k + NX, offsets[j] : offsets[j + 1]] = powers[k - j] @ b_steps[j]
        return gamma, free


def mpc_problem(
    rot: Mat,
    com: Mat,
    obs: ControllerObs,
    cmd: tuple[float, float, float],
    v_cmd_world: Mat,
    yaw_target: float,
    z_target: float,
    feet: Mat,
    stance_now: npt.NDArray[np.bool_],
    gait: TrotScheduler,
    t_block: float,
    t_gait: float,
    hips: Mat,
    ground: float,
    horizon: int,
    dt: float,
    wrench: Mat | None = None,
    reference: bool = False,
) -> MPCProblem:
    """Return the MPC problem from the current state, the commanded velocity and the trot schedule ahead.

    ``reference``: the schedule and foot positions by the numpy loop instead of ``mpc_schedule_kernel``.

    The xy reference starts at the measured CoM each solve (no integral action on velocity); yaw follows the
    controller's integrated yaw target, height its height target. Feet in stance now keep their positions; a
    foot that touches down inside the horizon is put under its hip, half a stance ahead of it.
    """
    yaw = math.atan2(rot[1, 0], rot[0, 0])
    roll = math.atan2(rot[2, 1], rot[2, 2])
    pitch = -math.asin(max(-1.0, min(1.0, float(rot[2, 0]))))
    omega_world = rot @ np.asarray(obs.base_angvel_body, dtype=float)
    x0 = np.concatenate([[roll, pitch, yaw], com, omega_world, np.asarray(obs.base_linvel_world, dtype=float)])
    steps = np.arange(1, horizon + 1) * dt
    v_ref = np.array([v_cmd_world[0], v_cmd_world[1], 0.0])
    x_ref = np.zeros((horizon, NX))
    x_ref[:, 2] = yaw_target + cmd[2] * steps
    x_ref[:, 3:6] = com + np.outer(steps, v_ref)
    x_ref[:, 5] = z_target + (com[2] - float(obs.base_pos[2]))
    x_ref[:, 8] = cmd[2]
    x_ref[:, 9:12] = v_ref
    t_mid = np.asarray(t_block + (np.arange(horizon) + 0.5) * dt, dtype=np.float64)
    if not reference:
        stance, r_feet = mpc_schedule_kernel(
            com, v_ref, feet, stance_now, hips, yaw, ground, t_mid, t_gait, gait.period, gait.duty,
            np.asarray(gait.offsets, dtype=float), gait.stance_time,
        )  # fmt: skip
        return MPCProblem(x0=x0, x_ref=x_ref, stance=stance, r_feet=r_feet, wrench=wrench)
    stance = np.empty((horizon, 4), dtype=bool)
    r_feet = np.empty((horizon, 4, 3))
    c, s = math.cos(yaw), math.sin(yaw)
    rz2 = np.array([[c, -s], [s, c]])
    for j in range(horizon):
        stance[j] = gait.state(float(t_mid[j])).stance
        com_j = com + v_ref * (t_mid[j] - t_gait)
        for leg in range(4):
            if stance_now[leg] and stance[j, leg]:
                foot = feet[leg]
            else:
                hip = com_j[:2] + rz2 @ hips[leg] + v_ref[:2] * (0.5 * gait.stance_time)
                foot = np.array([hip[0], hip[1], ground])
            r_feet[j, leg] = foot - com_j
    return MPCProblem(x0=x0, x_ref=x_ref, stance=stance, r_feet=r_feet, wrench=wrench)
