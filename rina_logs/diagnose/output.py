"""Diagnose Runs into a folder: per Run the augmented model, params and plots; overall report.md and results.json."""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rina_logs.diagnose.augment import augmented_residual, model_effects, write_augmented
from rina_logs.diagnose.kinematic import (
    KinematicEffect,
    diagnose_kinematics,
    estimation_only,
    observability_warnings,
)
from rina_logs.diagnose.pipeline import DiagnoseConfig, RunDiagnosis, diagnose_run
from rina_logs.diagnose.regressors import DynamicsTerms
from rina_logs.diagnose.report import RunReport, report_markdown, run_section, write_plots
from rina_logs.errors import OutputExists, RinaLogsError
from rina_logs.estimation.pipeline import estimate_run
from rina_logs.files import atomic_write_bytes, temp_prefix
from rina_logs.robots.model import RobotModel
from rina_logs.run import Run, run_filename
from rina_logs.storage import Location, exists, is_url, join, read_bytes, write_bytes
from rina_logs.storage import stem as file_stem

RECORD_FILE = "diagnosis.json"  # per Run folder: its results.json record, report section and summary line


@dataclass
class Augmented:
    """The augmented model written for a diagnosis, and the Run's dynamics recomputed against it."""

    xml: Path  # the augmented MJCF
    params: Path  # its params JSON (motor-side effects, command shift)
    edits: list[str]  # what was changed in the model, one line each
    terms: DynamicsTerms  # the Run's motion through the augmented model: ``terms.residual`` is what is left
    model: RobotModel  # the augmented model with the declared payload

    def heldout_rmse(self, rd: RunDiagnosis) -> float:
        """Return the RMS of the residual left on the held-out time, over the actuated joints."""
        return float(np.sqrt(np.mean(self.terms.residual[rd.heldout][:, rd.robot.v_index] ** 2)))


def write_and_recompute(
    rd: RunDiagnosis,
    run: Run,
    out_dir: Path,
    *,
    base_model: Path | None = None,
    zero_order_hold: bool = True,
    overwrite: bool = False,
) -> Augmented:
    """Return the augmented model of ``rd`` written into ``out_dir``, with ``run``'s residual recomputed through it.

    ``base_model`` is the model file the augmented one edits (default: the diagnosis's nominal model's file).
    What the report's "after" figures come from: the model is loaded back from the written file, so a fault in
    the written MJCF or params shows as residual that was not removed.
    """
    effects = model_effects(rd.diagnosis.found)
    xml_path, json_path, edits = write_augmented(
        out_dir,
        effects,
        base_model=rd.robot.path if base_model is None else base_model,
        command_shift_s=rd.terms.command_shift_s,
        payload=run.meta.payload,
        overwrite=overwrite,
    )
    terms, model = augmented_residual(
        xml_path,
        rd.motion,
        effects,
        payload=run.meta.payload,
        zero_order_hold=zero_order_hold,
        joint_names=run.joints,
        command_shift_s=rd.terms.command_shift_s,
    )
    return Augmented(xml_path, json_path, edits, terms, model)


def diagnose_to_folder(
    run: Run,
    robot: RobotModel,
    config: DiagnoseConfig,
    out_dir: Path,
    *,
    name: str,
    source: str,
    overwrite: bool = False,
    cli_dir: Location | None = None,
) -> RunReport:
    """Return the report of one Run after writing its augmented model, params JSON and plots into ``out_dir``.

    ``cli_dir`` is the folder the report's suggested commands name (default ``out_dir``; another one when
    ``out_dir`` is a temporary folder that is renamed onto it afterwards, or sent to a URL).
    """
    rd = diagnose_run(run, robot, config)
    written = write_and_recompute(
        rd, run, out_dir, base_model=robot.path, zero_order_hold=config.zero_order_hold, overwrite=overwrite
    )
    xml_path, json_path, edits, after_terms = written.xml, written.params, written.edits, written.terms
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
            "augmented_model_cli": str(join(cli_dir or out_dir, xml_path.name)),
            "params_cli": str(join(cli_dir or out_dir, json_path.name)),
        },
        edits=edits,
        kinematic=_kinematic(run, robot),
        warnings=observability_warnings(run),
    )
    write_plots(rep, out_dir, overwrite=overwrite)
    rep.files["rmse_plot"] = f"{name}/{rep.files['rmse_plot']}"
    rep.files["residual_plot"] = f"{name}/{rep.files['residual_plot']}"
    return rep


def diagnose_into_folder(
    run: Run,
    robot: RobotModel,
    config: DiagnoseConfig,
    folder: Path,
    *,
    name: str,
    source: str,
    cli_dir: Location | None = None,
) -> dict[str, Any]:
    """Return the Run's summary (``record``, ``section``, ``line``) after writing ``folder`` whole, atomically.

    Everything is written into a temporary folder beside ``folder`` (named as ``temp_prefix`` names temp files,
    so a killed writer's leftovers are swept), which then replaces ``folder``: a reader never sees half a Run's
    outputs. The summary is small (a results.json record and some text); it is also kept in the folder as
    ``RECORD_FILE`` so that a resumed batch reads it back instead of diagnosing the Run again. ``cli_dir``: the
    folder the report names (default ``folder``; the URL a local ``folder`` is sent to afterwards).
    """
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=temp_prefix(folder), dir=folder.parent))
    try:
        only = None
        if not run.has("tau_cmd") and all(run.has(g) for g in ("q", "imu_gyro", "imu_acc")):
            # a raw log is estimated here with the defaults: the estimation effects are judged on an estimate
            estimated = run if run.meta.stage("estimate") is not None else estimate_run(run, robot)
            only = estimation_only(_kinematic(estimated, robot), name=name, source=source)
        if only is not None:  # a state-only recording: the estimation effects need no torques
            summary: dict[str, Any] = json.loads(json.dumps(only, default=float))
        else:
            rep = diagnose_to_folder(run, robot, config, tmp, name=name, source=source, overwrite=True,
                                     cli_dir=folder if cli_dir is None else cli_dir)  # fmt: skip
            found = ", ".join(f.label for f in rep.diagnosis.diagnosis.found) or "no significant effect"
            summary = {
                # through JSON once, so that a fresh summary and one read back from RECORD_FILE are equal
                "record": json.loads(json.dumps(rep.to_json(), default=float)),
                "section": run_section(rep),
                "line": f"{source}: {found}; held-out joint RMSE {rep.joint_rmse(False):.4f} -> "
                f"{rep.joint_rmse(True):.4f} N*m",
            }
        atomic_write_bytes(tmp / RECORD_FILE, json.dumps(summary, indent=1).encode())
        _replace_folder(tmp, folder)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return summary


def _replace_folder(new: Path, folder: Path) -> None:
    """Rename ``new`` onto ``folder``; an old ``folder`` is first renamed aside (a rename cannot replace a folder)."""
    old: Path | None = None
    if folder.exists():
        old = folder.parent / f"{temp_prefix(folder)}old"
        os.replace(folder, old)
    os.replace(new, folder)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def read_summary(folder: Location) -> dict[str, Any]:
    """Return the summary a finished ``diagnose_into_folder`` kept in ``folder`` (a path or a URL)."""
    try:
        doc = json.loads(read_bytes(join(folder, RECORD_FILE)).decode("utf-8"))
    except (OSError, ValueError, RinaLogsError) as err:
        raise OutputExists(f"not a finished diagnosis folder: {err}", path=folder) from None
    if not isinstance(doc, dict) or not {"record", "section", "line"} <= doc.keys():
        raise OutputExists(f"{RECORD_FILE} lacks 'record', 'section' or 'line'", path=folder)
    return doc


def _kinematic(run: Run, robot: RobotModel) -> list[KinematicEffect]:
    """Return the estimation-effect candidates of ``run`` (none when it carries no estimate to judge them on)."""
    # the groups diagnose_kinematics reads: a Run without IMU or estimate is diagnosed for the dynamic effects alone
    if not all(run.has(g) for g in ("est_quat", "contact", "dq", "imu_acc", "est_angvel", "q")):
        return []
    # the foot-radius candidate is a change from the radius the estimator used (recorded in its stage)
    est = run.meta.stage("estimate")
    radius = est.params.get("foot_radius_m", 0.02) if est is not None else 0.02
    return diagnose_kinematics(run, robot, float(radius) if isinstance(radius, (int, float)) else 0.02)


def run_names(sources: Sequence[str]) -> list[str]:
    """Return one distinct, filesystem-safe folder name per input."""
    names: list[str] = []
    for s in sources:
        stem = run_filename(file_stem(s if is_url(s) else Path(s))).removesuffix(".parquet")  # a URL chain too
        candidate, k = stem, 2
        while candidate in names:
            candidate, k = f"{stem}_{k}", k + 1
        names.append(candidate)
    return names


def write_summary(
    out: Location,
    summaries: Sequence[dict[str, Any]],
    failures: list[str],
    config: DiagnoseConfig,
    command: str,
    *,
    overwrite: bool,
) -> None:
    """Write report.md and results.json at the top of ``out`` from the Runs' summaries (``diagnose_into_folder``).

    At a URL each file is put whole (``rina_logs.storage.write_bytes``), after ``check_output_folder``.
    """
    runs = [s["record"] for s in summaries]
    doc = {"command": command, "config": config.to_json(), "runs": runs, "failures": failures}
    text = report_markdown([str(s["section"]) for s in summaries], command, failures)
    files = {"results.json": json.dumps(doc, indent=2, default=float).encode(), "report.md": text.encode()}
    for name, body in files.items():
        if isinstance(out, Path):
            atomic_write_bytes(out / name, body, overwrite=overwrite)
        else:
            write_bytes(join(out, name), body)


def check_output_folder(out: Location, overwrite: bool) -> None:
    """Raise OutputExists if ``out`` (a path or a URL) already holds a report and ``overwrite`` is off."""
    if not overwrite and (exists(join(out, "report.md")) or exists(join(out, "results.json"))):
        raise OutputExists("the output folder already holds a diagnosis", path=out)


__all__ = [
    "RECORD_FILE", "RinaLogsError", "check_output_folder", "diagnose_into_folder", "diagnose_to_folder",
    "read_summary", "run_names", "write_summary",
]  # fmt: skip
