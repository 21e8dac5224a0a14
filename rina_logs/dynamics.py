"""Inverse dynamics of one sample: a_act, stance forces and the contact-free residual r.

Definitions (ARCHITECTURE.md, Physics): with ``τ_id = M(q) v̇ + h(q, v)`` from Pinocchio's RNEA,

- ``f̂``: stance-foot forces (world axes, 3 per stance foot) that best satisfy the 6 unactuated
  base rows ``τ_id[:6] = J_c[:, :6]ᵀ f`` (least squares, minimum norm);
- ``a_act``: joint rows of ``τ_id − J_cᵀ f̂``;
- ``r = P (τ_id − Sᵀ τ_cmd)`` with ``P = I − J_c⁺ J_c``, the part no contact force can explain.

This module holds the per-sample versions (used in the twin's closed loop); the batched
versions over a whole Run live in :mod:`rina_logs.dynamics_batch`.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from rina_logs.robots.model import RobotModel
from rina_logs.run import LEGS

FloatArray = npt.NDArray[np.float64]

#: Damping λ of the minimum-norm least squares ``x = Aᵀ (A Aᵀ + λ I)⁻¹ b``. Exactly rank-deficient
#: directions then contribute nothing (two diagonal stance feet leave the base rows rank 5: no force
#: pair makes a moment about the line through both feet); the same value as the batched version.
DAMPING = 1e-6


def damped_min_norm(a: FloatArray, b: FloatArray) -> FloatArray:
    """Return the damped minimum-norm least-squares solution of ``a x = b``."""
    lam = np.linalg.solve(a @ a.T + DAMPING * np.eye(a.shape[0]), b)
    return np.asarray(a.T @ lam, dtype=np.float64)


def stance_jacobian(robot: RobotModel, data: pin.Data, contact: npt.ArrayLike) -> FloatArray:
    """Return the (3·n_stance, nv) world-aligned linear Jacobian of the stance feet (kinematics already in data)."""
    flags = np.asarray(contact, dtype=bool)
    rows = [
        pin.getFrameJacobian(robot.model, data, robot.foot_frames[leg], pin.LOCAL_WORLD_ALIGNED)[:3]
        for leg, on in zip(LEGS, flags, strict=True)
        if on
    ]
    return np.vstack(rows) if rows else np.zeros((0, robot.model.nv))


def _inverse_dynamics_with_jacobian(
    robot: RobotModel,
    data: pin.Data,
    q_pin: FloatArray,
    v_pin: FloatArray,
    vdot_pin: FloatArray,
    contact: npt.ArrayLike,
) -> tuple[FloatArray, FloatArray]:
    tau_id = np.array(pin.rnea(robot.model, data, q_pin, v_pin, vdot_pin), dtype=np.float64)
    pin.computeJointJacobians(robot.model, data, q_pin)
    pin.updateFramePlacements(robot.model, data)
    return tau_id, stance_jacobian(robot, data, contact)


def stance_forces_sample(tau_id: FloatArray, jac_c: FloatArray, prior: FloatArray | None = None) -> FloatArray:
    """Return the stance forces (3·n_stance,) that best balance the base rows of ``tau_id``.

    The 6 base rows fix only 6 of the 3·n_stance components: without ``prior`` the split between the feet is the
    minimum-norm one; with sensed forces ``prior`` (3·n_stance, world) it is the one nearest to them.
    """
    if jac_c.shape[0] == 0:
        return np.zeros(0)
    a = jac_c[:, :6].T
    if prior is None:
        return damped_min_norm(a, tau_id[:6])
    f0 = np.asarray(prior, dtype=np.float64)
    return np.asarray(f0 + damped_min_norm(a, tau_id[:6] - a @ f0), dtype=np.float64)


def actual_torque_sample(
    robot: RobotModel,
    data: pin.Data,
    q_pin: FloatArray,
    v_pin: FloatArray,
    vdot_pin: FloatArray,
    contact: npt.ArrayLike,
    foot_force: npt.ArrayLike | None = None,
) -> FloatArray:
    """Return a_act (12,) in our joint order: joint rows of ``M v̇ + h − J_cᵀ f̂`` for one sample.

    ``q_pin``, ``v_pin``, ``vdot_pin`` follow Pinocchio's free-flyer convention (base twist in the
    base frame, quaternion x, y, z, w); ``contact`` is 4 flags in LEGS order (FR, FL, RR, RL).
    With no foot in stance ``f̂ = 0`` and a_act is the joint rows of ``M v̇ + h``. ``foot_force``
    (4 sensed normal forces, N, level ground) settles how the load splits between stance feet.
    """
    tau_id, jac_c = _inverse_dynamics_with_jacobian(robot, data, q_pin, v_pin, vdot_pin, contact)
    prior = None
    if foot_force is not None:
        flags = np.asarray(contact, dtype=bool)
        normal = np.asarray(foot_force, dtype=np.float64)[flags]
        prior = np.column_stack([np.zeros_like(normal), np.zeros_like(normal), normal]).reshape(-1)
    forces = stance_forces_sample(tau_id, jac_c, prior)
    full = tau_id - jac_c.T @ forces if forces.size else tau_id
    return full[robot.v_index]


def contact_free_residual_sample(
    robot: RobotModel,
    data: pin.Data,
    q_pin: FloatArray,
    v_pin: FloatArray,
    vdot_pin: FloatArray,
    contact: npt.ArrayLike,
    tau_cmd: FloatArray,
) -> FloatArray:
    """Return r = P (M v̇ + h − Sᵀ τ_cmd) (nv,) for one sample; P projects out every stance-force direction."""
    tau_id, jac_c = _inverse_dynamics_with_jacobian(robot, data, q_pin, v_pin, vdot_pin, contact)
    excess = tau_id.copy()
    excess[robot.v_index] -= np.asarray(tau_cmd, dtype=np.float64)
    if jac_c.shape[0] == 0:
        return excess
    w = np.linalg.solve(jac_c @ jac_c.T + DAMPING * np.eye(jac_c.shape[0]), jac_c @ excess)
    return np.asarray(excess - jac_c.T @ w, dtype=np.float64)
