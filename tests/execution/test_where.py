"""``--where`` selects Runs for a batch verb, over a catalog or over the Runs' own footers."""

from __future__ import annotations

import sys
from pathlib import Path

from rina_logs.cli import main

sys.path.insert(0, str(Path(__file__).resolve().parent))
from helpers import make_logs


def test_estimate_where_selects_runs(tmp_path: Path, capsys) -> None:
    make_logs(tmp_path / "logs", 3)  # payloads 5lb-F, 0lb, 10lb
    runs = tmp_path / "runs"
    assert main(["import", str(tmp_path / "logs"), "--out", str(runs), "--jobs", "1"]) == 0
    paths = [str(p) for p in sorted(runs.glob("*.parquet"))]
    assert main(["estimate", *paths, "--where", "payload_label = '0lb'", "--out", str(tmp_path / "a"),
                 "--jobs", "1"]) == 0  # fmt: skip
    assert sorted(p.name for p in (tmp_path / "a").glob("*.parquet")) == ["log1.parquet"]
    cat = tmp_path / "cat.parquet"
    assert main(["catalog", str(runs), "--out", str(cat), "--jobs", "1"]) == 0
    capsys.readouterr()
    # with a catalog and no RUN: every catalogued Run that matches (none here: an exit 0 that says so)
    assert main(["estimate", "--catalog", str(cat), "--where", "payload_mass_kg > 100", "--out",
                 str(tmp_path / "b"), "--jobs", "1"]) == 0  # fmt: skip
    assert "no Run matches" in capsys.readouterr().err and not (tmp_path / "b").exists()
    assert main(["estimate", "--out", str(tmp_path / "c")]) == 2
    assert (
        capsys.readouterr().err.strip()
        == "error: no Runs given and no catalog to select them from (RUN paths or --catalog FILE)"
    )
