"""Evaluation: adaptation/scoring disjoint, zero baseline exact, oracle is a floor, ID/OOD grouping, CLI."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from rina_logs.cli import main
from rina_logs.datasets import Dataset
from rina_logs.errors import ConfigError
from rina_logs.models.checkpoint import TrainedModel
from rina_logs.models.evaluate import evaluate, fit_mixing, summary_table


def test_fit_mixing_recovers_a_linear_map_and_clips_in_normalised_units() -> None:
    rng = np.random.default_rng(0)
    z = np.hstack([rng.normal(size=(400, 15)), np.ones((400, 1))])
    m_true = rng.normal(size=(16, 12))
    scale = np.linspace(0.5, 3.0, 12)
    np.testing.assert_allclose(fit_mixing(z, z @ m_true, 1e-9, None, scale), m_true, atol=1e-6)
    clipped = fit_mixing(z, z @ m_true, 1e-9, 1.0, scale)
    assert np.linalg.norm(clipped / scale) == pytest.approx(1.0)


def test_scores_only_later_samples(models: dict[str, TrainedModel], ood_dataset: Dataset) -> None:
    result = evaluate(list(models.values()), ood_dataset, adapt_s=2.0)
    rows = ood_dataset.rows("all")
    t = rows["t"].to_numpy()
    scored = t >= t.min() + 2.0
    allj = result[result["joint"] == "all"].set_index("method")
    assert set(allj["group"]) == {"OOD"} and set(allj["split"]) == {"all"}
    assert allj["n_adapt"].iloc[0] == int((~scored).sum()) and allj["n_scored"].iloc[0] == int(scored.sum())
    y = rows[ood_dataset.y_columns].to_numpy()[scored]
    assert allj.loc["zero", "rmse"] == pytest.approx(float(np.sqrt((y**2).mean())), rel=1e-12)
    per_joint = result[(result["method"] == "zero") & (result["joint"] == "FR_calf")]["rmse"].iloc[0]
    assert per_joint == pytest.approx(float(np.sqrt((y[:, 2] ** 2).mean())), rel=1e-12)
    rina_name = next(m for m in allj.index if m.startswith("rina:"))
    oracle_name = rina_name.replace("rina:", "oracle:")
    assert allj.loc[oracle_name, "rmse"] <= allj.loc[rina_name, "rmse"] + 1e-9  # hindsight fit is the floor
    assert allj.loc[rina_name, "rmse"] < allj.loc["zero", "rmse"]


def test_own_dataset_scores_validation_rows(models: dict[str, TrainedModel], dataset: Dataset) -> None:
    result = evaluate([models["rina"]], dataset)
    allj = result[(result["joint"] == "all") & (result["method"] == "zero")]
    assert set(allj["group"]) == {"ID"} and set(allj["split"]) == {"val"}
    val = dataset.rows("val")
    for _, row in allj.iterrows():
        ci = dataset.meta.conditions.index(row["condition"])
        assert row["n_adapt"] + row["n_scored"] == int((val["condition"] == ci).sum())
    table = summary_table(result)
    assert ("ID", "ID mean") in table.index
    assert table.loc[("ID", "ID mean"), "zero"] == pytest.approx(allj["rmse"].mean())


def test_too_long_adaptation_window_is_refused(models: dict[str, TrainedModel], ood_dataset: Dataset) -> None:
    with pytest.raises(ConfigError, match=r"condition '7\.5lb_FL' \(all split\) has .* scored samples"):
        evaluate([models["rina"]], ood_dataset, adapt_s=100.0)


def test_cli_writes_tables(
    models: dict[str, TrainedModel], ood_dataset: Dataset, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    paths = [str(m.path) for m in models.values()]
    assert main(["evaluate", *paths, str(ood_dataset.path), "--out", str(tmp_path / "ev")]) == 0
    out = capsys.readouterr().out
    assert "| OOD | 7.5lb_FL |" in out and "oracle:rina" in out
    summary = pd.read_csv(tmp_path / "ev" / "summary.csv")
    assert {"zero", "rina:rina", "oracle:rina", "mlp:mlp"} <= set(summary.columns)
    assert main(["evaluate", *paths, str(ood_dataset.path), "--out", str(tmp_path / "ev")]) == 2
    assert "pass --force" in capsys.readouterr().err


@pytest.mark.parametrize("kind", ["rina-online", "rina-kalman"])
def test_on_the_go_rows_are_causal(models: dict[str, TrainedModel], kind: str) -> None:
    """Changing the residual at a scored row never changes the prediction at that row or before it."""
    from rina_logs.models.evaluate import Method, _predict

    rina = next(m for m in models.values() if m.kind == "rina")
    rng = np.random.default_rng(3)
    n, d = 400, len(rina.x_mean)
    x = rng.normal(size=(n, d))
    y = rng.normal(size=(n, 12))
    adapt, score = np.arange(0, 100), np.arange(100, n)
    method = Method(f"{kind}:m", kind, rina)
    base = _predict(method, x, y, adapt, score)
    y2 = y.copy()
    y2[250] += 50.0
    moved = _predict(method, x, y2, adapt, score)
    np.testing.assert_array_equal(moved[: 250 - 100 + 1], base[: 250 - 100 + 1])
    assert np.abs(moved[250 - 100 + 1 :] - base[250 - 100 + 1 :]).max() > 0
