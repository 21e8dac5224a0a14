"""The diagnosis report: report.md, plots and results.json for each diagnosed Run."""

from __future__ import annotations

import io
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from rina_logs.diagnose.effects import EFFECTS
from rina_logs.diagnose.kinematic import KinematicEffect, kinematic_section
from rina_logs.diagnose.pipeline import RunDiagnosis
from rina_logs.files import atomic_write_bytes
from rina_logs.run import WRENCH

FloatArray = npt.NDArray[np.float64]


@dataclass
class RunReport:
    """Everything written about one Run."""

    name: str
    source: str
    diagnosis: RunDiagnosis
    rmse_before: FloatArray  # (nv,) held-out, nominal model
    rmse_after: FloatArray  # (nv,) held-out, augmented model re-run
    files: dict[str, str] = field(default_factory=dict)  # role -> path relative to the output folder
    edits: list[str] = field(default_factory=list)
    kinematic: list[KinematicEffect] = field(default_factory=list)  # estimation effects (leg scale, IMU bias)
    warnings: list[str] = field(default_factory=list)  # what the log cannot tell (lowers the confidence)

    def row_names(self) -> list[str]:
        """Return the names of r's rows in Pinocchio v order (base wrench rows, then joints)."""
        robot = self.diagnosis.robot
        names = [f"base_{w}" for w in WRENCH] + [""] * len(robot.joint_names)
        for j, vi in zip(robot.joint_names, robot.v_index, strict=True):
            names[int(vi)] = j
        return names

    def joint_rmse(self, after: bool) -> float:
        """Return the RMSE over all joint rows (N*m) on the held-out samples."""
        values = self.rmse_after if after else self.rmse_before
        return float(np.sqrt(np.mean(values[self.diagnosis.robot.v_index] ** 2)))

    def to_json(self) -> dict[str, Any]:
        """Return this Run's record of results.json."""
        d = self.diagnosis.diagnosis
        names = self.row_names()
        return {
            "run": self.source, "significant": d.significant,
            "effects": [{"effect": f.candidate.effect, "target": f.candidate.target,
                         "joints": [self.diagnosis.robot.joint_names[j] for j in f.candidate.joints],
                         "params": f.params, "stderr": f.stderr, "units": dict(EFFECTS[f.candidate.effect].parameters),
                         "heldout_share": f.heldout_share, "cv_gain": f.cv_gain} for f in d.found],
            "heldout_unexplained_share": d.unexplained,
            "command_shift_s": self.diagnosis.terms.command_shift_s,
            "heldout_rmse_before": dict(zip(names, map(float, self.rmse_before), strict=True)),
            "heldout_rmse_after": dict(zip(names, map(float, self.rmse_after), strict=True)),
            "heldout_joint_rmse_before": self.joint_rmse(False), "heldout_joint_rmse_after": self.joint_rmse(True),
            "samples": {"total": len(self.diagnosis.motion), "used": len(self.diagnosis.terms),
                        "heldout": int(self.diagnosis.heldout.sum())},
            "signal_sources": self.diagnosis.motion.sources, "selection": d.steps, "rejected": d.rejected[:20],
            "files": self.files, "model_edits": self.edits,
            "confidence": "low" if self.warnings else "normal", "warnings": self.warnings,
            "estimation_effects": [k.to_json() for k in self.kinematic],
        }  # fmt: skip


def _fmt_pm(value: float, err: float) -> str:
    digits = max(2, int(-np.floor(np.log10(err))) + 1) if np.isfinite(err) and err > 0 else 4
    return f"{value:.{min(digits, 6)}f} ± {err:.{min(digits, 6)}f}"


def _cli_path(rep: RunReport, role: str) -> str:
    """Return the path of output ``role`` as a command run from where ``diagnose`` ran must name it."""
    return rep.files.get(f"{role}_cli", rep.files.get(role, ""))


def param_text(name: str, value: float, err: float, unit: str) -> str:
    """Return ``name = value ± err unit``; a unit of "1" is dimensionless (none shown), err 0 is a fixed parameter."""
    shown = "" if unit in ("", "1") else f" {unit}"
    if err == 0.0:  # held at its value by the fit (no spread over the bootstrap), not estimated
        return f"{name} = {value:.6g}{shown} (fixed)"
    return f"{name} = {_fmt_pm(value, err)}{shown}"


def _lag_source(rd: RunDiagnosis) -> str:
    """Return where the command lag of a diagnosis came from, in words."""
    if not rd.config.zero_order_hold:
        return "no zero-order hold"
    if rd.config.command_period_s is not None:
        return f"half the given command period of {rd.config.command_period_s * 1e3:g} ms"
    return (
        f"half the controller's hold period, fitted on the training blocks between 0 and the "
        f"{rd.motion.dt * 1e3:.3g} ms sample period"
    )


def run_section(rep: RunReport) -> str:
    """Return the markdown section of one Run."""
    rd, d = rep.diagnosis, rep.diagnosis.diagnosis
    lines = [
        f"## {rep.name}",
        "",
        f"Run: `{rep.source}`  ",
        f"Samples: {len(rd.motion)} in the log, {len(rd.terms)} "
        f"used (the rest lie within {rd.config.transition_guard_s * 1e3:g} ms of a touchdown or lift-off, or "
        f"are not finite), {int(rd.heldout.sum())} of them held out "
        f"(one block in {rd.config.split.test_every} of {rd.config.split.n_blocks} time blocks, "
        "never fitted on).  ",
        f"Nominal model: `{rd.robot.path}` (+ the payload the log declares)  ",
        f"Command lag: the motors apply τ_cmd {rd.terms.command_shift_s * 1e3:.3g} ms after its stamp "
        f"({_lag_source(rd)}).",
        "",
    ]
    lines += [f"**Warning (confidence lowered):** {w}." for w in rep.warnings] + ([""] if rep.warnings else [])
    if not d.significant:
        stop = d.steps[-1] if d.steps else {}
        lines += [
            "**No significant effect.** No candidate explains at least "
            f"{rd.config.selection.min_gain:.0%} of the residual (cross-validated on the training blocks) with "
            f"plausible parameters and at least {rd.config.selection.min_torque_rms:g} N·m at the joints. "
            f"Best candidate: {stop.get('best_candidate', '-')} "
            f"({float(stop.get('best_gain', 0.0)):.1%} of the training residual, after the parameter "
            "penalty).",
            "",
        ]
    else:
        lines += [
            "### Effects found",
            "",
            "| effect | where | parameters (± bootstrap std) | held-out share |",
            "|---|---|---|---|",
        ]
        for f in d.found:
            units = dict(EFFECTS[f.candidate.effect].parameters)
            params = ", ".join(
                param_text(k, v, f.stderr.get(k, float("nan")), units.get(k, "")) for k, v in f.params.items()
            )
            lines.append(f"| {f.candidate.effect} | {f.candidate.target} | {params} | {f.heldout_share:.1%} |")
        lines += [
            "",
            f"Unexplained: {d.unexplained:.1%} of the held-out residual (weighted energy) remains after these effects.",
            "",
        ]
    if rep.kinematic:
        lines.append(kinematic_section(rep.kinematic))
    lines += [
        "### Residual RMSE on held-out data",
        "",
        f"All joints: {rep.joint_rmse(False):.4f} → {rep.joint_rmse(True):.4f} N·m "
        f"({_change(rep.joint_rmse(False), rep.joint_rmse(True))}); 'after' is the augmented model written "
        "below, re-run through the dynamics.",
        "",
        "| row | before | after | change |",
        "|---|---|---|---|",
    ]
    for name, b, a in zip(rep.row_names(), rep.rmse_before, rep.rmse_after, strict=True):
        unit = "N" if name in ("base_fx", "base_fy", "base_fz") else "N·m"
        lines.append(f"| {name} | {b:.4f} {unit} | {a:.4f} {unit} | {_change(b, a)} |")
    lines.append("")
    for role in ("rmse_plot", "residual_plot"):
        if role in rep.files:
            lines += [f"![{role}]({rep.files[role]})", ""]
    if rep.edits:
        lines += [
            "### Augmented model",
            "",
            f"MJCF: `{rep.files.get('augmented_model', '')}`, parameters: "
            f"`{rep.files.get('params', '')}` (also a feed-forward compensator: `--compensator "
            f"physics:{_cli_path(rep, 'params')}`). Estimation and dynamics with it: `rina-logs estimate "
            f"{rep.source} --robot {_cli_path(rep, 'augmented_model')} --out DIR` (inertial effects, friction "
            "and springs are in the MJCF; bias and delay only in the JSON).",
            "",
        ]
        lines += [f"- {e}" for e in rep.edits] + [""]
    if d.rejected:
        lines += ["<details><summary>Candidates rejected as implausible or too small</summary>", ""]
        lines += [f"- {r['reason']}" for r in d.rejected[:10]] + ["", "</details>", ""]
    return "\n".join(lines)


def _change(before: float, after: float) -> str:
    return f"{(after - before) / before:+.0%}" if before > 0 else "-"


def report_markdown(sections: Sequence[str], command: str, failures: list[str]) -> str:
    """Return the whole report.md from the Runs' sections (``run_section``)."""
    head = [
        "# rina-logs diagnose",
        "",
        "Reproduce with:",
        "",
        "```",
        command,
        "```",
        "",
        "Residual r = P (M v̇ + h − Sᵀ τ_cmd) of the nominal model, P the stance-force null-space projector; each "
        "effect is a regressor linear in its parameters (a delay is searched). Candidates are chosen by forward "
        "selection on cross-validated error over training time blocks with a penalty per parameter, kept only when "
        "physically plausible; held-out blocks judge the result.",
        "",
    ]
    if failures:
        head += ["**Runs that failed:**", ""] + [f"- {f}" for f in failures] + [""]
    return "\n".join(head + list(sections))


def write_plots(rep: RunReport, out_dir: Path, *, overwrite: bool) -> None:
    """Write the per-row RMSE bar chart and the held-out residual time series; record them in ``rep.files``."""
    os.environ.setdefault("MPLBACKEND", "Agg")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = rep.row_names()
    fig, ax = plt.subplots(figsize=(10, 3.6))
    x = np.arange(len(names))
    ax.bar(x - 0.2, rep.rmse_before, 0.4, label="nominal model")
    ax.bar(x + 0.2, rep.rmse_after, 0.4, label="augmented model")
    ax.set_xticks(x, names, rotation=60, ha="right", fontsize=8)
    ax.set_ylabel("held-out RMSE of r (N·m | N)")
    ax.set_title(f"{rep.name}: residual before / after")
    ax.legend()
    fig.tight_layout()
    _save(fig, out_dir / "rmse_per_row.png", overwrite)
    rep.files["rmse_plot"] = "rmse_per_row.png"
    rd = rep.diagnosis
    gain = rep.rmse_before - rep.rmse_after if rd.diagnosis.significant else rep.rmse_before
    row = int(np.argmax(gain))
    t = rd.terms.motion.t
    h = rd.heldout
    fig, ax = plt.subplots(figsize=(10, 3.2))
    ax.plot(t[h], rd.terms.residual[h, row], ".", ms=1.5, label="r, nominal")
    ax.plot(t[h], rd.residual_after[h, row], ".", ms=1.5, label="r − fitted effects")
    ax.set_xlabel("t (s), held-out samples")
    ax.set_ylabel(f"r, {names[row]} ({'N' if names[row] in ('base_fx', 'base_fy', 'base_fz') else 'N·m'})")
    ax.legend(markerscale=6)
    fig.tight_layout()
    _save(fig, out_dir / "residual_heldout.png", overwrite)
    rep.files["residual_plot"] = "residual_heldout.png"
    plt.close("all")


def _save(fig: Any, path: Path, overwrite: bool) -> None:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    atomic_write_bytes(path, buf.getvalue(), overwrite=overwrite)
