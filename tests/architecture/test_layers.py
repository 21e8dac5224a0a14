"""The architecture contract: the tree keeps its layers, and the check catches a back edge and an unlayered module.

Each case runs ``scripts/check_layers.py`` as a user would (a subprocess), on the checkout or on a copy of its
sources with one deliberate fault added.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "scripts" / "check_layers.py"


def _check(root: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, str(SCRIPT), "--root", str(root)], capture_output=True, text=True, timeout=120, cwd=root
    )


def _copy_sources(dest: Path) -> Path:
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc")
    for folder in ("rina_logs", "importers", "replay"):
        shutil.copytree(ROOT / folder, dest / folder, ignore=ignore)
    shutil.copy2(ROOT / "pyproject.toml", dest / "pyproject.toml")
    return dest


def test_the_tree_keeps_every_contract() -> None:
    proc = _check(ROOT)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "Contracts: 2 kept, 0 broken." in proc.stdout
    assert "in no layer" not in proc.stdout


def test_a_back_edge_and_an_unlayered_module_fail(tmp_path: Path) -> None:
    tree = _copy_sources(tmp_path / "tree")
    config = tree / "rina_logs" / "estimation" / "config.py"
    config.write_text(config.read_text() + "\nimport rina_logs.diagnose.fit  # a deliberate back edge\n")
    twin = tree / "replay" / "twin" / "sim.py"
    # replay/ is mapped to rina_logs.replay by package-dir: the check must see it under that name
    twin.write_text(twin.read_text() + "\nfrom rina_logs.importers import pipeline  # the twin reading logs\n")
    (tree / "rina_logs" / "newstage.py").write_text('"""A module nobody placed in a layer."""\n')
    proc = _check(tree)
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert "Contracts: 0 kept, 2 broken." in proc.stdout
    assert "rina_logs.estimation is not allowed to import rina_logs.diagnose" in proc.stdout
    assert "rina_logs.estimation.config -> rina_logs.diagnose.fit" in proc.stdout
    assert "rina_logs.replay.twin.sim -> rina_logs.importers.pipeline" in proc.stdout
    assert "in no layer of contract 'flow': rina_logs.newstage" in proc.stdout
    assert (ROOT / "rina_logs" / "newstage.py").exists() is False  # the checkout itself was not touched
