"""``diagnose`` through the execution layer: a real cluster gives the serial report, resumes, names a bad input."""

from __future__ import annotations

import argparse
import json
import pickle
import sys
from pathlib import Path

import numpy as np

from rina_logs.cli import main
from rina_logs.robots.model import load_robot
from rina_logs.run import write_run
from tests.fixtures.diagnose_synthetic import TruePlant, synthetic_run

sys.path.insert(0, str(Path(__file__).resolve().parent))


def _weak_motor_runs(folder: Path, n: int) -> list[Path]:
    robot = load_robot()
    plant = TruePlant(scale=np.where(np.arange(12) == 10, 0.8, 1.0))  # RL_thigh gives 80 % of its command
    folder.mkdir(parents=True, exist_ok=True)
    return [write_run(synthetic_run(plant, duration=1.5, seed=i, robot=robot), folder / f"s{i}.parquet")
            for i in range(n)]  # fmt: skip


def _as_seen_from(out: Path, text: str) -> str:
    return text.replace(str(out), "OUT")


def test_diagnose_on_cluster_equals_serial_resumes_and_names_a_bad_run(cluster, tmp_path: Path, capsys) -> None:
    runs = _weak_motor_runs(tmp_path / "runs", 3)
    bad = tmp_path / "runs" / "broken.parquet"
    bad.write_bytes(b"PAR1 this is not a Parquet file")
    inputs = [*map(str, runs[:2]), str(bad), str(runs[2])]
    sched = str(cluster.scheduler_file)
    serial, dask = tmp_path / "serial", tmp_path / "dask"
    common = ["--bootstrap", "10", "--effects", "motor_scale,joint_friction"]
    assert main(["diagnose", *inputs, "--out", str(serial), *common, "--jobs", "1"]) == 1
    cap = capsys.readouterr()
    assert cap.out.count("motor_scale[RL_thigh]") == 3
    assert f"error: {bad}: " in cap.err and len([x for x in cap.err.splitlines() if x.startswith("error:")]) == 1
    assert main(["diagnose", *inputs, "--out", str(dask), *common, "--scheduler", sched]) == 1
    capsys.readouterr()
    # value for value: results.json and report.md (paths seen from each output folder), files byte for byte
    res_serial = json.loads(_as_seen_from(serial, (serial / "results.json").read_text()))
    res_dask = json.loads(_as_seen_from(dask, (dask / "results.json").read_text()))
    assert res_serial == res_dask and len(res_serial["runs"]) == 3 and len(res_serial["failures"]) == 1
    assert str(bad) in res_serial["failures"][0]
    assert _as_seen_from(serial, (serial / "report.md").read_text()) == _as_seen_from(
        dask, (dask / "report.md").read_text()
    )
    for name in ("s0", "s1", "s2"):
        for f in ("augmented.xml", "params.json"):
            assert (serial / name / f).read_bytes() == (dask / name / f).read_bytes(), (name, f)
    # resume: one Run's folder lost (an interrupted batch); the rerun diagnoses that one only, the report is the same
    import shutil

    shutil.rmtree(dask / "s1")
    before = (dask / "results.json").read_text()
    assert main(["diagnose", *inputs, "--out", str(dask), *common, "--scheduler", sched]) == 1
    cap = capsys.readouterr()
    assert cap.out.count("motor_scale[RL_thigh]") == 1 and "s1.parquet" in cap.out
    assert "diagnose: skipped 2 of 4 input(s)" in cap.err
    assert (dask / "results.json").read_text() == before
    assert not [p.name for p in dask.iterdir() if p.name.startswith(".") and p.name != ".tasks"]
    # other options: the old report is refused without --force, one line, exit 2
    assert main(["diagnose", *inputs, "--out", str(dask), "--bootstrap", "11", "--jobs", "1"]) == 2
    assert "already holds a diagnosis; pass --force" in capsys.readouterr().err


def test_diagnose_tasks_carry_paths_not_data(tmp_path: Path) -> None:
    from rina_logs.commands.diagnose_cmd import _config, diagnose_tasks, register
    from rina_logs.execution import execute

    runs = _weak_motor_runs(tmp_path / "runs", 1)
    parser = argparse.ArgumentParser()
    register(parser.add_subparsers())
    args = parser.parse_args(["diagnose", str(runs[0]), "--out", str(tmp_path / "d"), "--bootstrap", "10"])
    tasks = diagnose_tasks(args, _config(args))
    sent = len(pickle.dumps(tasks[0]))
    outcome = execute(tasks[0])
    assert outcome.error is None
    back = len(pickle.dumps(outcome))
    size = runs[0].stat().st_size
    # what goes to the scheduler and back is a few kB: the Run (hundreds of kB) is read and written by the worker
    assert sent < 4096 and back < 32768 and size > 10 * back, (sent, back, size)


def test_single_bad_run_is_one_line_exit_2_and_leaves_no_folder(tmp_path: Path, capsys) -> None:
    bad = tmp_path / "broken.parquet"
    bad.write_bytes(b"not parquet")
    out = tmp_path / "d"
    assert main(["diagnose", str(bad), "--out", str(out), "--jobs", "1"]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"error: {bad}: ") and len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_diagnose_reads_runs_from_a_url(tmp_path: Path, capsys) -> None:
    import fsspec

    runs = _weak_motor_runs(tmp_path / "runs", 1)
    mem = fsspec.filesystem("memory")
    mem.pipe_file("/diag/s0.parquet", runs[0].read_bytes())
    common = ["--bootstrap", "10", "--effects", "motor_scale", "--jobs", "1"]
    try:
        assert main(["diagnose", str(runs[0]), "--out", str(tmp_path / "local"), *common]) == 0
        assert main(["diagnose", "memory://diag/s0.parquet", "--out", str(tmp_path / "url"), *common]) == 0
    finally:
        mem.rm("/diag", recursive=True)
    assert "memory://diag/s0.parquet: motor_scale[RL_thigh]" in capsys.readouterr().out
    local = json.loads((tmp_path / "local" / "results.json").read_text())
    url = json.loads((tmp_path / "url" / "results.json").read_text())
    assert url["runs"][0]["run"] == "memory://diag/s0.parquet"
    for doc, out in ((local, tmp_path / "local"), (url, tmp_path / "url")):
        doc.pop("command")
        doc["runs"][0].pop("run")
        doc["runs"][0]["files"] = {k: v.replace(str(out), "OUT") for k, v in doc["runs"][0]["files"].items()}
    assert local == url
