"""The dynamics stage: an estimated Run in, the same Run with a_act, f̂, y (res_*) and r (rfree_*) out."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from rina_logs.dynamics import DAMPING
from rina_logs.dynamics_batch import BatchDynamics, pinocchio_accelerations
from rina_logs.dynamics_wrench import base_wrench_from_residual
from rina_logs.errors import ConfigError, MissingField
from rina_logs.estimation.pipeline import contact_point_offset
from rina_logs.orientation import rotation_matrices
from rina_logs.robots.kinematics import LegKinematics, leg_kinematics
from rina_logs.robots.model import RobotModel
from rina_logs.run import LEGS, WRENCH, JSONValue, Run, StageInfo, columns

FloatArray = npt.NDArray[np.float64]

NEEDED = ("q", "dq", "ddq", "est_quat", "est_linvel", "est_angvel", "est_linacc", "est_angacc", "contact")
NO_RESIDUAL_NOTE = "dynamics: the log has no commanded torque (tau_cmd): a_act and f̂ only, no residual y or r"


ALIGNMENTS = ("zoh", "sample")
#: Where f̂ starts from before the base rows fix it: "auto" = the foot-force sensors when the Run has them.
STANCE_PRIORS = ("auto", "foot_force", "none")
MOTION = ("q", "dq", "ddq", "est_quat", "est_linvel", "est_angvel", "est_linacc", "est_angacc")


def _next_or_same(arr: FloatArray) -> FloatArray:
    """Return each row's successor, or the row itself where there is none (end of a segment or of the Run)."""
    nxt = np.empty_like(arr)
    nxt[:-1] = arr[1:]
    nxt[-1] = arr[-1]
    bad = ~np.isfinite(nxt).all(axis=1)
    nxt[bad] = arr[bad]
    return nxt


def _interval_mean(arr: FloatArray) -> FloatArray:
    """Return ``½ (row + successor)``, the same as ``0.5 * (arr + _next_or_same(arr))`` without the copies."""
    out = np.empty_like(arr)
    np.add(arr[:-1], arr[1:], out=out[:-1])
    out[:-1] *= 0.5
    out[-1] = arr[-1]
    bad = np.flatnonzero(~np.isfinite(arr[1:]).all(axis=1))  # no successor: the row itself
    out[bad] = arr[bad]
    return out


def zoh_interval(arrays: dict[str, FloatArray], shift_contact: bool) -> dict[str, FloatArray]:
    """Return the inputs re-timed to the middle of each sample interval [t_k, t_k+1).

    A command logged at t_k is held by the motor drivers until t_k+1 (zero-order hold), so the
    motion it produced is that of the interval: states are averaged over its ends, derivatives too,
    and contact flags measured at its end (foot forces act during the interval before they are
    logged) are taken from t_k+1. Without this, every command step shows up as a one-sample spike
    of y of half its size.
    """
    out = dict(arrays)
    for g in MOTION:
        out[g] = _interval_mean(arrays[g])
    out["est_quat"] = out["est_quat"] / np.linalg.norm(out["est_quat"], axis=1, keepdims=True)
    if shift_contact:
        out["contact"] = _next_or_same(arrays["contact"])
    return out


@dataclass(frozen=True)
class DynamicsInputs:
    """The rows of a Run the dynamics can use, re-timed as ``alignment`` says, with their kinematics."""

    rows: npt.NDArray[np.int64]
    arrays: dict[str, FloatArray]
    rot: FloatArray
    kin: LegKinematics
    contact: npt.NDArray[np.bool_]
    foot_radius_m: float
    alignment: str
    prior: FloatArray | None = None  # (n, 4, 3) sensed stance forces, base frame (see :func:`sensed_forces`)


def sensed_forces(foot_force: FloatArray, rot: FloatArray) -> FloatArray:
    """Return the stance-force prior (N, 4, 3, base frame) of normal foot-force readings (N, 4): ``F_n Rᵀ e_z``.

    The sensors give the normal force only: it is taken along the world vertical (level ground),
    the tangential (friction) part is left to the base rows. Unreadable (NaN) sensors give 0.
    """
    normal = np.nan_to_num(np.asarray(foot_force, dtype=np.float64))
    return np.asarray(normal[:, :, None] * rot[:, None, 2, :], dtype=np.float64)


def dynamics_inputs(run: Run, robot: RobotModel, *, foot_radius_m: float | None = None,
                    alignment: str = "zoh", stance_prior: str = "none") -> DynamicsInputs:  # fmt: skip
    """Return the finite rows of an estimated Run, aligned, with contact-point kinematics (and the f̂ prior)."""
    if alignment not in ALIGNMENTS:
        raise ConfigError(f"dynamics alignment {alignment!r} unknown; use one of {list(ALIGNMENTS)}")
    if stance_prior not in STANCE_PRIORS:
        raise ConfigError(f"dynamics stance_prior {stance_prior!r} unknown; use one of {list(STANCE_PRIORS)}")
    est = run.meta.stage("estimate")
    counts = est is not None and est.params.get("foot_force_unit") == "counts"  # not newtons: no force split
    if stance_prior == "auto":
        stance_prior = "foot_force" if run.has("foot_force") and not counts else "none"
    if stance_prior == "foot_force" and counts:
        # raw counts are contact-only (see the estimate stage's foot_force_use): no newton value to split by
        raise ConfigError(
            "stance_prior='foot_force' but the Run's foot_force is raw sensor counts, not newtons (contacts only); "
            "use stance_prior 'none' or 'auto'",
            path=run.path,
        )
    if stance_prior == "foot_force" and not run.has("foot_force"):
        raise MissingField("stance_prior='foot_force' but the Run has no foot_force columns", path=run.path)
    stage = run.meta.stage("estimate")
    params_in = stage.params if stage is not None else {}
    if foot_radius_m is None:
        value = params_in.get("foot_radius_m", 0.02)
        foot_radius_m = float(value) if isinstance(value, int | float) else 0.02
    missing = [g for g in NEEDED if not run.has(g)]
    if missing:
        raise MissingField(f"the Run lacks {missing}; run the estimation stage first", path=run.path)
    arrays = {g: run.array(g) for g in NEEDED}
    if run.has("tau_cmd"):
        arrays["tau_cmd"] = run.array("tau_cmd")
    if alignment == "zoh":
        arrays = zoh_interval(arrays, shift_contact=params_in.get("contact_source") != "torque")
    ok = np.all([np.isfinite(a).all(axis=1) for a in arrays.values()], axis=0)
    rows = np.flatnonzero(ok)
    everything = rows.size == ok.size
    sel = arrays if everything else {g: a[rows] for g, a in arrays.items()}
    rot = rotation_matrices(sel["est_quat"])
    kin = leg_kinematics(robot, sel["q"], contact_point_offset(rot, foot_radius_m))
    prior = None
    if stance_prior == "foot_force":
        force = run.array("foot_force")
        if alignment == "zoh":  # a force sensed at t_k+1 acted during [t_k, t_k+1), like the contact flags
            force = np.vstack([force[1:], force[-1:]])
        prior = sensed_forces(force if everything else force[rows], rot)
    return DynamicsInputs(rows=rows, arrays=sel, rot=rot, kin=kin, contact=sel["contact"] > 0.5,
                          foot_radius_m=foot_radius_m, alignment=alignment, prior=prior)  # fmt: skip


def dynamics_run(run: Run, robot: RobotModel, *, foot_radius_m: float | None = None,
                 alignment: str = "zoh", stance_prior: str = "auto") -> tuple[Run, list[str]]:  # fmt: skip
    """Return the Run with a_act, fhat_<leg>, and (with tau_cmd) res and rfree columns, plus notes for the user.

    Rows where any input is NaN (between segments) stay NaN. ``rfree_base`` holds the base rows of
    r: force (N) and moment (N·m) about the base origin, in the base frame — not the wrench of a
    payload, which :func:`residual_base_wrench` recovers from all rows of r. Contact forces act at
    the bottom of round feet of ``foot_radius_m`` (default: the value the estimate stage used, else
    0.02 m). ``alignment``: "zoh" pairs the command at t_k with the motion over [t_k, t_k+1) (see
    :func:`zoh_interval`); "sample" evaluates everything at t_k.

    ``stance_prior``: the base rows fix only 6 of the 3·n_stance stance-force components, so when
    three or four feet are down (touchdown overlaps, a swing foot grazing the ground) the split of
    the load between the legs is not observable from the motion; minimum norm shares it out evenly
    and puts the error into the joint rows (y on the calves at every touchdown). "foot_force" takes
    f̂ nearest the sensed normal forces instead (see :func:`sensed_forces`); "auto" does so when
    the Run has foot_force columns (in newtons), "none" keeps minimum norm. r does not depend on it.
    """
    inp = dynamics_inputs(run, robot, foot_radius_m=foot_radius_m, alignment=alignment, stance_prior=stance_prior)
    sel, rot = inp.arrays, inp.rot
    dyn = BatchDynamics(robot)
    v_body, vdot_lin = pinocchio_accelerations(rot, sel["est_linvel"], sel["est_angvel"], sel["est_linacc"])
    tau_id = dyn.inverse_dynamics(rot, sel["q"], np.hstack([v_body, sel["est_angvel"]]), sel["dq"],
                                  np.hstack([vdot_lin, sel["est_angacc"]]), sel["ddq"])  # fmt: skip
    result = dyn.solve(tau_id, inp.kin, inp.contact, rot, sel.get("tau_cmd"), prior=inp.prior)
    n = len(run)

    def full(arr: FloatArray) -> FloatArray:
        if inp.rows.size == n:
            return arr
        out = np.full((n, arr.shape[1]), np.nan)
        out[inp.rows] = arr
        return out

    values: dict[str, FloatArray] = {}
    groups: dict[str, FloatArray] = {"a_act": result.a_act}
    for li, leg in enumerate(LEGS):
        groups[f"fhat_{leg}"] = result.fhat_world[:, li]
    notes: list[str] = []
    if result.rfree is not None and result.res is not None:
        groups["res"] = result.res
        groups["rfree"] = result.rfree[:, robot.v_index]
        groups["rfree_base"] = result.rfree[:, :6]
    else:
        notes.append(NO_RESIDUAL_NOTE)
    for group, arr in groups.items():
        filled = full(arr)
        for i, col in enumerate(columns(group, run.joints)):
            values[col] = filled[:, i]
    params: dict[str, JSONValue] = {
        "robot": robot.name, "model_path": str(robot.path), "model_sha256": robot.sha256,
        "stance_forces": "damped least squares on the 6 base rows, "
                         + ("nearest the sensed foot forces" if inp.prior is not None else "minimum norm"),
        "stance_prior": "foot_force" if inp.prior is not None else "none",
        "damping": DAMPING, "foot_radius_m": inp.foot_radius_m, "alignment": alignment,
        "rfree_base_frame": "base", "rfree_base_components": list(WRENCH),
        "residual": result.res is not None, "rows": int(inp.rows.size),
    }  # fmt: skip
    out = run.with_columns(values, stage=StageInfo("dynamics", params))
    out.meta.robot = robot.info()
    out.meta.notes.extend(notes)
    return out.flag_nonfinite(), notes


def residual_base_wrench(run: Run, robot: RobotModel) -> tuple[npt.NDArray[np.int64], FloatArray]:
    """Return (rows, ŵ (n, 6)): the trunk-fixed wrench that best explains r on each usable row of a residual Run.

    Uses the dynamics stage's own alignment and foot radius; see :mod:`rina_logs.dynamics_wrench`.
    """
    stage = run.meta.stage("dynamics")
    if stage is None or not run.has("rfree") or not run.has("rfree_base"):
        raise MissingField("the Run has no contact-free residual (rfree_*); run estimate with tau_cmd first",
                           path=run.path)  # fmt: skip
    alignment = str(stage.params.get("alignment", "zoh"))
    radius = stage.params.get("foot_radius_m")
    inp = dynamics_inputs(run, robot, foot_radius_m=float(radius) if isinstance(radius, int | float) else None,
                          alignment=alignment)  # fmt: skip
    rfree = np.zeros((inp.rows.size, robot.model.nv))
    rfree[:, :6] = run.array("rfree_base")[inp.rows]
    rfree[:, robot.v_index] = run.array("rfree")[inp.rows]
    good = np.isfinite(rfree).all(axis=1)
    rows = inp.rows[good]
    kin = LegKinematics(foot_pos=inp.kin.foot_pos[good], leg_jac=inp.kin.leg_jac[good], leg_cols=inp.kin.leg_cols,
                        nv=inp.kin.nv, leg_axes=inp.kin.leg_axes[good])  # fmt: skip
    return rows, base_wrench_from_residual(kin, inp.contact[good], rfree[good])
