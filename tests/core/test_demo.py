"""The main job: `rina-logs demo` runs every stage on the shipped sample logs and says where the outputs are."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from rina_logs.cli import main

from .conftest import render_checked


# every stage on the five sample logs (~30 s); the report's structure is checked fast in test_demo_report.py
@pytest.mark.acceptance
def test_demo_runs_every_stage_on_the_sample_logs(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out), "--steps", "60"]) == 0
    printed = capsys.readouterr().out
    assert f"report:          {out / 'report.md'}" in printed and f"rerun {out / 'demo.rrd'}" in printed
    summary = json.loads((out / "demo.json").read_text())
    titles = [s["title"] for s in summary["steps"]]
    stages = ("import", "estimate", "train rina", "train mlp", "evaluate", "replay", "compare", "diagnose", "rerun")
    for stage in stages:
        assert any(stage in t for t in titles), stage
    assert all(s["code"] == 0 for s in summary["steps"])
    report = (out / "report.md").read_text()
    assert "## Residual prediction (evaluate)" in report
    # the report opens with the finding the demo exists for, its numbers taken from the diagnosis
    found = report[report.index("## What was found") : report.index("## Before and after")]
    assert report.index("## What was found") < report.index("## Steps")
    (entry,) = [e for e in json.loads((out / "diagnose" / "results.json").read_text())["runs"] if e["significant"]]
    (effect,) = entry["effects"]
    assert "mount_undeclared_friction" in entry["run"] and effect["target"] == "FR leg"
    err = effect["stderr"]["coulomb"]
    digits = 1 - math.floor(math.log10(err))  # two significant digits of the uncertainty
    assert f"coulomb = {effect['params']['coulomb']:.{digits}f} ± {err:.{digits}f} N·m" in found
    assert f"{entry['heldout_joint_rmse_before']:.3f} → {entry['heldout_joint_rmse_after']:.3f} N·m" in found
    _html, unresolved = render_checked(out / "report.md")
    assert unresolved == []
    assert "| OOD |" in (out / "evaluate" / "evaluation.md").read_text()
    diagnosis = (out / "diagnose" / "report.md").read_text()
    assert "| joint_friction | FR leg |" in diagnosis  # the undeclared-friction sample log is traced to its leg
    assert (out / "demo.rrd").stat().st_size > 100_000


def test_demo_refuses_a_missing_sample_folder(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["demo", "--samples", str(tmp_path / "nope"), "--out", str(tmp_path / "o")]) == 2
    assert "sample folder" in capsys.readouterr().err
