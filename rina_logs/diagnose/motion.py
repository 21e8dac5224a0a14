"""The motion a diagnosis needs from a Run: joint and base state, accelerations, contacts, commanded torque.

A Run that went through ``rina-logs estimate`` carries ``est_*``, ``ddq_*`` and ``contact_*``; a twin log
carries ground truth ``gt_*`` instead. Base and joint states come from those columns; every derivative the log
did not record itself (joint velocities and accelerations that estimate differentiated, base accelerations) is
taken here with one zero-phase Savitzky–Golay window, so that all terms of the fitted equation are filtered alike.
:class:`Motion` records which columns each signal came from.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt
from scipy.signal import savgol_filter

from rina_logs.errors import MissingField
from rina_logs.run import LEGS, Run
from rina_logs.spatial import quat_to_matrix

FloatArray = npt.NDArray[np.float64]


@dataclass
class Motion:
    """Time-aligned state of one Run, in our joint order, ready for Pinocchio (see :meth:`pin_state`)."""

    t: FloatArray  # (N,) s
    q: FloatArray  # (N, 12)
    dq: FloatArray
    ddq: FloatArray
    base_pos: FloatArray  # (N, 3) world
    base_quat: FloatArray  # (N, 4) w, x, y, z
    base_linvel: FloatArray  # (N, 3) base frame
    base_angvel: FloatArray  # (N, 3) base frame
    base_linacc: FloatArray  # (N, 3) d/dt of the base-frame linear velocity (Pinocchio's spatial acceleration)
    base_angacc: FloatArray  # (N, 3) base frame
    contact: npt.NDArray[np.bool_]  # (N, 4) FR FL RR RL
    tau_cmd: FloatArray  # (N, 12)
    valid: npt.NDArray[np.bool_]  # (N,) every signal finite
    sources: dict[str, str] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.t)

    @property
    def dt(self) -> float:
        """Return the median sample period in seconds."""
        return float(np.median(np.diff(self.t))) if len(self.t) > 1 else 0.0


def rotation_matrices(quat_wxyz: FloatArray) -> FloatArray:
    """Return (N, 3, 3) rotation matrices (world from base) of quaternions (w, x, y, z)."""
    return quat_to_matrix(quat_wxyz)


def derivative(x: FloatArray, dt: float, window_s: float = 0.01, order: int = 3) -> FloatArray:
    """Return the zero-phase Savitzky–Golay time derivative of ``x`` (N, k) along axis 0."""
    window = max(order + 2, round(window_s / dt) | 1)
    if len(x) < window:
        return np.gradient(x, dt, axis=0)
    return np.asarray(savgol_filter(x, window, order, deriv=1, delta=dt, axis=0, mode="interp"), dtype=np.float64)


def smooth(x: FloatArray, dt: float, window_s: float = 0.01, order: int = 3) -> FloatArray:
    """Return ``x`` (N, k) through the Savitzky–Golay smoother that :func:`derivative` differentiates with."""
    window = max(order + 2, round(window_s / dt) | 1)
    if len(x) < window:
        return x
    return np.asarray(savgol_filter(x, window, order, deriv=0, axis=0, mode="interp"), dtype=np.float64)


def _pick(run: Run, names: tuple[str, ...]) -> str | None:
    return next((n for n in names if run.has(n)), None)


def near_contact_change(contact: npt.NDArray[np.bool_], dt: float, guard_s: float) -> npt.NDArray[np.bool_]:
    """Return (N,) flags of samples within ``guard_s`` of a touchdown or lift-off of any foot."""
    change = np.zeros(len(contact), dtype=bool)
    change[1:] = np.any(contact[1:] != contact[:-1], axis=1)
    half = int(np.ceil(guard_s / dt)) if dt > 0 else 0
    if half == 0:
        return change
    return np.convolve(change.astype(np.float64), np.ones(2 * half + 1), mode="same") > 0


def _derived_by_estimate(run: Run, group: str) -> bool:
    """Return whether ``rina-logs estimate`` differentiated this group (rather than the log carrying it)."""
    for stage in run.meta.stages:
        if stage.name == "estimate" and group in stage.params:
            return stage.params[group] != "log"
    return False


def contacts_measured(run: Run, contact_col: str) -> bool:
    """Return whether the Run's contact flags come from foot-force sensors in newtons (or the twin's ground truth)."""
    if contact_col != "contact":
        return True
    est = run.meta.stage("estimate")
    if est is None:
        return True  # contact columns the log itself carries
    return est.params.get("contact_source") == "foot_force" and est.params.get("foot_force_unit") != "counts"


def widen_stance(contact: npt.NDArray[np.bool_], samples: int) -> npt.NDArray[np.bool_]:
    """Return ``contact`` (N, 4) with every stance stretched by ``samples`` on both sides."""
    if samples <= 0:
        return contact
    kernel = np.ones(2 * samples + 1)
    wide = [np.convolve(contact[:, leg].astype(np.float64), kernel, mode="same") > 0.5 for leg in range(4)]
    return np.stack(wide, axis=1)


def motion_from_run(run: Run, *, derivative_window_s: float = 0.01, transition_guard_s: float = 0.01,
                    uncertain_contact_margin_s: float = 0.03) -> Motion:  # fmt: skip
    """Return the Motion of a Run, preferring estimated signals and falling back to ground truth.

    Samples within ``transition_guard_s`` of a contact change are marked invalid: an impact is an impulse
    that any derivative smears over its window, onto samples whose contact flags no longer hold it.

    Contacts the estimator inferred (from torques, raw counts or foot heights, not from force sensors in
    newtons) are widened by ``uncertain_contact_margin_s`` on both sides of every stance. The residual projects
    the stance feet's Jacobians out, so the two mistakes are not alike: a swing foot taken as in stance only
    removes information, a stance foot taken as in swing puts its whole ground force into the residual, where
    it reads as phantom link masses (a 1.5 kg payload on a log without foot forces showed as four link masses
    before; widened, as a 1.48 kg payload).
    """
    sources: dict[str, str] = {}
    for need in ("q", "tau_cmd"):
        if not run.has(need):
            raise MissingField(f"diagnosis needs the {need}_* columns (joint {need})", path=run.path)
    t = run.t
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    if len(t) < 20 or dt <= 0:
        raise MissingField(f"diagnosis needs at least 20 samples, the Run has {len(t)}", path=run.path)
    q = run.array("q")
    if run.has("dq") and not _derived_by_estimate(run, "dq"):
        dq, sources["dq"] = run.array("dq"), "dq"
    else:
        dq, sources["dq"] = derivative(q, dt, derivative_window_s), "d/dt q (Savitzky–Golay)"
    if run.has("ddq") and not _derived_by_estimate(run, "ddq"):
        ddq, sources["ddq"] = run.array("ddq"), "ddq"
    else:  # estimate's ddq is smoothed over its own, wider window: differentiate every term alike here
        ddq, sources["ddq"] = derivative(dq, dt, derivative_window_s), "d/dt dq (Savitzky–Golay)"

    pos_col = _pick(run, ("est_pos", "gt_pos"))
    quat_col = _pick(run, ("est_quat", "gt_quat", "imu_quat"))
    linvel_col = _pick(run, ("est_linvel", "gt_linvel"))
    angvel_col = _pick(run, ("est_angvel", "gt_angvel", "imu_gyro"))
    if quat_col is None or linvel_col is None or angvel_col is None:
        raise MissingField(
            "diagnosis needs base orientation and velocity: est_quat/est_linvel/est_angvel "
            "(run `rina-logs estimate` first) or ground truth gt_quat/gt_linvel/gt_angvel",
            path=run.path,
        )
    base_quat = run.array(quat_col)
    base_pos = run.array(pos_col) if pos_col else np.zeros((len(t), 3))
    rot = rotation_matrices(np.nan_to_num(base_quat, nan=1.0))
    vel_world = run.array(linvel_col)
    base_linvel = np.einsum("nji,nj->ni", rot, vel_world)
    base_angvel = run.array(angvel_col)
    # The base accelerations are always differentiated here, with the joints' window: estimate's est_linacc and
    # est_angacc are smoothed over a wider one, and a regression whose terms are filtered differently fits the
    # filters' mismatch (it showed as a 0.05 N·m floor on every joint of r).
    acc_world, sources["base_linacc"] = derivative(vel_world, dt, derivative_window_s), f"d/dt {linvel_col}"
    base_linacc = np.einsum("nji,nj->ni", rot, acc_world) - np.cross(base_angvel, base_linvel)
    base_angacc, sources["base_angacc"] = derivative(base_angvel, dt, derivative_window_s), f"d/dt {angvel_col}"
    contact_col = _pick(run, ("contact", "gt_contact"))
    if contact_col is None:
        raise MissingField("diagnosis needs contact flags: contact_<leg> (estimate) or gt_contact_<leg>", path=run.path)
    contact_raw = run.array(contact_col)
    tau_cmd = run.array("tau_cmd")
    sources.update(
        base_pos=pos_col or "zeros (no position column)",
        base_quat=quat_col,
        base_linvel=linvel_col,
        base_angvel=angvel_col,
        contact=contact_col,
    )
    sources["tau_cmd"] = "tau_cmd"
    stacked = np.hstack(
        [q, dq, ddq, base_quat, base_linvel, base_angvel, base_linacc, base_angacc, contact_raw, tau_cmd]
    )
    valid = np.all(np.isfinite(stacked), axis=1)
    contact = np.nan_to_num(contact_raw) > 0.5
    if not contacts_measured(run, contact_col) and uncertain_contact_margin_s > 0:
        contact = widen_stance(contact, round(uncertain_contact_margin_s / dt))
        sources["contact"] = f"{contact_col} (inferred: stance widened by ±{uncertain_contact_margin_s * 1000:g} ms)"
    valid &= ~near_contact_change(contact, dt, transition_guard_s)
    return Motion(
        t=t,
        q=q,
        dq=dq,
        ddq=ddq,
        base_pos=base_pos,
        base_quat=base_quat,
        base_linvel=base_linvel,
        base_angvel=base_angvel,
        base_linacc=base_linacc,
        base_angacc=base_angacc,
        contact=contact,
        tau_cmd=tau_cmd,
        valid=valid,
        sources=sources,
    )


__all__ = ["LEGS", "Motion", "derivative", "motion_from_run", "rotation_matrices"]
