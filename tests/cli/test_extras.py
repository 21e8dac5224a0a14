"""Optional extras: the base install works without torch, MuJoCo and rerun; a missing extra is one line naming it.

The packages are refused for real in a fresh interpreter by a meta-path finder placed before every other one
(as if they were not installed), and the CLI entry point runs there.
"""

from __future__ import annotations

import dataclasses
import json
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from rina_logs._optional import DISTRIBUTION, EXTRAS, requires_extra
from rina_logs.errors import MissingExtra, RinaLogsError
from rina_logs.replay.twin.writers import write_log

from .conftest import streams

ROOT = Path(__file__).resolve().parents[2]
# A fresh interpreter in which the listed top-level modules cannot be imported; it runs each argv with
# rina_logs.cli.main and prints one JSON line: the exit codes and the blocked modules anything asked for.
CHILD = """
import json, sys
blocked, runs = set(sys.argv[1].split(",")), json.loads(sys.argv[2])
asked = set()

class Refuse:
    def find_spec(self, name, path=None, target=None):
        top = name.partition(".")[0]
        if top in blocked:
            asked.add(top)
            raise ModuleNotFoundError(f"No module named {name!r}", name=name)
        return None

sys.meta_path.insert(0, Refuse())
from rina_logs.cli import main
codes = [main(argv) for argv in runs]
loaded = sorted(m for m in sys.modules if m.partition(".")[0] in blocked)
print(json.dumps({"codes": codes, "asked": sorted(asked), "loaded": loaded}))
"""


def _name(requirement: str) -> str:
    return re.split(r"[\[<>=!~;, ]", requirement, maxsplit=1)[0]


ALL = ("torch", "safetensors", "mujoco", "quadprog", "rerun")


def _blocked(blocked: tuple[str, ...], runs: list[list[str]], cwd: Path) -> tuple[dict[str, list[object]], list[str]]:
    proc = subprocess.run(
        [sys.executable, "-c", CHILD, ",".join(blocked), json.dumps(runs)],
        capture_output=True, text=True, timeout=600, check=False, cwd=cwd,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    assert result["loaded"] == [], result  # nothing got past the finder
    return result, [line for line in proc.stderr.splitlines() if line.startswith(("error", "internal error"))]


EXTRA_LINES = [
    "error: the twin needs mujoco: pip install 'rina-logs[twin]'",
    "error: training and trained models need torch: pip install 'rina-logs[train]'",
    "error: the viewer needs mujoco: pip install 'rina-logs[view]'",
]


def _extras_argv(tmp_path: Path, dataset: Path, run: Path) -> list[list[str]]:
    return [
        ["twin", "run", "--scenario", "mount", "--duration", "1", "--out", str(tmp_path / "twin.mcap")],
        ["train", "rina", str(dataset), "--out", str(tmp_path / "model")],
        ["view", str(run), "--save", str(tmp_path / "view.rrd")],
    ]


def _nothing_written(tmp_path: Path) -> bool:
    return not any((tmp_path / name).exists() for name in ("twin.mcap", "model", "view.rrd"))


def test_without_extras_import_and_inspect_work_and_each_extra_is_named(raw_log: Path, tmp_path: Path) -> None:
    run = tmp_path / "runs" / "walk.parquet"
    runs = [["import", str(raw_log), "--out", str(run.parent)], ["inspect", str(run)]]
    result, errors = _blocked(ALL, runs + _extras_argv(tmp_path, tmp_path / "no_dataset", run), tmp_path)
    assert result["codes"] == [0, 0, 2, 2, 2], errors
    assert errors == EXTRA_LINES
    assert run.is_file() and _nothing_written(tmp_path)


@pytest.mark.acceptance  # the fast variant above stops before estimate (~15 s here for its compiled kernels)
def test_base_install_imports_estimates_and_builds_datasets_and_each_extra_is_named(tmp_path: Path) -> None:
    meta = {"payload": {"label": "5lb"}, "terrain": "flat", "scenario": "extras-test"}
    raw_log = write_log(tmp_path / "logs" / "walk.mcap", dataclasses.replace(streams(seconds=2.0), metadata=meta))
    runs, est, ds = tmp_path / "runs", tmp_path / "est", tmp_path / "ds"
    run = est / "walk.parquet"
    chain = [
        ["import", str(raw_log), "--out", str(runs)],
        ["estimate", str(runs), "--out", str(est)],
        ["inspect", str(run)],
        ["dataset", "build", str(est), "--out", str(ds)],
    ]
    result, errors = _blocked(ALL, chain + _extras_argv(tmp_path, ds, run), tmp_path)
    assert result["codes"] == [0, 0, 0, 0, 2, 2, 2], errors
    assert errors == EXTRA_LINES
    assert run.is_file() and (ds / "dataset.json").is_file()
    assert _nothing_written(tmp_path)


def test_view_with_mujoco_but_without_rerun_names_rerun_sdk(run_file: Path, tmp_path: Path) -> None:
    result, errors = _blocked(("rerun",), [["view", str(run_file), "--save", str(tmp_path / "v.rrd")]], tmp_path)
    assert result["codes"] == [2]
    assert result["asked"] == ["rerun"]
    assert errors == ["error: the viewer needs rerun-sdk: pip install 'rina-logs[view]'"]


def test_missing_extra_is_a_rina_logs_error_and_an_import_error() -> None:
    with pytest.raises(MissingExtra) as err, requires_extra("twin"):
        raise ModuleNotFoundError("No module named 'mujoco._structs'", name="mujoco._structs")
    assert isinstance(err.value, RinaLogsError) and isinstance(err.value, ImportError)
    assert str(err.value) == "the twin needs mujoco: pip install 'rina-logs[twin]'"


def test_a_module_outside_the_extra_keeps_its_own_error() -> None:
    # a broken dependency of mujoco is not "install the twin extra": the real cause must stay visible
    with pytest.raises(ModuleNotFoundError) as err, requires_extra("twin"):
        raise ModuleNotFoundError("No module named 'glfw'", name="glfw")
    assert not isinstance(err.value, MissingExtra)
    assert err.value.name == "glfw"


def test_pyproject_extras_are_the_table_the_errors_use() -> None:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    extras = project["optional-dependencies"]
    base = {_name(r) for r in project["dependencies"]}
    for extra, (_, modules) in EXTRAS.items():
        dists = {_name(r) for r in extras[extra]}
        assert dists == {DISTRIBUTION.get(m, m) for m in modules}, extra
        assert not dists & base, f"{extra}: {dists & base} is also in the base install"
    assert extras["all"] == [f"rina-logs[{','.join(sorted(EXTRAS))}]"]
    assert "rina-logs[all]" in extras["dev"]  # make (and the lock) install everything
