"""Models trained on data from the twin before the go1 preset are flagged in the loop."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

from rina_logs.replay.compensators import stale_twin_models
from rina_logs.replay.twin.twinlog import twin_version

# twin_version() of the twin before the go1 preset (commit 0bd32e6): models trained on its data must be flagged
PRE_GO1_TWIN_VERSION = "ef5848a07a5d"


def test_models_trained_on_the_pre_go1_twin_are_flagged(replay_files: dict[str, Path], tmp_path: Path) -> None:
    assert twin_version() != PRE_GO1_TWIN_VERSION
    old = tmp_path / "old"
    shutil.copytree(replay_files["rina"], old)
    cfg = json.loads((old / "config.json").read_text())
    cfg["twin_versions"] = [PRE_GO1_TWIN_VERSION]
    (old / "config.json").write_text(json.dumps(cfg))
    (warning,) = stale_twin_models([f"rina:{old}"])
    assert PRE_GO1_TWIN_VERSION in warning and "re-record and retrain" in warning
