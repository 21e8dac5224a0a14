"""mypy sees every first-party module under its installed name: no rina_logs import is silently ``Any``."""

from __future__ import annotations

import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

PROBE = """\
import rina_logs
from rina_logs.importers.pipeline import import_log
from rina_logs.replay.open_loop import replay_run
from rina_logs.replay.twin.sim import simulate
reveal_type(import_log)
reveal_type(replay_run)
reveal_type(simulate)
reveal_type(rina_logs.replay)
"""


def test_config_keeps_missing_imports_for_third_party_only() -> None:
    mypy = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["mypy"]
    assert mypy["strict"] is True and not mypy.get("ignore_missing_imports", False)
    for override in mypy.get("overrides", []):
        modules = override["module"] if isinstance(override["module"], list) else [override["module"]]
        assert not [m for m in modules if m.split(".")[0] in ("rina_logs", "importers", "replay")], override
    # the committed symlinks that map importers/ and replay/ to their installed names
    tree = ROOT / "typecheck" / "rina_logs"
    assert (tree / "importers").resolve() == ROOT / "importers"
    assert (tree / "replay").resolve() == ROOT / "replay"
    assert (tree / "__init__.py").resolve() == ROOT / "rina_logs" / "__init__.py"


# a cold mypy over the whole import graph (~40 s); `make lint` type-checks every module (an unresolved first-party
# import fails it), and the fast variant is the configuration check above
@pytest.mark.acceptance
def test_mypy_resolves_importers_and_replay(tmp_path: Path) -> None:
    probe = tmp_path / "probe.py"
    probe.write_text(PROBE)
    cmd = [sys.executable, "-m", "mypy", "--config-file", str(ROOT / "pyproject.toml"), "--follow-imports=silent",
           "--cache-dir", str(ROOT / ".mypy_cache"), str(probe)]  # fmt: skip
    out = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=600).stdout
    assert "import-not-found" not in out and "import-untyped" not in out, out
    revealed = [line for line in out.splitlines() if "Revealed type" in line]
    assert len(revealed) == 4, out
    assert "def (path: str | pathlib.Path, tmap: rina_logs.importers.topicmap.TopicMap" in revealed[0], out
    assert "rina_logs.replay.open_loop.OpenLoopResult" in revealed[1], out
    assert "rina_logs.replay.twin.twinlog.TwinLog" in revealed[2], out
    assert "rina_logs.replay.open_loop.OpenLoopResult" in revealed[3], out  # the API function, not the package
    assert all("Any" not in line.split("Revealed type is")[1][:6] for line in revealed), out
