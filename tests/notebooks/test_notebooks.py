"""The committed notebooks are what scripts/make_notebooks.py writes, executed, figures inline, numbers computed."""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path
from types import ModuleType

import nbformat
import pytest

ROOT = Path(__file__).resolve().parents[2]
NAMES = ("field_log_walkthrough", "compensator_comparison")


def _generator() -> ModuleType:
    spec = importlib.util.spec_from_file_location("make_notebooks", ROOT / "scripts" / "make_notebooks.py")
    assert spec and spec.loader
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _markdown_outputs(nb: nbformat.NotebookNode) -> list[str]:
    return [str(o["data"]["text/markdown"]) for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])
            if "text/markdown" in o.get("data", {})]  # fmt: skip


@pytest.mark.parametrize("name", NAMES)
def test_committed_notebook_is_current_and_executed(name: str) -> None:
    committed = nbformat.read(ROOT / "notebooks" / f"{name}.ipynb", as_version=4)
    fresh = _generator().build(name)
    assert [(c.cell_type, c.source) for c in committed.cells] == [(c.cell_type, c.source) for c in fresh.cells], (
        "notebook sources differ from scripts/make_notebooks.py: run `python scripts/make_notebooks.py`")
    code = [c for c in committed.cells if c.cell_type == "code"]
    assert all(isinstance(c.execution_count, int) for c in code), "committed without executing"
    counts = [c.execution_count for c in code]
    assert counts == sorted(counts), "cells were executed out of order"
    outputs = [o for c in code for o in c.get("outputs", [])]
    assert not [o for o in outputs if o.get("output_type") == "error"]
    assert any("image/png" in o.get("data", {}) for o in outputs), "no inline figure"
    assert _markdown_outputs(committed), "no computed sentence"
    # numbers belong in computed outputs: a Markdown cell states no figure (names like Go1 aside)
    for cell in committed.cells:
        if cell.cell_type == "markdown":
            text = re.sub(r"(Algorithm|Eq\.) \(?\d\)?|Go1|ROS [12]", "", cell.source)  # names, not figures
            assert not re.search(r"\d", text), f"a number in a Markdown cell: {cell.source[:80]!r}"


def test_walkthrough_ends_on_the_undeclared_effect_it_finds() -> None:
    nb = nbformat.read(ROOT / "notebooks" / "field_log_walkthrough.ipynb", as_version=4)
    last = _markdown_outputs(nb)[-1]
    assert last.startswith("Found: **joint_friction[FR leg]**") and "(undeclared)" in last


@pytest.mark.slow
def test_walkthrough_outputs_are_reproduced_by_a_fresh_run(tmp_path: Path) -> None:
    gen = _generator()
    fresh = gen.execute(gen.build("field_log_walkthrough"), tmp_path)
    committed = nbformat.read(ROOT / "notebooks" / "field_log_walkthrough.ipynb", as_version=4)
    assert _markdown_outputs(fresh) == _markdown_outputs(committed)


@pytest.mark.slow
def test_comparison_executes_with_a_figure(tmp_path: Path) -> None:
    gen = _generator()
    fresh = gen.execute(gen.build("compensator_comparison"), tmp_path)
    outputs = [o for c in fresh.cells if c.cell_type == "code" for o in c.get("outputs", [])]
    assert not [o for o in outputs if o.get("output_type") == "error"]
    assert any("image/png" in o.get("data", {}) for o in outputs)
    assert "Lowest residual error on the off-centre log" in _markdown_outputs(fresh)[-1]
