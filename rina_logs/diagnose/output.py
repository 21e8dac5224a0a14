"""Diagnose Runs into a folder: per Run the augmented model, params and plots; overall report.md and results.json."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from rina_logs.diagnose.augment import augmented_residual, model_effects, write_augmented
from rina_logs.diagnose.kinematic import KinematicEffect, diagnose_kinematics, observability_warnings
from rina_logs.diagnose.pipeline import DiagnoseConfig, diagnose_run
from rina_logs.diagnose.report import RunReport, report_markdown, write_plots
from rina_logs.errors import OutputExists, RinaLogsError
from rina_logs.files import atomic_write_bytes
from rina_logs.robots.model import RobotModel
from rina_logs.run import Run, run_filename


def diagnose_to_folder(
    run: Run,
    robot: RobotModel,
    config: DiagnoseConfig,
    out_dir: Path,
    *,
    name: str,
    source: str,
    overwrite: bool = False,
) -> RunReport:
    """Return the report of one Run after writing its augmented model, params JSON and plots into ``out_dir``."""
    rd = diagnose_run(run, robot, config)
    effects = model_effects(rd.diagnosis.found)
    xml_path, json_path, edits = write_augmented(
        out_dir,
        effects,
        base_model=robot.path,
        command_shift_s=rd.terms.command_shift_s,
        payload=run.meta.payload,
        overwrite=overwrite,
    )
    after_terms, _ = augmented_residual(
        xml_path,
        rd.motion,
        effects,
        payload=run.meta.payload,
        zero_order_hold=config.zero_order_hold,
        joint_names=run.joints,
        command_shift_s=rd.terms.command_shift_s,
    )
    rmse_after = np.sqrt(np.mean(after_terms.residual[rd.heldout] ** 2, axis=0))
    rep = RunReport(
        name=name,
        source=source,
        diagnosis=rd,
        rmse_before=rd.rmse(after=False),
        rmse_after=rmse_after,
        files={
            "augmented_model": f"{name}/{xml_path.name}",
            "params": f"{name}/{json_path.name}",
            # the commands the report suggests are run from the user's cwd, not from the report's
            "augmented_model_cli": str(xml_path),
            "params_cli": str(json_path),
        },
        edits=edits,
        kinematic=_kinematic(run, robot),
        warnings=observability_warnings(run),
    )
    write_plots(rep, out_dir, overwrite=overwrite)
    rep.files["rmse_plot"] = f"{name}/{rep.files['rmse_plot']}"
    rep.files["residual_plot"] = f"{name}/{rep.files['residual_plot']}"
    return rep


def _kinematic(run: Run, robot: RobotModel) -> list[KinematicEffect]:
    """Return the estimation-effect candidates of ``run`` (none when it carries no estimate to judge them on)."""
    if not (run.has("est_quat") and run.has("contact") and run.has("dq")):
        return []
    # the foot-radius candidate is a change from the radius the estimator used (recorded in its stage)
    est = run.meta.stage("estimate")
    radius = est.params.get("foot_radius_m", 0.02) if est is not None else 0.02
    return diagnose_kinematics(run, robot, float(radius) if isinstance(radius, (int, float)) else 0.02)


def run_names(sources: Sequence[str]) -> list[str]:
    """Return one distinct, filesystem-safe folder name per input."""
    names: list[str] = []
    for s in sources:
        stem = run_filename(Path(s).stem).removesuffix(".parquet")
        candidate, k = stem, 2
        while candidate in names:
            candidate, k = f"{stem}_{k}", k + 1
        names.append(candidate)
    return names


def write_summary(
    out: Path, reports: list[RunReport], failures: list[str], config: DiagnoseConfig, command: str, *, overwrite: bool
) -> None:
    """Write report.md and results.json at the top of ``out``."""
    doc = {"command": command, "config": config.to_json(), "runs": [r.to_json() for r in reports], "failures": failures}
    atomic_write_bytes(out / "results.json", json.dumps(doc, indent=2, default=float).encode(), overwrite=overwrite)
    atomic_write_bytes(out / "report.md", report_markdown(reports, command, failures).encode(), overwrite=overwrite)


def check_output_folder(out: Path, overwrite: bool) -> None:
    """Raise OutputExists if ``out`` already holds a report and ``overwrite`` is off."""
    if not overwrite and ((out / "report.md").exists() or (out / "results.json").exists()):
        raise OutputExists("the output folder already holds a diagnosis", path=out)


__all__ = ["RinaLogsError", "check_output_folder", "diagnose_to_folder", "run_names", "write_summary"]
