"""The base wrench that explains r: what a load fixed to the trunk (a payload) looks like in the residual.

A payload rigidly fixed to the trunk adds the generalized force ``τ_pl = [w; 0]`` with
``w = [F; c × F]``, ``F = m (a_c − g)`` in the base frame (the force the trunk exerts on it), so
``M v̇ + h + τ_pl = Sᵀ τ + J_cᵀ f`` and ``r = P (M v̇ + h − Sᵀ τ) = −P [w; 0]``. The base rows of r
are therefore NOT the payload wrench: P mixes base and joint rows (the stance legs take part of the
load). The wrench is recovered from all rows of r by least squares, ``ŵ = argmin ‖r − P [w; 0]‖``,
which for a payload is ``ŵ = −[F; c × F] = [m (g − a); c × m (g − a)]``, its weight-and-inertia
wrench on the robot (tests/dynamics/test_payload_wrench.py checks it against the twin's payload).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from rina_logs.dynamics_batch import stance_projection
from rina_logs.robots.kinematics import LegKinematics

FloatArray = npt.NDArray[np.float64]


def projected_base_basis(kin: LegKinematics, contact: npt.NDArray[np.bool_]) -> FloatArray:
    """Return ``P [I₆; 0]`` (N, nv, 6): what each unit base wrench becomes after projecting out stance forces."""
    n, nv = kin.foot_pos.shape[0], kin.nv
    units = np.zeros((n, nv, 6))
    units[:, np.arange(6), np.arange(6)] = 1.0
    return units - stance_projection(kin, contact, units)


def base_wrench_from_residual(kin: LegKinematics, contact: npt.NDArray[np.bool_], rfree: FloatArray) -> FloatArray:
    """Return the wrench ŵ (N, 6; force, moment about the base origin; base frame) a trunk-fixed load exerts.

    The least-squares ``ŵ`` with ``r ≈ P [ŵ; 0]``; for a payload ``[m (g − a); c × m (g − a)]``.
    ``rfree`` is r (N, nv) in Pinocchio's v order.
    """
    basis = projected_base_basis(kin, contact)  # (N, nv, 6)
    bt = np.swapaxes(basis, -1, -2)
    w = np.linalg.solve(bt @ basis, bt @ rfree[..., None])[..., 0]
    return np.asarray(w, dtype=np.float64)
