"""Acceptance (slow): train on 0/5/10 lb centred, test on 5 and 7.5 lb at F/L/FL (synthetic residual Runs).

The full figures (12 min of data, 3000 steps, or twin data with --twin) come from benchmarks/train_speed.py.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from rina_logs.datasets import DatasetOptions, build_dataset
from rina_logs.models.checkpoint import load_model, save_model
from rina_logs.models.evaluate import evaluate, summary_table
from rina_logs.models.train import TrainConfig, train
from rina_logs.robots.model import load_robot
from tests.fixtures.model_synthetic import SyntheticOptions, synthetic_residual_run

TRAIN = ("0lb_C", "5lb_C", "10lb_C")
TEST = ("5lb_F", "5lb_L", "5lb_FL", "7.5lb_F", "7.5lb_L", "7.5lb_FL")


@pytest.mark.slow
def test_rina_adapts_to_ood_payloads_better_than_the_mlp(tmp_path: Path) -> None:
    robot = load_robot()
    train_runs = [synthetic_residual_run(lb, SyntheticOptions(duration_s=120.0, seed=i), robot)
                  for i, lb in enumerate(TRAIN)]  # fmt: skip
    test_runs = [synthetic_residual_run(lb, SyntheticOptions(duration_s=30.0, seed=50 + i), robot)
                 for i, lb in enumerate(TEST)]  # fmt: skip
    ds = build_dataset(train_runs, tmp_path / "train")
    ood = build_dataset(test_runs, tmp_path / "ood", DatasetOptions(val_fraction=0.0))
    models = []
    for kind in ("rina", "mlp"):
        save_model(train(ds, TrainConfig(kind=kind, steps=1500), progress=False), ds, tmp_path / kind)
        models.append(load_model(tmp_path / kind))
    mean = summary_table(evaluate(models, ood)).loc[("OOD", "OOD mean")]
    assert mean["rina:rina"] < mean["mlp:mlp"]
    assert mean["rina:rina"] < 0.6 * mean["zero"]
    assert mean["oracle:rina"] <= mean["rina:rina"]
