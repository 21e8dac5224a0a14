"""CLI: dataset build / info, train rina|mlp, help texts and one-line errors with exit code 2."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from rina_logs.cli import main
from rina_logs.models import load_model


def test_build_train_and_info(run_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    runs = [str(run_dir / f"{label}.parquet") for label in ("0lb_C", "10lb_C")]
    ds = tmp_path / "ds"
    assert main(["dataset", "build", *runs, "--out", str(ds), "--features", "qdq_tau", "--block-s", "1.0"]) == 0
    out = capsys.readouterr().out
    assert "10lb_C: 1 run(s), 16.0 s" in out and "qdq_tau: d = 36" in out
    assert main(["dataset", "info", str(ds)]) == 0
    assert json.loads(capsys.readouterr().out)["d"] == 36
    model = tmp_path / "m"
    args = [
        "train",
        "rina",
        str(ds),
        "--out",
        str(model),
        "--steps",
        "6",
        "--batch",
        "64",
        "--eval-every",
        "3",
        "--threads",
        "1",
        "--lam",
        "0.1",
    ]
    assert main(args) == 0
    assert "rina: 6 steps" in capsys.readouterr().out
    loaded = load_model(model)
    assert loaded.kind == "rina" and loaded.features == "qdq_tau" and loaded.config["hyperparameters"]["lam"] == 0.1
    assert main(args) == 2
    assert "pass --force" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["dataset", "build", "{undeclared}", "--out", "{tmp}/d"], "undeclared.parquet: payload is undeclared"),
        (["dataset", "build", "{missing}", "--out", "{tmp}/d"], "none.parquet: no such file"),
        (["dataset", "build", "{good}", "--out", "{tmp}/d", "--val-fraction", "1.5"], "val_fraction must be in"),
        (["train", "mlp", "{tmp}", "--out", "{tmp}/m"], "not a dataset folder: dataset.json is missing"),
        (["evaluate", "{tmp}", "--out", "{tmp}/e"], "give at least one MODEL folder and then the DATASET folder"),
    ],
)
def test_bad_input_is_one_line_exit_2(
    argv: list[str], message: str, run_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    subs = {
        "undeclared": str(run_dir / "undeclared.parquet"),
        "missing": str(tmp_path / "none.parquet"),
        "good": str(run_dir / "0lb_C.parquet"),
        "tmp": str(tmp_path),
    }
    assert main([a.format(**subs) for a in argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and message in err and err.count("\n") == 1


@pytest.mark.parametrize("command", [["dataset", "build"], ["train"], ["evaluate"]])
def test_help_is_useful(command: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_info:
        main([*command, "--help"])
    assert exit_info.value.code == 0
    out = capsys.readouterr().out
    assert "--out" in out and len(out) > 300
