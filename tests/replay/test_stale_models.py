"""Twin code version: recorded with twin training data, carried into datasets and models, checked in the loop."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from rina_logs.cli import main
from rina_logs.datasets import DatasetOptions, build_dataset_from_paths, recorded_twin_version
from rina_logs.models.checkpoint import save_model
from rina_logs.models.train import TrainConfig, train
from rina_logs.replay.closed_loop import RecordingCompensator, run_meta_from_twin
from rina_logs.replay.compensators import stale_twin_models
from rina_logs.replay.twin.scenarios import Scenario
from rina_logs.replay.twin.sim import simulate
from rina_logs.replay.twin.twinlog import twin_version
from rina_logs.run import Run, read_run, write_run


def _with_versions(src: Path, dst: Path, versions: list[str] | None) -> Path:
    shutil.copytree(src, dst)
    cfg = json.loads((dst / "config.json").read_text())
    if versions is not None:
        cfg["twin_versions"] = versions
    (dst / "config.json").write_text(json.dumps(cfg))
    return dst


def test_twin_version_is_a_stable_short_hash() -> None:
    v = twin_version()
    assert len(v) == 12 and int(v, 16) >= 0 and twin_version() == v


def test_recording_and_dataset_carry_the_twin_version(tmp_path: Path) -> None:
    rec = RecordingCompensator()
    log = simulate(Scenario("rec", payload="5lb", profile="stand"), duration=1.0, compensator=rec)
    assert log.metadata["twin_version"] == twin_version()
    run: Run = rec.to_run(run_meta_from_twin(log.metadata))
    path = write_run(run, tmp_path / "rec.parquet")
    assert recorded_twin_version(read_run(path)) == twin_version()
    ds = build_dataset_from_paths([path], tmp_path / "ds", DatasetOptions(features="paper", block_s=0.25))
    assert [r["twin_version"] for r in ds.meta.runs] == [twin_version()]
    res = train(ds, TrainConfig(kind="mlp", steps=2, batch=64, device="cpu"), progress=False)
    model = save_model(res, ds, tmp_path / "model")
    assert json.loads((model / "config.json").read_text())["twin_versions"] == [twin_version()]
    assert stale_twin_models([f"mlp:{model}"]) == []


def test_models_from_another_twin_are_flagged(replay_files: dict[str, Path], tmp_path: Path) -> None:
    field = _with_versions(replay_files["rina"], tmp_path / "field", None)  # field data: no twin version
    same = _with_versions(replay_files["rina"], tmp_path / "same", [twin_version()])
    other = _with_versions(replay_files["mlp"], tmp_path / "other", ["0123456789ab"])
    specs = [f"rina:{field}", f"rina-kalman:{same}", f"mlp:{other}", "none", "oracle"]
    (warning,) = stale_twin_models(specs)
    assert str(other) in warning and "0123456789ab" in warning and twin_version() in warning


def test_compare_shows_the_oracle_and_warns_of_a_stale_model(replay_files: dict[str, Path], tmp_path: Path,
                                                             capsys: pytest.CaptureFixture[str]) -> None:  # fmt: skip
    stale = _with_versions(replay_files["rina"], tmp_path / "stale", ["0123456789ab"])
    out = tmp_path / "cl"
    argv = ["compare", "--conditions", "5lb-F", "--seeds", "0", "--duration", "1.3", "--model", str(stale),
            "--law", "ls", "--gamma", "1", "--oracle", "--out", str(out)]  # fmt: skip
    assert main(argv) == 0
    assert "warning: " in capsys.readouterr().err
    res = json.loads((out / "results.json").read_text())
    assert [t["label"] for t in res["trials"]] == ["WBIC", "Oracle", "RINA"]
    assert len(res["parameters"]["stale_models"]) == 1
    report = (out / "report.md").read_text()
    assert "Oracle lin (m/s)" in report and "the same controller with the true payload" in report
    assert "**Warning:**" in report and "0123456789ab" in report


def test_the_preset_is_part_of_the_twin_version() -> None:
    assert twin_version("legacy") != twin_version("go1")
    assert twin_version() == twin_version("go1")  # go1 is the default preset


def test_a_model_trained_on_the_legacy_twin_is_flagged_in_the_go1_loop(tmp_path: Path) -> None:
    rec = RecordingCompensator(twin="legacy")
    scenario = Scenario("rec-legacy", payload="5lb", profile="stand", twin="legacy")
    log = simulate(scenario, duration=1.0, compensator=rec)
    assert log.metadata["twin_version"] == twin_version("legacy")
    path = write_run(rec.to_run(run_meta_from_twin(log.metadata)), tmp_path / "rec.parquet")
    assert recorded_twin_version(read_run(path)) == twin_version("legacy")
    ds = build_dataset_from_paths([path], tmp_path / "ds", DatasetOptions(features="paper", block_s=0.25))
    res = train(ds, TrainConfig(kind="mlp", steps=2, batch=64, device="cpu"), progress=False)
    model = save_model(res, ds, tmp_path / "model")
    assert stale_twin_models([f"mlp:{model}"], "legacy") == []
    (warning,) = stale_twin_models([f"mlp:{model}"], "go1")
    assert twin_version("legacy") in warning and twin_version("go1") in warning and "'go1' preset" in warning


def test_compare_on_another_preset_flags_a_model_of_the_default_and_not_one_of_its_own(
    replay_files: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    go1 = _with_versions(replay_files["rina"], tmp_path / "go1", [twin_version("go1")])
    cal = _with_versions(replay_files["mlp"], tmp_path / "cal", [twin_version("go1-calibrated")])
    argv = ["compare", "--conditions", "5lb-F", "--seeds", "0", "--duration", "1.2", "--model", str(go1), str(cal),
            "--law", "ls", "--twin", "go1-calibrated", "--out", str(tmp_path / "cl")]  # fmt: skip
    assert main(argv) == 0
    (warning,) = json.loads((tmp_path / "cl" / "results.json").read_text())["parameters"]["stale_models"]
    assert str(go1) in warning and "'go1-calibrated' preset" in warning and str(cal) not in warning
    assert "warning: " in capsys.readouterr().err
