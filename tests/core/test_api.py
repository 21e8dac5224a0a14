"""The Python API (``import rina_logs``): lazy, complete, the README's example runs, the CLI's rules shared."""

from __future__ import annotations

import ast
import dataclasses
import inspect
import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import rina_logs
from rina_logs.cli import main
from rina_logs.errors import OutputExists, RobotModelMissing
from rina_logs.robots.model import default_model_path, robot_path_for
from rina_logs.run import read_run, write_run

ROOT = Path(__file__).resolve().parents[2]
HEAVY = ("torch", "mujoco", "rerun", "pinocchio", "scipy.signal")


def _loaded_after(code: str) -> list[str]:
    probe = f"import sys; {code}; print(__import__('json').dumps([m for m in {HEAVY!r} if m in sys.modules]))"
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True, timeout=120)
    loaded: list[str] = json.loads(out.stdout.strip().splitlines()[-1])
    return loaded


def test_import_is_light() -> None:
    # importing the package, and reaching Run I/O through it, loads none of the heavy stacks
    assert _loaded_after("import rina_logs as rl; rl.read_run; rl.write_run; rl.Run") == []


def test_all_names_resolve() -> None:
    assert set(rina_logs.__all__) >= {"read_run", "write_run", "import_log", "estimate", "build_dataset", "train",
                                      "load_model", "replay", "compare", "diagnose", "view"}  # fmt: skip
    for name in rina_logs.__all__:
        obj = getattr(rina_logs, name)
        assert obj is not None
        if getattr(obj, "__module__", "") == "rina_logs._api":
            assert (obj.__doc__ or "").split("\n")[0].startswith("Return"), name
    assert set(rina_logs.__all__) <= set(dir(rina_logs))
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        _ = rina_logs.nope  # type: ignore[attr-defined]


def _readme_block() -> str:
    text = (ROOT / "README.md").read_text()
    section = text.split("## From Python", 1)[1]
    match = re.search(r"```python\n(.*?)```", section, re.S)
    assert match is not None, "README 'From Python' has no python block"
    return match.group(1)


def test_readme_example_is_short_and_calls_the_api_as_it_is() -> None:
    # the fast variant of the run below: one import, <= 6 lines, every name in the API, every keyword accepted
    code = _readme_block()
    lines = [ln for ln in code.splitlines() if ln.strip()]
    assert len(lines) <= 6 and sum(ln.startswith("import ") for ln in lines) == 1
    calls = [n for n in ast.walk(ast.parse(code)) if isinstance(n, ast.Call) and isinstance(n.func, ast.Attribute)]
    api = [c for c in calls if isinstance(c.func.value, ast.Name) and c.func.value.id == "rl"]  # type: ignore[attr-defined]
    assert {c.func.attr for c in api} >= {"import_log", "estimate", "train", "build_dataset", "replay"}  # type: ignore[attr-defined]
    for call in api:
        name = call.func.attr  # type: ignore[attr-defined]
        assert name in rina_logs.__all__, name
        params = inspect.signature(getattr(rina_logs, name)).parameters
        named = set(params)
        if name == "train":  # its **options are TrainConfig fields
            from rina_logs.models.train import TrainConfig

            named |= {f.name for f in dataclasses.fields(TrainConfig)}
        for kw in call.keywords:
            assert kw.arg in named, f"rl.{name} has no argument {kw.arg!r}"
        positional = [p for p in params.values() if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)]
        assert len(call.args) <= len(positional), name


@pytest.mark.acceptance  # ~40 s: three twin logs, two estimates, a training; the fast variant is above
def test_readme_example_runs(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                             capsys: pytest.CaptureFixture[str]) -> None:  # fmt: skip
    from rina_logs.replay.twin.scenarios import get_scenario
    from rina_logs.replay.twin.sim import simulate

    code = _readme_block()
    lines = [ln for ln in code.splitlines() if ln.strip()]
    assert len(lines) <= 6 and sum(ln.startswith("import ") for ln in lines) == 1
    for payload in ("0lb", "10lb", "5lb"):  # the logs the example names, written by the twin
        simulate(get_scenario(payload), duration=3.0, seed=0).write(tmp_path / f"walk_{payload}.mcap")
    monkeypatch.chdir(tmp_path)
    exec(compile(code, "README.md", "exec"), {})
    printed = capsys.readouterr().out
    share = re.search(r"RINA removes (-?\d+)% of the held-out residual", printed)
    assert share is not None, printed
    model = rina_logs.load_model(tmp_path / "model")
    assert model.kind == "rina" and sorted(model.conditions) == ["0lb", "10lb"]


def test_estimate_robot_rule_shared_with_cli(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from rina_logs.robots.model import load_robot
    from tests.fixtures.model_synthetic import SyntheticOptions, synthetic_residual_run

    run = synthetic_residual_run("5lb_C", SyntheticOptions(duration_s=2.0, rate_hz=100.0), load_robot())
    assert robot_path_for(run) == default_model_path()
    run.meta.robot.name, run.meta.robot.model_path = "spot", "/nowhere/spot.urdf"
    path = write_run(run, tmp_path / "spot.parquet")
    with pytest.raises(RobotModelMissing, match="robot 'spot'") as exc:
        rina_logs.estimate(read_run(path))
    assert "--robot" not in str(exc.value)  # the library says what is wrong; the CLI names the flag
    for argv in (["estimate", str(path), "--out", str(tmp_path / "est")],
                 ["diagnose", str(path), "--out", str(tmp_path / "diag")]):  # fmt: skip
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "robot 'spot'" in err
        assert err.rstrip().endswith("pass --robot PATH (MJCF or URDF)")
    assert robot_path_for(read_run(path), default_model_path()) == default_model_path()


def test_library_errors_name_no_flag(tmp_path: Path) -> None:
    from rina_logs.robots.model import load_robot
    from tests.fixtures.model_synthetic import SyntheticOptions, synthetic_residual_run

    run = synthetic_residual_run("0lb_C", SyntheticOptions(duration_s=2.0, rate_hz=100.0), load_robot())
    target = write_run(run, tmp_path / "r.parquet")
    with pytest.raises(OutputExists) as exc:
        rina_logs.write_run(run, target)
    assert str(exc.value) == f"{target}: output exists" and exc.value.replaceable
    with pytest.raises(OutputExists, match="refusing to overwrite an input file") as exc:
        rina_logs.write_run(run, target, inputs=[target], overwrite=True)
    assert not exc.value.replaceable
    (tmp_path / "ds").mkdir()
    (tmp_path / "ds" / "x").write_text("x")
    with pytest.raises(OutputExists, match=r"dataset folder exists and is not empty$"):
        rina_logs.build_dataset([target], tmp_path / "ds")
    with pytest.raises(rina_logs.RinaLogsError, match=r"unknown option.*blocks"):
        rina_logs.build_dataset([target], tmp_path / "ds2", blocks=3)


def test_import_logs_expands_folders(tmp_path: Path) -> None:
    from rina_logs.replay.twin.scenarios import get_scenario
    from rina_logs.replay.twin.sim import simulate

    log = simulate(get_scenario("mount"), duration=1.0, seed=0)
    folder = tmp_path / "logs"
    log.write(folder / "a.mcap")
    log.write(folder / "b.csv")
    runs = rina_logs.import_logs(folder)
    assert [Path(r.meta.sources[0].path).name for r in runs] == ["a.mcap", "b.csv"]
    single = rina_logs.import_log(folder / "a.mcap")
    np.testing.assert_array_equal(single.array("q"), runs[0].array("q"))
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(rina_logs.RinaLogsError, match="empty: folder holds no logs"):
        rina_logs.import_logs([folder, empty])


def test_api_names_survive_same_named_subpackages() -> None:
    import importlib

    importlib.import_module("rina_logs.replay.open_loop")
    importlib.import_module("rina_logs.diagnose.pipeline")
    assert rina_logs.replay.__module__ == "rina_logs._api" and rina_logs.diagnose.__module__ == "rina_logs._api"
    from rina_logs.replay.open_loop import replay_run  # the subpackages still import as before

    assert callable(replay_run)


def test_subpackages_import_with_as_beside_their_api_functions() -> None:
    # ``import a.b.c as x`` looks b up on a and c on b: b is the API function here, so it must answer for c too
    code = (
        "import inspect\n"
        "import rina_logs.replay.twin.presets as p\n"
        "import rina_logs.diagnose.pipeline as d\n"
        "import rina_logs as rl\n"
        "assert p.__name__ == 'rina_logs.replay.twin.presets' and d.__name__ == 'rina_logs.diagnose.pipeline'\n"
        "assert rl.replay.__module__ == 'rina_logs._api' and 'models' in inspect.signature(rl.replay).parameters\n"
        "assert rl.diagnose.__doc__ and callable(rl.diagnose)\n"
        "try:\n"
        "    rl.replay.no_such_name\n"
        "except AttributeError as err:\n"
        "    assert 'no_such_name' in str(err)\n"
        "else:\n"
        "    raise SystemExit('no AttributeError')\n"
    )
    import subprocess
    import sys

    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
