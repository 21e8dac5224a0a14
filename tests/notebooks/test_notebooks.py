"""The notebooks execute top to bottom on the shipped sample logs and produce their figures."""

from __future__ import annotations

from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize(("name", "figure"), [("field_log_walkthrough", "walkthrough_residual.png"),
                                              ("compensator_comparison", "comparison_yhat.png")])
def test_notebook_executes(name: str, figure: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("RINA_LOGS_ROOT", str(ROOT))
    monkeypatch.setenv("RINA_LOGS_NB_OUT", str(tmp_path))
    monkeypatch.setenv("RERUN_ANALYTICS", "0")
    monkeypatch.setenv("MPLBACKEND", "Agg")
    nb = nbformat.read(ROOT / "notebooks" / f"{name}.ipynb", as_version=4)
    NotebookClient(nb, timeout=300, kernel_name="python3", resources={"metadata": {"path": str(ROOT / "notebooks")}}).execute()
    assert (tmp_path / figure).stat().st_size > 10_000
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", []) if o.get("output_type") == "error"]
    assert errors == []
