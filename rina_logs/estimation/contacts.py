"""Contact flags per foot: hysteresis on measured foot force, on force estimated from torques, or on foot height."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]

#: Which signal the contact flags came from (recorded in the Run's estimate stage).
SOURCES = ("foot_force", "torque", "kinematics")


def hysteresis(signal: FloatArray, on: float, off: float, *, start: bool | None = None) -> BoolArray:
    """Return flags that switch on when ``signal`` rises above ``on`` and off when it falls below ``off``.

    Works column-wise on (N, k) arrays without a Python loop: each sample takes the state of the
    latest threshold crossing at or before it. Before the first crossing the flag is ``start``,
    or, when None, whether the signal is nearer ``on`` than ``off``.
    """
    x = np.asarray(signal, dtype=np.float64)
    event = np.where(x > on, 1, np.where(x < off, -1, 0))
    n = x.shape[0]
    idx = np.where(event != 0, np.arange(n)[:, None], -1)
    last = np.maximum.accumulate(idx, axis=0)
    state = np.take_along_axis(event, np.maximum(last, 0), axis=0) > 0
    initial = (x[0] >= 0.5 * (on + off)) if start is None else np.full(x.shape[1:], start)
    return np.where(last >= 0, state, initial)


def force_from_torque(tau: FloatArray, tau_model: FloatArray, leg_jac: FloatArray, rot: FloatArray) -> FloatArray:
    """Return the vertical ground force (N, 4) each leg's torques imply: ``f = −J⁻ᵀ (τ − τ_model)`` rotated to world.

    ``tau`` and ``tau_model`` are (N, 4, 3) per leg: the joint torques, and the joint rows of the
    robot's inverse dynamics with no foot force (``M v̇ + h``: gravity alone for a static estimate,
    or gravity plus the leg's inertial and velocity terms, which a swinging leg needs — without
    them a swing leg's own acceleration reads as a ground force). ``leg_jac`` (N, 4, 3, 3):
    base-frame foot Jacobians of the leg joints, ``rot`` (N, 3, 3) world-from-base. A singular
    (straight) leg gets a damped least-squares force instead of an infinite one.
    """
    rhs = -(tau - tau_model)[..., None]
    # damped least squares of Jᵀ f = rhs: (J Jᵀ + λ I) f = J rhs; λ only matters at a singular (straight) leg
    gram = leg_jac @ np.swapaxes(leg_jac, -1, -2) + 1e-8 * np.eye(3)
    f_base = np.linalg.solve(gram, leg_jac @ rhs)[..., 0]
    return np.asarray(np.einsum("nj,nlj->nl", rot[:, 2, :], f_base), dtype=np.float64)


def height_signal(foot_rel_world: FloatArray) -> FloatArray:
    """Return each foot's height above the lowest foot (N, 4), from world-rotated leg kinematics."""
    z = foot_rel_world[..., 2]
    return np.asarray(z - z.min(axis=1, keepdims=True), dtype=np.float64)
