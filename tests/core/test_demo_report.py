"""The demo's report opens with what was found, its HTML is balanced and every link resolves (fast: no demo run)."""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace

import matplotlib

matplotlib.use("Agg")
import numpy as np
from matplotlib import pyplot as plt

from rina_logs.commands.demo_report import write_report
from rina_logs.run import EffectInfo, PayloadInfo, RunMeta, columns, make_run, write_run

from .conftest import render_checked


def _png(path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(2, 2))
    ax.plot([0, 1], [0, 1])
    fig.savefig(path)
    plt.close(fig)


def _entry(stem: str, coulomb: float, err: float, before: float, after: float) -> dict[str, object]:
    """A diagnosis entry shaped as `rina-logs diagnose` writes it in results.json."""
    joints = ["FR_hip", "FR_thigh", "FR_calf"]
    return {
        "run": f"estimated/{stem}.parquet", "significant": True,
        "effects": [{"effect": "joint_friction", "target": "FR leg", "joints": joints,
                     "params": {"viscous": 0.0513, "coulomb": coulomb, "coulomb_velocity": 0.02},
                     "stderr": {"viscous": 0.0041, "coulomb": err, "coulomb_velocity": 0.0},
                     "units": {"viscous": "N*m*s/rad", "coulomb": "N*m", "coulomb_velocity": "rad/s"}}],
        "heldout_joint_rmse_before": before, "heldout_joint_rmse_after": after,
        "heldout_rmse_before": dict.fromkeys(joints, 0.4), "heldout_rmse_after": dict.fromkeys(joints, 0.1),
    }  # fmt: skip


def _demo_folder(out: Path) -> None:
    """Write the files the demo's steps leave behind: Runs, diagnosis and comparison results, plots."""
    for i, (stem, undeclared) in enumerate((("clean_walk", False), ("fr_friction", True))):
        meta = RunMeta(payload=PayloadInfo("5lb", 2.27, [0.0, 0.0, 0.08]), terrain="grass", sample_rate_hz=500.0)
        if undeclared:
            meta.effects.append(EffectInfo("friction", {"joints": "FR_*", "coulomb": 0.25, "declared": False}))
        values = {c: np.full(20, 0.1 * i) for c in columns("q") + columns("dq") + columns("tau_cmd")}
        write_run(make_run(np.arange(20) * 2_000_000, values, meta), out / "estimated" / f"{stem}.parquet")
    diag = {"runs": [{"run": "estimated/clean_walk.parquet", "significant": False, "effects": [],
                      "heldout_joint_rmse_before": 0.02, "heldout_joint_rmse_after": 0.02},
                     _entry("fr_friction", 0.2734, 0.0071, 0.25, 0.05)], "failures": []}  # fmt: skip
    (out / "diagnose").mkdir(parents=True)
    (out / "diagnose" / "results.json").write_text(json.dumps(diag))
    (out / "diagnose" / "report.md").write_text("# diagnosis\n\n<details><summary>x</summary>\n\n- a\n\n</details>\n")
    (out / "compare").mkdir()
    (out / "compare" / "results.json").write_text(json.dumps({"average_rmse": {"zero": 1.5, "rina:rina": 0.6}}))
    (out / "compare" / "report.md").write_text("| a |\n|---|\n| 1 |\n")
    for png in ("diagnose/fr_friction/rmse_per_row.png", "diagnose/clean_walk/residual_heldout.png",
                "models/rina/loss.png"):  # fmt: skip
        _png(out / png)


def _steps() -> list[SimpleNamespace]:
    return [SimpleNamespace(title="diagnose", argv=["diagnose", "x.parquet"], seconds=1.0, code=0)]


def test_report_opens_with_the_finding_and_its_before_after(tmp_path: Path) -> None:
    out = tmp_path / "demo"
    _demo_folder(out)
    report = write_report(out, _steps(), 12.0, tmp_path / "samples")
    text = report.read_text()
    head = text[: text.index("## Where to look")]
    assert head.startswith("# rina-logs demo report\n\n## What was found")
    # the fitted values and their uncertainty come from results.json, with the digits the error supports
    assert "coulomb = 0.2734 ± 0.0071 N·m" in head and "viscous = 0.0513 ± 0.0041 N·m·s/rad" in head
    assert "coulomb_velocity = 0.02 rad/s (fixed)" in head
    assert "0.250 → 0.050 N·m (-80 %)" in head  # held-out residual before → after
    assert "joint_friction coulomb = 0.25" in head and "declares no such effect" in head  # the twin's truth, undeclared
    assert "No significant effect in `clean_walk`" in head
    assert "1.500 → 0.600 N·m (-60 %)" in head  # open-loop compensation before → after
    _html, unresolved = render_checked(report)
    assert unresolved == []
    assert "| estimated/fr_friction.parquet | 20 | 500 | 5lb (2.27 kg at [0.0, 0.0, 0.08]) | grass |" in text
    assert "(models/rina/loss.png)" in text and "(diagnose/fr_friction/rmse_per_row.png)" in text


def test_report_without_diagnosis_says_so_and_stays_balanced(tmp_path: Path) -> None:
    out = tmp_path / "demo"
    _demo_folder(out)
    (out / "diagnose" / "results.json").write_text("{not json")  # a step that died half-way
    (out / "compare" / "results.json").unlink()
    text = write_report(out, _steps(), 1.0, None).read_text()
    assert "wrote no `diagnose/results.json`" in text.split("## Before and after")[0]
    assert "compare/results.json" in text.split("## Where to look")[0]
    render_checked(out / "report.md")


def test_checker_catches_an_unclosed_details_block(tmp_path: Path) -> None:
    bad = tmp_path / "bad.md"
    bad.write_text("# x\n\n<details><summary>s</summary>\n\n- a\n\n![p](nowhere.png)\n")
    try:
        render_checked(bad)
    except AssertionError as err:
        assert "details" in str(err)
    else:
        raise AssertionError("an unclosed <details> passed the balance check")
