"""Regenerate the tiny RINA model the regression test pins (tests/data/tiny_rina/ + tiny_rina_expected.safetensors).

    .venv/bin/python scripts/regen_tiny_model.py

Recipe: three 6 s synthetic residual Runs at 50 Hz (0/5/10 lb centred), paper features, Ψ hidden (8, 8),
10 Algorithm-1 steps, seed 0, one torch thread. The expected file holds 8 raw inputs X with the model's
basis Z = Ψ(X) and prediction Ψ(X)·M_all. Regenerate only when a change to training is intended.
"""

from __future__ import annotations

import json
import sys
import tempfile
from pathlib import Path

import numpy as np
import torch
from safetensors.numpy import save_file

from rina_logs.datasets import DatasetOptions, build_dataset
from rina_logs.models.checkpoint import load_model, save_model
from rina_logs.models.train import TrainConfig, train

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the repository root, for tests.fixtures
from tests.fixtures.model_synthetic import SyntheticOptions, synthetic_residual_run

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data"
TINY_CONFIG = TrainConfig(
    kind="rina", steps=10, seed=0, hidden=(8, 8), batch=32, adapt_batch=20, eval_every=5, device="cpu"
)


def build_tiny(out: Path) -> Path:
    """Train the tiny model into folder ``out`` (deterministic) and return the folder."""
    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory() as tmp:
        runs = [
            synthetic_residual_run(label, SyntheticOptions(duration_s=6.0, rate_hz=50.0, seed=i))
            for i, label in enumerate(("0lb_C", "5lb_C", "10lb_C"))
        ]
        ds = build_dataset(runs, Path(tmp) / "ds", DatasetOptions(block_s=1.0, gap_s=0.05))
        result = train(ds, TINY_CONFIG, progress=False)
        result.summary = {"steps": result.summary["steps"], "final": result.summary["final"]}  # no timings
        save_model(result, ds, out, overwrite=True)
        x = ds.arrays("val")[0][:8]
    cfg = json.loads((out / "config.json").read_text())
    cfg["dataset_path"] = ""  # a temporary folder; keep the committed file stable
    (out / "config.json").write_text(json.dumps(cfg, indent=1) + "\n")
    (out / "loss.png").unlink(missing_ok=True)
    np.save(out / "inputs.npy", x)
    return out


def main() -> int:
    """Write tests/data/tiny_rina/ and tests/data/tiny_rina_expected.safetensors."""
    folder = build_tiny(DATA / "tiny_rina")
    x = np.load(folder / "inputs.npy")
    (folder / "inputs.npy").unlink()
    model = load_model(folder)
    save_file({"x": x, "z": model.basis(x), "y_pred": model.predict(x)}, str(DATA / "tiny_rina_expected.safetensors"))
    print(f"wrote {folder} and {DATA / 'tiny_rina_expected.safetensors'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
