"""Open-loop replay over a residual Run: outputs, metrics, the CLI and its errors."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from rina_logs.cli import main
from rina_logs.errors import ConfigError, MissingField, ModelError
from rina_logs.files import sha256_file
from rina_logs.models import load_model
from rina_logs.models.adaptation import AdaptationConfig
from rina_logs.replay.open_loop import Method, compensated_run, methods_for, replay_run
from rina_logs.run import Run, read_run


def test_rina_removes_part_of_an_ood_payload_residual(replay_files: dict[str, Path], residual_run: Run) -> None:
    rina, mlp = load_model(replay_files["rina"]), load_model(replay_files["mlp"])
    small = AdaptationConfig(ridge=0.01, beta=0.5, kalman_q=1e-3, kalman_r=1.0)  # the tiny Ψ has |z| ~ 1
    methods = methods_for([("rina_tiny", rina), ("mlp_tiny", mlp)], small, ["ls", "kalman"])
    assert [m.name for m in methods] == ["zero", "rina:rina_tiny", "rina-kalman:rina_tiny", "mlp:mlp_tiny"]
    results = {r.method.name: r for r in replay_run(residual_run, methods)}
    zero = results["zero"].metrics
    assert zero["share_removed"] == 0.0 and zero["rmse"] == pytest.approx(zero["rmse_zero"])
    y = residual_run.array("res")
    assert zero["rmse"] == pytest.approx(float(np.sqrt(np.mean(y**2))))
    # even an untrained random Ψ (with its constant column) removes part of the payload load by adapting M
    assert results["rina:rina_tiny"].metrics["share_removed"] > 0.05
    assert results["rina-kalman:rina_tiny"].metrics["share_removed"] > 0.1
    assert results["rina:rina_tiny"].params["adaptation"]["solve"].startswith("ridge rho=0.01 over W=5")
    out = compensated_run(residual_run, results["rina:rina_tiny"])
    np.testing.assert_allclose(out.array("a_rina"), residual_run.array("tau_cmd") - out.array("yhat"))
    assert out.meta.stages[-1].name == "replay" and residual_run.meta.stages[-1].name != "replay"


def test_model_for_another_robot_is_refused(replay_files: dict[str, Path], residual_run: Run) -> None:
    alien = load_model(replay_files["alien"])
    with pytest.raises(ModelError, match="trained for robot 'spot'"):
        replay_run(residual_run, [Method("rina", alien, "alien")])


def test_method_kind_must_fit_the_model(replay_files: dict[str, Path]) -> None:
    with pytest.raises(ConfigError, match="method 'mlp' needs a 'mlp' model; 'x' is 'rina'"):
        Method("mlp", load_model(replay_files["rina"]), "x")


def test_run_without_residual_names_the_missing_group(replay_files: dict[str, Path], residual_run: Run) -> None:
    bare = Run(residual_run.table.drop(columns=[c for c in residual_run.table.columns if c.startswith("res_")]),
               residual_run.meta)  # fmt: skip
    with pytest.raises(MissingField, match="no 'res_\\*' columns"):
        replay_run(bare, [Method("zero")])


def test_cli_replay_writes_runs_and_metrics(replay_files: dict[str, Path], tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:  # fmt: skip
    run_path = replay_files["run"]
    before = sha256_file(run_path)
    out = tmp_path / "out"
    argv = ["replay", str(run_path), "--model", str(replay_files["rina"]), str(replay_files["mlp"]),
            "--law", "ls", "kalman", "--ridge", "0.01", "--kalman-r", "1", "--out", str(out)]  # fmt: skip
    assert main(argv) == 0
    assert sha256_file(run_path) == before
    metrics = json.loads((out / "metrics.json").read_text())
    per = metrics["runs"][run_path.name]
    assert set(per) == {"zero", "rina:rina_tiny", "rina-kalman:rina_tiny", "mlp:mlp_tiny"}
    assert per["rina:rina_tiny"]["rmse"] < per["zero"]["rmse"]
    assert set(per["zero"]["rmse_per_joint"]) == set(read_run(run_path).joints)
    written = read_run(out / "oood.rina_rina_tiny.parquet")
    assert written.has("yhat") and written.has("a_rina")
    md = (out / "metrics.md").read_text()
    assert "Regenerate: `rina-logs replay" in md and "share removed" in md
    # a second run refuses to overwrite
    assert main(argv) == 2
    assert "output exists" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("extra", "match"),
    [
        (["--K", "0"], "K must be an integer >= 1, got 0"),
        (["--beta", "1.5"], r"beta must lie in \(0, 1\], got 1.5"),
        (["--ridge", "-1"], "ridge must be a finite number >= 0"),
    ],
)
def test_cli_bad_configuration_is_one_line_exit_2(replay_files: dict[str, Path], tmp_path: Path,
                                                  capsys: pytest.CaptureFixture[str], extra: list[str],
                                                  match: str) -> None:  # fmt: skip
    argv = ["replay", str(replay_files["run"]), "--model", str(replay_files["rina"]), "--out", str(tmp_path), *extra]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and len(err.strip().splitlines()) == 1
    import re

    assert re.search(match, err)


def test_cli_model_for_another_robot_exit_2(replay_files: dict[str, Path], tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:  # fmt: skip
    argv = ["replay", str(replay_files["run"]), "--model", str(replay_files["alien"]), "--out", str(tmp_path)]
    assert main(argv) == 2
    assert "trained for robot 'spot'" in capsys.readouterr().err
