"""Fixtures for tests/models: small synthetic residual Runs, a dataset built from them, tiny trained models."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
import torch

from rina_logs.datasets import Dataset, DatasetOptions, build_dataset
from rina_logs.models.checkpoint import TrainedModel, load_model, save_model
from rina_logs.models.train import TrainConfig, train
from rina_logs.robots.model import RobotModel, load_robot
from rina_logs.run import PayloadInfo, Run, read_run, write_run
from tests.fixtures.model_synthetic import SyntheticOptions, synthetic_residual_run

TRAIN_LABELS = ("0lb_C", "5lb_C", "10lb_C")
SMALL = SyntheticOptions(duration_s=16.0, rate_hz=100.0)
TINY = {"hidden": (24, 24), "batch": 128, "adapt_batch": 50, "eval_every": 20}
torch.set_num_threads(1)  # the test machine is shared: OpenMP threads spinning on busy cores cost ~5x


@pytest.fixture(scope="session")
def tiny() -> dict[str, object]:
    """Return the tiny-network training options the tests use."""
    return dict(TINY)


@pytest.fixture(scope="session")
def robot() -> RobotModel:
    """Return the bundled Go1 model."""
    return load_robot()


@pytest.fixture(scope="session")
def run_dir(tmp_path_factory: pytest.TempPathFactory, robot: RobotModel) -> Path:
    """Return a folder of synthetic residual Runs: the training labels, an OOD one and an undeclared one."""
    root = tmp_path_factory.mktemp("runs")
    for i, label in enumerate((*TRAIN_LABELS, "7.5lb_FL")):
        run = synthetic_residual_run(label, dataclasses.replace(SMALL, seed=i), robot)
        write_run(run, root / f"{label}.parquet")
    undeclared = synthetic_residual_run("5lb_C", dataclasses.replace(SMALL, duration_s=4.0), robot)
    undeclared.meta.payload = PayloadInfo()
    write_run(undeclared, root / "undeclared.parquet")
    return root


@pytest.fixture(scope="session")
def train_runs(run_dir: Path) -> list[Run]:
    """Return the three training-condition Runs, read back from disk."""
    return [read_run(run_dir / f"{label}.parquet") for label in TRAIN_LABELS]


@pytest.fixture(scope="session")
def dataset(train_runs: list[Run], tmp_path_factory: pytest.TempPathFactory) -> Dataset:
    """Return a dataset of the training Runs (paper features)."""
    return build_dataset(train_runs, tmp_path_factory.mktemp("ds") / "train", DatasetOptions(block_s=2.0))


@pytest.fixture(scope="session")
def ood_dataset(run_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> Dataset:
    """Return a dataset of the 7.5 lb FL Run (all rows in train, none in validation)."""
    return build_dataset(
        [read_run(run_dir / "7.5lb_FL.parquet")],
        tmp_path_factory.mktemp("ds") / "ood",
        DatasetOptions(val_fraction=0.0),
    )


def _trained(kind: str, ds: Dataset, root: Path, steps: int) -> TrainedModel:
    result = train(ds, TrainConfig(kind=kind, steps=steps, **TINY), progress=False)  # type: ignore[arg-type]
    save_model(result, ds, root / kind)
    return load_model(root / kind)


@pytest.fixture(scope="session")
def models(dataset: Dataset, tmp_path_factory: pytest.TempPathFactory) -> dict[str, TrainedModel]:
    """Return a tiny RINA and a tiny MLP trained briefly on ``dataset``."""
    root = tmp_path_factory.mktemp("models")
    return {kind: _trained(kind, dataset, root, 80) for kind in ("rina", "mlp")}
