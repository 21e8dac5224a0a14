"""Checkpoints: files written, numpy inference equals torch, single-sample path, compatibility errors."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import torch

from rina_logs.datasets import Dataset
from rina_logs.errors import ModelError, OutputExists
from rina_logs.models import load_model
from rina_logs.models.checkpoint import TrainedModel, save_model
from rina_logs.models.networks import BasisNet
from rina_logs.models.train import TrainConfig, train
from rina_logs.run import RobotInfo, Run


def test_folder_contents_and_config(models: dict[str, TrainedModel]) -> None:
    root = models["rina"].path
    assert root is not None
    assert {"model.safetensors", "mixing.safetensors", "config.json", "loss.csv", "loss.png"} <= {
        p.name for p in root.iterdir()
    }
    cfg = json.loads((root / "config.json").read_text())
    assert cfg["kind"] == "rina" and cfg["features"] == "paper" and len(cfg["robot"]["model_sha256"]) == 64
    assert cfg["hyperparameters"]["lam"] == pytest.approx(0.048) and cfg["hyperparameters"]["gamma"] == 10.0
    curves = pd.read_csv(root / "loss.csv")
    assert list(curves.columns) == ["step", "loss", "mse", "ce", "clipped", "m_norm", "val_mse"]
    assert curves["step"].iloc[-1] == 80 and curves["clipped"].between(0, 1).all() and (curves["m_norm"] > 0).all()
    assert (root / "loss.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_numpy_inference_matches_torch(models: dict[str, TrainedModel], dataset: Dataset) -> None:
    model = models["rina"]
    x, _, _ = dataset.arrays("val")
    net = BasisNet(45, tuple(model.config["hyperparameters"]["hidden"]), 16)
    from safetensors.torch import load_file

    assert model.path is not None
    state = {
        k.removeprefix("psi."): v
        for k, v in load_file(model.path / "model.safetensors").items()
        if k.startswith("psi.")
    }
    net.load_state_dict(state)
    with torch.no_grad():
        expected = net(torch.tensor((x - model.x_mean) / model.x_std, dtype=torch.float32)).numpy()
    z = model.basis(x)
    np.testing.assert_allclose(z, expected, rtol=1e-4, atol=1e-4)
    assert z.shape == (len(x), 16) and np.all(z[:, -1] == 1.0)


def test_single_sample_path_matches_batch(models: dict[str, TrainedModel], dataset: Dataset) -> None:
    x, _, _ = dataset.arrays("val")
    rina, mlp = models["rina"], models["mlp"]
    for i in (0, 17, len(x) - 1):
        np.testing.assert_allclose(rina.basis_one(x[i]), rina.basis(x[i : i + 1])[0], rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(mlp.predict_one(x[i]), mlp.predict(x[i : i + 1])[0], rtol=1e-12, atol=1e-12)
        m = rina.mixing["M_train"][1]
        np.testing.assert_allclose(rina.predict_one(x[i], m), rina.basis(x[i : i + 1])[0] @ m, rtol=1e-12)
    np.testing.assert_allclose(rina.predict(x[:5]), rina.basis(x[:5]) @ rina.mixing["M_all"])
    with pytest.raises(ModelError, match=r"basis\(\) needs a 'rina' model; this one is 'mlp'"):
        mlp.basis(x[:2])
    with pytest.raises(ModelError, match=r"expects X of shape \(N, 45\) \('paper' features\), got \(2, 36\)"):
        rina.basis(x[:2, :36])


def test_compatibility_is_checked(models: dict[str, TrainedModel], dataset: Dataset, train_runs: list[Run]) -> None:
    model = models["rina"]
    model.check_compatible(dataset)
    model.check_compatible(train_runs[0])
    other_features = dataclasses.replace(
        dataset.meta, features="qdq_tau", feature_names=dataset.meta.feature_names[:36]
    )
    with pytest.raises(ModelError, match=r"model uses features 'paper' \(45\), the dataset has 'qdq_tau' \(36\)"):
        model.check_compatible(other_features)
    meta = dataclasses.replace(train_runs[0].meta, robot=RobotInfo(name="a1", model_sha256="ab" * 32))
    with pytest.raises(ModelError, match=r"trained for robot 'go1' .* the data is for 'a1'"):
        model.check_compatible(meta)


def test_bad_folders_are_model_errors(tmp_path: Path, models: dict[str, TrainedModel], dataset: Dataset) -> None:
    with pytest.raises(ModelError, match="not a model folder"):
        load_model(tmp_path)
    src = models["mlp"].path
    assert src is not None
    for name in ("model.safetensors", "mixing.safetensors", "config.json"):
        (tmp_path / name).write_bytes((src / name).read_bytes())
    (tmp_path / "model.safetensors").write_bytes(b"not safetensors")
    with pytest.raises(ModelError, match="cannot load model"):
        load_model(tmp_path)
    result = train(dataset, TrainConfig(kind="mlp", steps=1, hidden=(8,), batch=16), progress=False)
    with pytest.raises(OutputExists, match=r"model folder exists and is not empty$"):
        save_model(result, dataset, src)


def test_predictions_are_in_newton_metres(models: dict[str, TrainedModel], dataset: Dataset) -> None:
    # both kinds train on y/σ_y; their predictions must come back in N·m (best-fit gain of ŷ on y near 1)
    x, y, _ = dataset.arrays("train")
    for kind, model in models.items():
        pred = model.predict(x)
        gain = float((pred * y).sum() / (pred * pred).sum())
        assert 0.8 < gain < 1.25, kind
        assert np.sqrt(((y - pred) ** 2).mean()) < np.sqrt((y**2).mean()), kind
    mlp = models["mlp"]
    net_state = {k.removeprefix("mlp."): v for k, v in _weights(mlp).items()}
    from rina_logs.models.networks import ResidualMLP

    net = ResidualMLP(45, tuple(mlp.config["hyperparameters"]["hidden"]), 12)
    net.load_state_dict(net_state)
    with torch.no_grad():
        raw = net(torch.tensor((x[:20] - mlp.x_mean) / mlp.x_std, dtype=torch.float32)).numpy()
    y_std = np.asarray(dataset.meta.normalisation["y_std"])
    np.testing.assert_allclose(mlp.predict(x[:20]), raw * y_std, rtol=1e-4, atol=1e-4)


def _weights(model: TrainedModel) -> dict[str, torch.Tensor]:
    from safetensors.torch import load_file

    assert model.path is not None
    return load_file(model.path / "model.safetensors")
