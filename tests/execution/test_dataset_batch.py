"""``dataset build`` per Run through the execution layer: cluster == serial == the in-memory API, byte for byte."""

from __future__ import annotations

import pickle
from pathlib import Path

from rina_logs.cli import main
from rina_logs.dataset_batch import PARTS_DIR, part_path, read_part, write_part
from rina_logs.datasets import DatasetOptions, build_dataset
from rina_logs.robots.model import load_robot
from rina_logs.run import read_run, write_run
from tests.fixtures.model_synthetic import SyntheticOptions, synthetic_residual_run

LABELS = ("0lb_C", "5lb_C", "10lb_C", "5lb_C")


def _residual_runs(folder: Path) -> list[Path]:
    robot = load_robot()
    folder.mkdir(parents=True, exist_ok=True)
    return [write_run(synthetic_residual_run(label, SyntheticOptions(duration_s=6.0, rate_hz=100.0, seed=i), robot),
                      folder / f"r{i}_{label}.parquet") for i, label in enumerate(LABELS)]  # fmt: skip


def _files(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def test_dataset_build_on_cluster_equals_serial_and_api_and_resumes(cluster, tmp_path: Path, capsys) -> None:
    runs = _residual_runs(tmp_path / "runs")
    opts = ["--block-s", "1.0", "--seed", "4"]
    serial, dask = tmp_path / "serial", tmp_path / "dask"
    assert main(["dataset", "build", *map(str, runs), "--out", str(serial), *opts, "--jobs", "1"]) == 0
    assert main(["dataset", "build", *map(str, runs), "--out", str(dask), *opts,
                 "--scheduler", str(cluster.scheduler_file)]) == 0  # fmt: skip
    api = build_dataset([read_run(p) for p in runs], tmp_path / "api", DatasetOptions(block_s=1.0, seed=4))
    assert _files(serial) == _files(dask) == _files(api.path)  # train, val, dataset.json; no .parts left
    assert sorted(_files(serial)) == ["dataset.json", "train.parquet", "val.parquet"]
    assert "5lb_C: 2 run(s), 12.0 s" in capsys.readouterr().out
    # a broken Run among them: named, the others' parts are made and kept, no dataset; fixed, the rerun makes one part
    bad = tmp_path / "runs" / "r9_bad.parquet"
    bad.write_bytes(b"PAR1 not a Parquet file")
    again = tmp_path / "again"
    inputs = [*map(str, runs), str(bad)]
    assert main(["dataset", "build", *inputs, "--out", str(again), *opts,
                 "--scheduler", str(cluster.scheduler_file)]) == 1  # fmt: skip
    cap = capsys.readouterr()
    assert f"error: {bad}: " in cap.err and "1 of 5 Run(s) failed" in cap.err
    assert not (again / "dataset.json").exists() and len(list((again / PARTS_DIR).glob("*.parquet"))) == 4
    write_run(read_run(runs[1]), bad, overwrite=True)
    assert main(["dataset", "build", *inputs, "--out", str(again), *opts, "--jobs", "1"]) == 0
    cap = capsys.readouterr()
    assert "dataset build: skipped 4 of 5 input(s) whose outputs are current" in cap.err
    assert not (again / PARTS_DIR).exists() and (again / "dataset.json").is_file()


def test_dataset_part_task_sends_paths_and_a_line(tmp_path: Path) -> None:
    runs = _residual_runs(tmp_path / "runs")[:1]
    target = part_path(tmp_path / "ds", 0, runs[0])
    args = (runs[0], 0, DatasetOptions(block_s=1.0), target)
    line = write_part(*args)
    part = read_part(target)
    assert len(part.rows["train"]) + len(part.rows["val"]) > 400 and part.record["condition"] == "0lb_C"
    # what travels: a path, an index and the options out; one line back (the rows stay in the part file)
    assert len(pickle.dumps(args)) < 2048 and len(pickle.dumps(line)) < 256 < target.stat().st_size
