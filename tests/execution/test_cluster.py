"""Batch verbs through a real dask scheduler and two workers give the serial outputs, value for value."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from rina_logs.cli import main
from rina_logs.run import PARQUET_META_KEY

sys.path.insert(0, str(Path(__file__).resolve().parent))
from helpers import make_logs, write_runs


def strip_times(meta: bytes) -> dict[str, object]:
    """Return the Run metadata without the stages' creation times (the only field that depends on when)."""
    doc = json.loads(meta)
    for stage in doc["stages"]:
        stage.pop("created_utc")
    return doc


def assert_same_runs(a: Path, b: Path) -> None:
    names = sorted(p.name for p in a.glob("*.parquet"))
    assert names and names == sorted(p.name for p in b.glob("*.parquet"))
    for name in names:
        ta, tb = pq.read_table(a / name), pq.read_table(b / name)
        assert ta.schema.remove_metadata() == tb.schema.remove_metadata()
        for col in ta.column_names:  # the data, buffer for buffer
            ca, cb = ta.column(col).combine_chunks(), tb.column(col).combine_chunks()
            assert ca.buffers()[1].to_pybytes() == cb.buffers()[1].to_pybytes(), (name, col)
        ma, mb = ta.schema.metadata[PARQUET_META_KEY], tb.schema.metadata[PARQUET_META_KEY]
        assert strip_times(ma) == strip_times(mb)


def test_import_and_estimate_on_cluster_equal_serial(cluster, tmp_path: Path, capsys) -> None:
    logs = tmp_path / "logs"
    make_logs(logs, 4)
    sched = str(cluster.scheduler_file)
    assert main(["import", str(logs), "--out", str(tmp_path / "serial"), "--jobs", "1"]) == 0
    assert main(["import", str(logs), "--out", str(tmp_path / "dask"), "--scheduler", sched]) == 0
    assert_same_runs(tmp_path / "serial", tmp_path / "dask")
    out = capsys.readouterr().out
    assert out.count("samples") == 8
    # a rerun on the cluster does no work: every output is current
    assert main(["import", str(logs), "--out", str(tmp_path / "dask"), "--scheduler", sched]) == 0
    cap = capsys.readouterr()
    assert "samples" not in cap.out and "skipped 4 of 4" in cap.err
    runs = sorted(str(p) for p in (tmp_path / "serial").glob("*.parquet"))[:2]
    assert main(["estimate", *runs, "--out", str(tmp_path / "est1"), "--jobs", "1"]) == 0
    assert main(["estimate", *runs, "--out", str(tmp_path / "est2"), "--scheduler", sched]) == 0
    assert_same_runs(tmp_path / "est1", tmp_path / "est2")


def comparable(results: Path) -> list[dict[str, object]]:
    trials = json.loads(results.read_text())["trials"]
    for t in trials:
        t.pop("wall_seconds")  # how long it took, not what it measured
    return sorted(trials, key=lambda t: (t["condition"], t["method"], t["seed"]))


def test_compare_on_cluster_equals_serial_and_resumes(cluster, tmp_path: Path, capsys) -> None:
    argv = ["compare", "--conditions", "0lb", "5lb-F", "--seeds", "0", "1", "--duration", "1.2", "--oracle",
            "--realism", "realistic"]  # fmt: skip
    assert main([*argv, "--out", str(tmp_path / "serial"), "--jobs", "1"]) == 0
    assert main([*argv, "--out", str(tmp_path / "dask"), "--scheduler", str(cluster.scheduler_file)]) == 0
    serial, dist = comparable(tmp_path / "serial" / "results.json"), comparable(tmp_path / "dask" / "results.json")
    assert len(serial) == 8 and serial == dist
    assert len({(t["linear"], t["angular"]) for t in serial}) > 2  # the trials differ: a real comparison
    json_table = json.loads((tmp_path / "serial" / "results.json").read_text())["table"]
    assert json_table == json.loads((tmp_path / "dask" / "results.json").read_text())["table"]
    # interrupted after 6 of 8 trials (two results and the report missing): the rerun runs only those two
    stored = sorted((tmp_path / "serial" / "trials").glob("*.json"))
    assert len(stored) == 8
    for p in stored[:2]:
        p.unlink()
    (tmp_path / "serial" / "report.md").unlink()
    capsys.readouterr()
    assert main([*argv, "--out", str(tmp_path / "serial"), "--jobs", "1"]) == 0
    assert "skipped 6 of 8" in capsys.readouterr().err
    assert comparable(tmp_path / "serial" / "results.json") == dist


@pytest.mark.parametrize("use_catalog", [True, False])
def test_catalog_of_100_runs_and_where(cluster, tmp_path: Path, capsys, use_catalog: bool) -> None:
    expected = write_runs(tmp_path / "runs", 100)
    cat = tmp_path / "cat.parquet"
    where = "payload_label = '5lb-F' AND terrain = 'grass'"
    assert main(["catalog", str(tmp_path / "runs"), "--out", str(cat), "--scheduler", str(cluster.scheduler_file),
                 "--where", where]) == 0  # fmt: skip
    out = capsys.readouterr().out.splitlines()
    table = pq.read_table(cat)
    assert table.num_rows == 100 and f"{cat}: 100 Run(s), 0 file(s) not catalogued" in out
    assert sorted(out[1:]) == sorted(str(p.resolve()) for p in expected)
    rows = {r["path"]: r for r in table.to_pylist()}
    some = rows[str(expected[0].resolve())]
    assert some["samples"] == 50 and some["duration_s"] == pytest.approx(49 / 100)
    assert some["rate_hz"] == 100.0 and some["stages"] == ["import"]
    from rina_logs.catalog import select_runs

    all_runs = sorted((tmp_path / "runs").glob("*.parquet"))
    picked = select_runs(all_runs, where, cat if use_catalog else None)
    assert sorted(picked) == sorted(expected)
    assert len(select_runs(all_runs, "payload_mass_kg > 3 OR n_gaps > 0", cat if use_catalog else None)) == 50


def test_bad_where_is_one_line_exit_2(tmp_path: Path, capsys) -> None:
    write_runs(tmp_path / "runs", 3)
    for where in ("nosuch = 1", "1; DROP TABLE runs", "path IN (SELECT * FROM read_csv('/etc/passwd'))"):
        code = main(["catalog", str(tmp_path / "runs"), "--out", str(tmp_path / "c.parquet"), "--where", where])
        err = capsys.readouterr().err.strip().splitlines()
        # one line naming the predicate as given and the option that carried it
        assert code == 2 and len(err) == 1 and err[0].startswith(f"error: selection {where!r}"), err
        assert err[0].endswith("(--where)"), err
    assert not (tmp_path / "c.parquet").exists()
