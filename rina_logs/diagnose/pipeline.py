"""Diagnose one Run end to end: motion, residual, candidate design, selection, held-out before/after."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from rina_logs.diagnose.design import Design, SplitConfig, build_design, candidate_columns, row_weights, split_blocks
from rina_logs.diagnose.effects import EFFECTS, Candidate, get_effect
from rina_logs.diagnose.fit import Diagnosis, FoundEffect, SelectionConfig, diagnose_design
from rina_logs.diagnose.motion import Motion, motion_from_run
from rina_logs.diagnose.regressors import (
    DynamicsTerms,
    compute_terms,
    fit_command_shift,
    nominal_residual,
    with_declared_payload,
)
from rina_logs.errors import ConfigError
from rina_logs.robots.model import RobotModel
from rina_logs.run import Run

FloatArray = npt.NDArray[np.float64]
PAYLOAD_PASSES = 2  # re-linearizations of a found point payload's inertia (the COM moves < 1 mm after two)


@dataclass(frozen=True)
class DiagnoseConfig:
    """Everything a diagnosis depends on besides the Run and the robot model (recorded in results.json)."""

    effects: tuple[str, ...] = tuple(EFFECTS)
    split: SplitConfig = field(default_factory=SplitConfig)
    selection: SelectionConfig = field(default_factory=SelectionConfig)
    zero_order_hold: bool = True  # the command of sample k acts over [t_k, t_k+1)
    command_period_s: float | None = None  # how long the controller holds a command; None: fitted in (0, dt]
    derivative_window_s: float = 0.01
    transition_guard_s: float = 0.01
    uncertain_contact_margin_s: float = 0.03  # inferred contacts (no force sensors in N): stance widened by this

    def __post_init__(self) -> None:
        # canonical names (rina_logs.effect_names): an old one warns and is recorded under its new name
        object.__setattr__(self, "effects", tuple(get_effect(name).name for name in self.effects))
        if not self.effects:
            raise ConfigError("no effects to test; pick at least one of " + ", ".join(EFFECTS))
        if not 0.0 <= self.transition_guard_s <= 0.2 or not 0.0 < self.derivative_window_s <= 0.2:
            raise ConfigError(
                f"transition_guard_s={self.transition_guard_s} must be in [0, 0.2] and "
                f"derivative_window_s={self.derivative_window_s} in (0, 0.2]"
            )
        if not 0.0 <= self.uncertain_contact_margin_s <= 0.2:
            raise ConfigError(f"uncertain_contact_margin_s={self.uncertain_contact_margin_s} must be in [0, 0.2] s")
        if self.command_period_s is not None and not 0.0 < self.command_period_s <= 0.1:
            raise ConfigError(f"command_period_s={self.command_period_s} must be in (0, 0.1] s")

    def to_json(self) -> dict[str, object]:
        """Return the configuration as plain JSON values."""
        return {
            "effects": list(self.effects),
            "n_blocks": self.split.n_blocks,
            "test_every": self.split.test_every,
            "min_gain": self.selection.min_gain,
            "min_total_gain": self.selection.min_total_gain,
            "param_penalty": self.selection.param_penalty,
            "min_torque_rms": self.selection.min_torque_rms,
            "max_effects": self.selection.max_effects,
            "n_bootstrap": self.selection.n_bootstrap,
            "seed": self.selection.seed,
            "zero_order_hold": self.zero_order_hold,
            "command_period_s": self.command_period_s,
            "derivative_window_s": self.derivative_window_s,
            "transition_guard_s": self.transition_guard_s,
            "uncertain_contact_margin_s": self.uncertain_contact_margin_s,
        }


@dataclass
class RunDiagnosis:
    """A Run's diagnosis plus the residual before and after the found effects on the held-out samples."""

    diagnosis: Diagnosis
    terms: DynamicsTerms
    design: Design
    heldout: npt.NDArray[np.bool_]  # (N,) over the kept samples
    predicted: FloatArray  # (N, nv) P Φ θ of all found effects
    robot: RobotModel  # the nominal model used (with the declared payload)
    motion: Motion  # every sample of the Run (terms.motion holds the kept ones)
    config: DiagnoseConfig

    @property
    def residual_after(self) -> FloatArray:
        """Return r minus the fitted effects (N, nv)."""
        return self.terms.residual - self.predicted

    def rmse(self, after: bool) -> FloatArray:
        """Return the per-row RMSE of r on the held-out samples (nv,), before or after the effects."""
        r = self.residual_after if after else self.terms.residual
        return np.asarray(np.sqrt(np.mean(r[self.heldout] ** 2, axis=0)), dtype=np.float64)


def all_candidates(effects: tuple[str, ...], dt: float) -> list[Candidate]:
    """Return every candidate of the named effects for a log sampled every ``dt`` seconds."""
    return [c for name in effects for c in EFFECTS[name].candidates(dt)]


def predicted_residual(terms: DynamicsTerms, found: list[FoundEffect]) -> FloatArray:
    """Return Σ P Φ θ (N, nv) of the found effects."""
    out = np.zeros_like(terms.residual)
    for f in found:
        out += candidate_columns(terms, f.candidate) @ np.asarray(f.coefficients, dtype=np.float64)
    return np.asarray(out, dtype=np.float64)


def set_command_shift(terms: DynamicsTerms, config: DiagnoseConfig) -> None:
    """Set the lag at which the nominal motors apply τ_cmd (and r with it): h/2 of the hold period h.

    h is ``command_period_s`` when given, else fitted on the training blocks in (0, dt] — never on held-out
    samples (see :func:`rina_logs.diagnose.regressors.fit_command_shift`). Without a zero-order hold the lag is 0.
    """
    if not config.zero_order_hold:
        return
    if config.command_period_s is not None:
        shift = 0.5 * config.command_period_s
    else:
        block, train, _ = split_blocks(len(terms), config.split)
        rows = np.isin(block, train)
        shift = fit_command_shift(terms, rows, row_weights(terms.residual, rows))
    terms.command_shift_s = shift
    terms.residual = nominal_residual(terms, shift)


def diagnose_run(run: Run, robot: RobotModel, config: DiagnoseConfig | None = None) -> RunDiagnosis:
    """Return the diagnosis of one Run against the nominal ``robot`` (plus the payload the Run declares)."""
    config = config or DiagnoseConfig()
    nominal = with_declared_payload(robot, run.meta.payload)
    motion = motion_from_run(
        run,
        derivative_window_s=config.derivative_window_s,
        transition_guard_s=config.transition_guard_s,
        uncertain_contact_margin_s=config.uncertain_contact_margin_s,
    )
    terms = compute_terms(nominal, motion, zero_order_hold=config.zero_order_hold)
    set_command_shift(terms, config)
    candidates = all_candidates(config.effects, motion.dt)
    design = build_design(terms, candidates, config.split)
    diagnosis = diagnose_design(design, config.selection)
    for _ in range(PAYLOAD_PASSES):
        payload = next((f for f in diagnosis.found if f.candidate.effect == "payload"), None)
        if payload is None:
            break
        # again, with the point payload's own inertia about the trunk origin linearized at the COM just found
        com = (payload.params["com_x"], payload.params["com_y"], payload.params["com_z"])
        candidates = [dataclasses.replace(c, at=com) if c.effect == "payload" else c for c in candidates]
        design = build_design(terms, candidates, config.split)
        diagnosis = diagnose_design(design, config.selection)
    heldout = np.isin(design.block_of_sample, design.test_blocks)
    return RunDiagnosis(
        diagnosis=diagnosis,
        terms=terms,
        design=design,
        heldout=heldout,
        predicted=predicted_residual(terms, diagnosis.found),
        robot=nominal,
        motion=motion,
        config=config,
    )
