"""The compare report from Python: typed options (no argparse), the command line given by the caller."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from rina_logs.models.adaptation import AdaptationConfig
from rina_logs.replay.compare_report import ClosedLoopOptions, OpenLoopOptions, closed_loop_compare, open_loop_compare


def test_closed_loop_compare_takes_typed_options(tmp_path: Path) -> None:
    opts = ClosedLoopOptions(out=tmp_path / "cl", command="python my_sweep.py --short", conditions=("5lb-F",),
                             seeds=(3,), duration=1.1, laws=("ls",), jobs=1)  # fmt: skip
    assert closed_loop_compare(opts, AdaptationConfig(), ["none", "oracle"]) == 0
    res = json.loads((tmp_path / "cl" / "results.json").read_text())
    assert res["command"] == "python my_sweep.py --short"
    assert [(t["label"], t["seed"], t["condition"]) for t in res["trials"]] == [("WBIC", 3, "5lb-F"),
                                                                              ("Oracle", 3, "5lb-F")]  # fmt: skip
    assert all(t["sim_seconds"] == pytest.approx(1.1) for t in res["trials"])
    assert res["parameters"]["seeds"] == [3] and list(res["parameters"]["adaptation"]) == ["ls"]
    assert "Regenerate: `python my_sweep.py --short`" in (tmp_path / "cl" / "report.md").read_text()


def test_open_loop_compare_takes_runs_at_urls(replay_files: dict[str, Path], tmp_path: Path) -> None:
    shutil.copy(replay_files["run"], tmp_path / "r.parquet")
    run_url = f"dir://r.parquet::{tmp_path.as_uri()}"
    opts = OpenLoopOptions(out=tmp_path / "ol", runs=(replay_files["run"], run_url), models=(replay_files["rina"],),
                           laws=("ls",), command="cmd", jobs=1)  # fmt: skip
    assert open_loop_compare(opts, AdaptationConfig()) == 0
    runs = json.loads((tmp_path / "ol" / "results.json").read_text())["runs"]
    label = next(iter(runs)).split(" ")[0]
    assert list(runs) == [f"{label} (oood.parquet)", f"{label} (r.parquet)"]
    here, there = runs.values()
    assert here == there  # the same Run read where it lies: the same metrics


def test_compare_open_loop_cli_selects_runs_at_urls_with_where(
    replay_files: dict[str, Path], tmp_path: Path, capsys
) -> None:
    from rina_logs.cli import main

    (tmp_path / "runs").mkdir()
    shutil.copy(replay_files["run"], tmp_path / "runs" / "a.parquet")
    folder = f"dir://runs::{tmp_path.as_uri()}"
    base = ["compare", "--open-loop", folder, "--model", str(replay_files["rina"]), "--law", "ls", "--jobs", "1"]
    assert main([*base, "--where", "samples > 0", "--out", str(tmp_path / "all")]) == 0
    (name,) = json.loads((tmp_path / "all" / "results.json").read_text())["runs"]
    assert name.endswith("(a.parquet)")
    capsys.readouterr()
    assert main([*base, "--where", "samples < 0", "--out", str(tmp_path / "none")]) == 0  # nothing selected: said
    assert capsys.readouterr().err == "compare: no Run matches --where\n" and not (tmp_path / "none").exists()
