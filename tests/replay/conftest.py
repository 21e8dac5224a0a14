"""Fixtures for the replay tests: synthetic residual Runs and tiny model folders in the checkpoint format."""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import numpy as np
import pytest
from safetensors.numpy import save as st_save

from rina_logs.features import feature_spec
from rina_logs.run import JOINT_NAMES, Run, write_run
from tests.fixtures.model_synthetic import SyntheticOptions, synthetic_residual_run


def write_tiny_model(folder: Path, run: Run, kind: str, *, seed: int = 0, robot_name: str | None = None) -> Path:
    """Write a small random model folder (model.safetensors, mixing.safetensors, config.json) and return it."""
    rng = np.random.default_rng(seed)
    spec = feature_spec("paper")
    names = spec.names(JOINT_NAMES)
    sizes = [len(names), 24, 24, 15 if kind == "rina" else 12]
    net = "psi" if kind == "rina" else "mlp"
    tensors = {}
    for i, (a, b) in enumerate(itertools.pairwise(sizes)):
        tensors[f"{net}.net.{2 * i}.weight"] = (rng.standard_normal((b, a)) / np.sqrt(a)).astype(np.float32)
        tensors[f"{net}.net.{2 * i}.bias"] = (0.1 * rng.standard_normal(b)).astype(np.float32)
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "model.safetensors").write_bytes(st_save(tensors))
    from rina_logs.models import build_features

    X = build_features(run, "paper")
    extra = {"x_mean": X.mean(0), "x_std": X.std(0) + 1e-6, "M_all": 0.1 * rng.standard_normal((16, 12))}
    (folder / "mixing.safetensors").write_bytes(st_save(extra))
    config = {
        "kind": kind,
        "features": "paper",
        "feature_names": names,
        "joints": list(JOINT_NAMES),
        "conditions": ["0lb_C", "5lb_C", "10lb_C"],
        "robot": {"name": robot_name or run.meta.robot.name, "model_sha256": run.meta.robot.model_sha256},
        "dataset_hash": "test",
        "normalisation": {"x_mean": X.mean(0).tolist(), "x_std": X.std(0).tolist(), "y_std": [1.0] * 12},
        "hyperparameters": {"gamma": 10.0, "ridge": 1e-3},
    }
    (folder / "config.json").write_text(json.dumps(config))
    return folder


@pytest.fixture(scope="session")
def residual_run() -> Run:
    """Return a 6 s, 500 Hz synthetic residual Run with an out-of-distribution payload (7.5 lb front)."""
    return synthetic_residual_run("7.5lb_F", SyntheticOptions(duration_s=6.0, rate_hz=500.0, seed=3))


@pytest.fixture(scope="session")
def replay_files(tmp_path_factory: pytest.TempPathFactory, residual_run: Run) -> dict[str, Path]:
    """Return paths of a residual Run file and tiny rina / mlp / other-robot model folders."""
    root = tmp_path_factory.mktemp("replay")
    run_path = write_run(residual_run, root / "oood.parquet")
    return {
        "run": run_path,
        "rina": write_tiny_model(root / "rina_tiny", residual_run, "rina"),
        "mlp": write_tiny_model(root / "mlp_tiny", residual_run, "mlp", seed=1),
        "alien": write_tiny_model(root / "alien", residual_run, "rina", robot_name="spot"),
    }
