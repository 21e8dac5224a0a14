"""Numeric regression: the committed tiny RINA model and its recipe (scripts/regen_tiny_model.py)."""

from __future__ import annotations

from pathlib import Path

import torch
from safetensors.torch import load_file

from rina_logs.models import load_model
from tests.fixtures.scripts import load_script

DATA = Path(__file__).resolve().parents[1] / "data"


def _expected() -> dict[str, torch.Tensor]:
    return load_file(str(DATA / "tiny_rina_expected.safetensors"))


def test_committed_model_outputs_are_pinned() -> None:
    expected = _expected()
    model = load_model(DATA / "tiny_rina")
    x = expected["x"].numpy()
    torch.testing.assert_close(torch.from_numpy(model.basis(x)), expected["z"], rtol=1e-10, atol=1e-10)
    torch.testing.assert_close(torch.from_numpy(model.predict(x)), expected["y_pred"], rtol=1e-10, atol=1e-10)
    one = torch.from_numpy(model.basis_one(x[3]))
    torch.testing.assert_close(one, expected["z"][3], rtol=1e-10, atol=1e-10)


def test_recipe_retrains_to_the_committed_weights(tmp_path: Path) -> None:
    module = load_script("scripts/regen_tiny_model.py")
    fresh = load_file(str(module.build_tiny(tmp_path / "tiny") / "model.safetensors"))
    committed = load_file(str(DATA / "tiny_rina" / "model.safetensors"))
    assert fresh.keys() == committed.keys()
    for key, value in committed.items():  # float32 training; small slack for BLAS differences across machines
        torch.testing.assert_close(fresh[key], value, rtol=1e-4, atol=1e-5, msg=f"tensor {key}")
