"""Per-sample dynamics for diagnosis: the contact-free residual r, its projector P and inertial regressors.

For every sample, Pinocchio gives the joint-torque regressor ``Y(q, v, v̇)`` (``M v̇ + h = Y π`` over the
10 inertial parameters of every body) and the stance-foot Jacobians ``J_c``. With
``P = I − J_cᵀ (J_c J_cᵀ)⁺ J_c`` the residual ``r = P (Y π_nom − Sᵀ τ_cmd)`` holds no contact force, and an
effect that adds the generalized force ``e`` to the model side shows up as ``r = −P e``: every effect in
:mod:`rina_logs.diagnose.effects` is fitted as ``r ≈ P Φ θ`` with the same per-sample P.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from rina_logs.diagnose.motion import Motion
from rina_logs.errors import ModelError
from rina_logs.robots.mjcf import parse_mjcf
from rina_logs.robots.model import RobotModel
from rina_logs.run import LEGS, PayloadInfo

FloatArray = npt.NDArray[np.float64]
RCOND = 1e-9  # relative singular-value cut-off of the stance projector (two diagonal feet are rank-deficient)


@dataclass
class DynamicsTerms:
    """Everything the effect regressors need, over the valid samples of one Motion (Pinocchio v order)."""

    robot: RobotModel
    motion: Motion  # restricted to the valid samples
    tau_nominal: FloatArray  # (N, nv) M v̇ + h of the nominal model
    projector: FloatArray  # (N, nv, nv) P
    regressor_trunk: FloatArray  # (N, nv, 10) Y columns of the trunk (free-flyer) body
    regressor_links: FloatArray  # (N, nv, 12, 4) Y columns (m, m·c) of each leg link, our joint order
    residual: FloatArray  # (N, nv) r = P (M v̇ + h − Sᵀ τ_cmd)
    history_t: FloatArray  # (M,) every sample's time, for signals shifted in time (command delay)
    history_tau_cmd: FloatArray  # (M, 12)
    command_shift_s: float = 0.0  # the nominal motor applies τ_cmd(t − shift): dt/2 for a zero-order hold

    def __len__(self) -> int:
        return len(self.tau_nominal)

    def joint_torques(self, tau: FloatArray) -> FloatArray:
        """Return Sᵀ τ (N, nv): joint torques (N, 12, our order) placed on Pinocchio's joint rows."""
        out = np.zeros((*tau.shape[:-1], self.robot.model.nv))
        out[..., self.robot.v_index] = tau
        return out

    def delayed_tau_cmd(self, delay_s: float) -> FloatArray:
        """Return τ_cmd(t − shift − delay) (N, 12) at the kept samples, interpolated (held at the ends)."""
        t = self.motion.t - self.command_shift_s - delay_s
        good = np.all(np.isfinite(self.history_tau_cmd), axis=1)
        ht, htau = self.history_t[good], self.history_tau_cmd[good]
        return np.stack([np.interp(t, ht, htau[:, j]) for j in range(htau.shape[1])], axis=1)

    def applied_tau_cmd(self) -> FloatArray:
        """Return the command the nominal motors apply at the kept samples, τ_cmd(t − shift) (N, 12)."""
        return self.delayed_tau_cmd(0.0) if self.command_shift_s else self.motion.tau_cmd

    def project(self, generalized: FloatArray) -> FloatArray:
        """Return P Φ for generalized forces Φ of shape (N, nv) or (N, nv, p)."""
        if generalized.ndim == 2:
            return np.asarray(np.matmul(self.projector, generalized[..., None])[..., 0], dtype=np.float64)
        return np.asarray(np.matmul(self.projector, generalized), dtype=np.float64)


def with_declared_payload(robot: RobotModel, payload: PayloadInfo) -> RobotModel:
    """Return the robot with the Run's declared payload added to the trunk as a point mass (itself if none)."""
    if not payload.declared or not payload.mass_kg:
        return robot
    offset = np.asarray(payload.offset_m if payload.offset_m is not None else (0.0, 0.0, 0.0), dtype=np.float64)
    model = robot.model.copy()
    model.inertias[1] = model.inertias[1] + pin.Inertia(float(payload.mass_kg), offset, np.zeros((3, 3)))
    return dataclasses.replace(robot, model=model, total_mass=robot.total_mass + float(payload.mass_kg))


def foot_radius(robot: RobotModel, default: float = 0.0) -> float:
    """Return the radius of the MJCF sphere geom named ``FR_foot`` (contact point below the foot site), else default."""
    if robot.path.suffix.lower() not in {".xml", ".mjcf"}:
        return default
    root = parse_mjcf(robot.path)
    for geom in root.iter("geom"):
        if geom.get("name") == f"{LEGS[0]}_foot" and geom.get("type") == "sphere":
            return float(str(geom.get("size", "0")).split()[0])
    return default


def pin_configurations(robot: RobotModel, motion: Motion) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Return Pinocchio (q, v, v̇) stacks (N, nq), (N, nv), (N, nv) for a Motion."""
    n = len(motion)
    model = robot.model
    q = np.tile(pin.neutral(model), (n, 1))
    q[:, :3] = motion.base_pos
    quat = motion.base_quat / np.linalg.norm(motion.base_quat, axis=1, keepdims=True)
    q[:, 3:7] = quat[:, [1, 2, 3, 0]]  # Pinocchio stores (x, y, z, w)
    q[:, robot.q_index] = motion.q
    v = np.zeros((n, model.nv))
    v[:, :3], v[:, 3:6] = motion.base_linvel, motion.base_angvel
    v[:, robot.v_index] = motion.dq
    a = np.zeros((n, model.nv))
    a[:, :3], a[:, 3:6] = motion.base_linacc, motion.base_angacc
    a[:, robot.v_index] = motion.ddq
    return q, v, a


def link_joint_ids(robot: RobotModel) -> list[int]:
    """Return the Pinocchio joint id of each of our joints (the body it moves is that joint's link)."""
    names = list(robot.model.names)
    ids = []
    for i, j in enumerate(robot.joint_names):
        vidx = int(robot.v_index[i])
        jid = next(k for k in range(1, robot.model.njoints) if robot.model.joints[k].idx_v == vidx)
        if jid >= len(names):
            raise ModelError(f"no Pinocchio joint for {j}", path=robot.path)
        ids.append(jid)
    return ids


def compute_terms(
    robot: RobotModel,
    motion: Motion,
    *,
    contact_offset: float | None = None,
    zero_order_hold: bool = True,
    command_shift_s: float | None = None,
) -> DynamicsTerms:
    """Return the DynamicsTerms of the valid samples of ``motion`` (one Pinocchio pass per sample).

    With ``zero_order_hold`` the command of sample k is taken to act from t_k to t_(k+1), so the
    acceleration at t_k (a centred derivative) sees τ_cmd(t_k − dt/2); the nominal model applies that.
    ``command_shift_s``, when given, replaces that dt/2 (a controller holding each command for a period h
    shorter than the log's sample period acts with a lag of h/2, see :func:`fit_command_shift`).
    """
    keep = np.flatnonzero(motion.valid)
    if keep.size < 20:
        raise ModelError(f"only {keep.size} samples have every signal finite; diagnosis needs at least 20")
    sub = _subset(motion, keep)
    model, data = robot.model, robot.new_data()
    nv, n = model.nv, len(sub)
    rho = foot_radius(robot) if contact_offset is None else contact_offset
    pi_nominal = np.concatenate([model.inertias[k].toDynamicParameters() for k in range(1, model.njoints)])
    link_cols = [np.arange(10 * (k - 1), 10 * (k - 1) + 4) for k in link_joint_ids(robot)]
    q_all, v_all, a_all = pin_configurations(robot, sub)
    tau_nominal = np.empty((n, nv))
    reg_trunk = np.empty((n, nv, 10))
    reg_links = np.empty((n, nv, 12, 4))
    jac = np.zeros((n, 3 * len(LEGS), nv))
    frames = [robot.foot_frames[leg] for leg in LEGS]
    for i in range(n):  # Pinocchio has no batched API; ~15 µs per sample
        y = pin.computeJointTorqueRegressor(model, data, q_all[i], v_all[i], a_all[i])
        tau_nominal[i] = y @ pi_nominal
        reg_trunk[i] = y[:, :10]
        for j, cols in enumerate(link_cols):
            reg_links[i, :, j] = y[:, cols]
        pin.computeJointJacobians(model, data, q_all[i])
        pin.updateFramePlacements(model, data)
        for k, fid in enumerate(frames):
            if sub.contact[i, k]:
                j6 = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
                jac[i, 3 * k : 3 * k + 3] = contact_point_jacobian(j6, rho)
    projector = stance_projector(jac)
    terms = DynamicsTerms(
        robot=robot,
        motion=sub,
        tau_nominal=tau_nominal,
        projector=projector,
        regressor_trunk=reg_trunk,
        regressor_links=reg_links,
        residual=np.zeros((n, nv)),
        history_t=motion.t,
        history_tau_cmd=motion.tau_cmd,
        command_shift_s=0.5 * motion.dt if zero_order_hold else 0.0,
    )
    if command_shift_s is not None:
        terms.command_shift_s = float(command_shift_s)
    terms.residual = nominal_residual(terms, terms.command_shift_s)
    return terms


def nominal_residual(terms: DynamicsTerms, command_shift_s: float) -> FloatArray:
    """Return r = P (M v̇ + h − Sᵀ τ_cmd(t − shift)) (N, nv) of the nominal model for one command lag."""
    shifted = dataclasses.replace(terms, command_shift_s=command_shift_s)
    return shifted.project(terms.tau_nominal - terms.joint_torques(shifted.applied_tau_cmd()))


def fit_command_shift(terms: DynamicsTerms, rows: npt.NDArray[np.bool_], weights: FloatArray) -> float:
    """Return the command lag in [0, dt/2] (s) that minimises the nominal residual Σ w r² over ``rows``.

    A log records one command per sample, but the controller may hold each command for a shorter period h
    (a 500 Hz controller logged at 250 Hz): the motors then apply τ_cmd with a lag of h/2, not dt/2. h is
    not in the log, and a lag error δ leaves δ·dτ/dt in r — in phase with joint velocity, which viscous
    friction would absorb. Between two samples the interpolated command is linear in the lag, so r is too
    and the weighted energy is a parabola in it: its minimiser, clipped to the physical range, is exact.
    A lag beyond dt/2 is left to the ``command_delay`` effect.
    """
    top = 0.5 * float(terms.motion.dt)
    if top <= 0 or not rows.any():
        return top
    r_top = nominal_residual(terms, top)[rows] * np.sqrt(weights)
    slope = nominal_residual(terms, 0.0)[rows] * np.sqrt(weights) - r_top  # r(lag) = r_top + (1 − lag/top) slope
    denom = float(np.sum(slope * slope))
    if denom <= 0:
        return top
    fraction = -float(np.sum(r_top * slope)) / denom  # of the way from dt/2 down to 0
    return top * (1.0 - float(np.clip(fraction, 0.0, 1.0)))


def contact_point_jacobian(frame_jacobian: FloatArray, radius: float) -> FloatArray:
    """Return the (3, nv) Jacobian of the point ``radius`` below a foot frame (world axes) from its 6-D Jacobian."""
    # v_point = v_frame + ω × d with d = (0, 0, −radius): the ground contact of a sphere foot
    skew_d = np.array([[0.0, radius, 0.0], [-radius, 0.0, 0.0], [0.0, 0.0, 0.0]])
    return np.asarray(frame_jacobian[:3] - skew_d @ frame_jacobian[3:], dtype=np.float64)


def stance_projector(jac: FloatArray) -> FloatArray:
    """Return P = I − Jᵀ (J Jᵀ)⁺ J (N, nv, nv) for stacked stance Jacobians (N, m, nv); zero rows are swing feet."""
    gram = np.einsum("nij,nkj->nik", jac, jac)
    inv = np.linalg.pinv(gram, rcond=RCOND, hermitian=True)
    eye = np.eye(jac.shape[2])
    return np.asarray(eye - np.einsum("nji,njk,nkl->nil", jac, inv, jac), dtype=np.float64)


def _subset(motion: Motion, idx: npt.NDArray[np.int64]) -> Motion:
    fields = {k: getattr(motion, k) for k in motion.__dataclass_fields__ if k != "sources"}
    picked = {k: v[idx] for k, v in fields.items()}
    return Motion(**picked, sources=dict(motion.sources))
