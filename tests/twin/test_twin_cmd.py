"""`rina-logs twin list` and `rina-logs twin run` through the CLI entry point (the real WBIC controller)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rina_logs.cli import main
from rina_logs.importers.pipeline import import_log
from rina_logs.importers.presets import get_preset


def test_list_shows_every_building_block(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["twin", "list"]) == 0
    out = capsys.readouterr().out
    for needle in (
        "7.5lb-FL",
        "10lb-drop",
        "outdoor-gravel",
        "gravel",
        "indoor",
        "63.0 s",
        "realistic",
        "joint_friction",
        "motor_scale",
        "command_delay",
        "link_mass",
    ):
        assert needle in out
    assert "none" in out.split("compensators: ")[1].split(", ")


def test_run_walks_and_writes_a_log(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "walk.db3"
    code = main(
        [
            "twin",
            "run",
            "--scenario",
            "7.5lb-F",
            "--profile",
            "forward",
            "--duration",
            "3",
            "--effect",
            "joint_friction:joints=FR_*,coulomb=0.2",
            "--undeclared",
            "--undeclared-payload",
            "--no-progress",
            "--out",
            str(out),
        ]
    )
    assert code == 0
    line = capsys.readouterr().out.strip()
    assert line.startswith("7.5lb-F: 3.00 s simulated, no fall, tracking RMSE linear") and "wrote" in line
    run = import_log(out, get_preset("ros2-standard"))
    assert not run.meta.payload.declared
    # the hidden payload and friction, then the go1 preset's own joint friction and armature (ground truth too)
    expected = [("payload", False), ("joint_friction", False), ("joint_friction", False), ("joint_armature", False)]
    assert [(e.name, e.params["declared"]) for e in run.meta.effects] == expected
    vx = run.table["gt_linvel_x"].to_numpy()
    assert np.mean(vx[run.t > 2.0]) > 0.3  # it walks forward at about the commanded 0.5 m/s
    assert main(["twin", "run", "--scenario", "mount", "--duration", "1", "--out", str(out)]) == 2
    assert "output exists; pass --force" in capsys.readouterr().err


@pytest.mark.parametrize(("args", "message"), [
    (["--scenario", "nope"], "unknown scenario 'nope'; known: mount"),
    (["--scenario", "mount", "--effect", "warp:x=1"], "unknown effect 'warp'"),
    (["--scenario", "mount", "--compensator", "magic:x"], "unknown compensator 'magic'; known: "),
    (["--scenario", "mount", "--terrain", "lava"], "unknown terrain 'lava'"),
    (["--scenario", "mount", "--duration", "0"], "--duration 0.0 must be in (0, 3600]"),
    (["--scenario", "mount", "--rate", "0"], "--rate 0.0 must be in (0, 500] Hz"),
    (["--scenario", "mount", "--seed", "-3"], "seed=-3 must be a non-negative integer"),
])  # fmt: skip
def test_bad_input_is_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], args: list[str], message: str
) -> None:
    assert main(["twin", "run", *args, "--out", str(tmp_path / "x.mcap")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and message in err and err.count("\n") == 1
    assert not (tmp_path / "x.mcap").exists()


def test_bad_extension_through_a_subprocess(tmp_path: Path) -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "rina_logs", "twin", "run", "--scenario", "mount", "--out", str(tmp_path / "x.txt")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2
    assert proc.stderr.startswith("error: ") and ".txt" in proc.stderr and "Traceback" not in proc.stderr


_LOADED_PROBE = """
import sys
from rina_logs.cli import main
code = main(sys.argv[1:])
heavy = ("pandas", "pyarrow", "torch", "scipy.signal", "rosbags", "lcm", "mcap", "glfw", "OpenGL")
print("LOADED", " ".join(m for m in heavy if m in sys.modules))
sys.exit(code)
"""


def test_run_without_a_compensator_starts_without_the_models_or_pandas(tmp_path: Path) -> None:
    # the whole command's speed (benchmarks/twin_command_speed.py) counts its start-up: a plain twin run imports
    # neither the compensators (models, diagnosis: torch, scipy.signal) nor the Run's pandas / pyarrow, nor the
    # writers of the formats it does not write (rosbags, LCM), nor the mcap library or a typestore (mcap_file
    # writes the MCAP), nor an OpenGL backend for MuJoCo (GLFW starts a Python subprocess at import)
    out = tmp_path / "x.mcap"
    args = ["twin", "run", "--scenario", "mount", "--duration", "0.02", "--no-progress", "--out", str(out)]
    env = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"}  # the CLI's own default, not the caller's
    proc = subprocess.run([sys.executable, "-c", _LOADED_PROBE, *args], capture_output=True, text=True, timeout=300,
                          env=env)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.splitlines()[-1].split() == ["LOADED"] and out.stat().st_size > 0


_PLUGIN = """
import numpy as np


class Constant:
    name = "constant"

    def __init__(self, value):
        self.value = value

    def reset(self):
        pass

    def update(self, obs, a_ex, y_prev):
        return np.full(12, self.value)


def make(arg):
    return Constant(float(arg or 0.0))
"""


def _install_plugin(folder: Path) -> None:
    """Write a distribution that adds the compensator ``constant`` through the entry-point group."""
    (folder / "rl_constplug.py").write_text(_PLUGIN)
    info = folder / "rl_constplug-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: rl-constplug\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[rina_logs.compensators]\nconstant = rl_constplug:make\n")


def test_registry_toml_and_plant_options(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    from rina_logs.robots.model import default_model_path

    plugins = tmp_path / "plugins"
    plugins.mkdir()
    _install_plugin(plugins)
    monkeypatch.syspath_prepend(str(plugins))  # the plugin is installed: the CLI finds it by its entry point
    assert main(["twin", "list"]) == 0
    assert "constant" in capsys.readouterr().out.split("compensators: ")[1]
    toml = tmp_path / "s.toml"
    toml.write_text('[scenario.mine]\npayload = "5lb-L"\nprofile = "stand"\n')
    plant = tmp_path / "heavy.xml"
    plant.write_text(default_model_path().read_text().replace('mass="5.204"', 'mass="6.204"'))
    out = tmp_path / "c.csv"
    assert (
        main(
            [
                "twin",
                "run",
                "--scenarios",
                str(toml),
                "--scenario",
                "mine",
                "--compensator",
                "constant:0.25",
                "--plant",
                str(plant),
                "--duration",
                "0.6",
                "--no-progress",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    assert capsys.readouterr().out.startswith("mine: 0.60 s simulated, no fall")
    run = import_log(out, get_preset("ros2-standard"))
    assert run.meta.payload.label == "5lb-L"
    notes = " ".join(run.meta.notes)
    assert "'plant': 'heavy.xml'" in notes and "'compensator': 'constant'" in notes
    weight = run.array("foot_force").sum(axis=1)[run.t > 0.4].mean()
    assert weight == pytest.approx((12.743448 + 1.0 + 1.5 + 5 * 0.45359237) * 9.81, rel=0.05)  # the heavy plant


def test_the_twin_knows_only_the_compensators_it_is_passed(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from rina_logs.errors import ConfigError
    from rina_logs.plugins import compensator_factories
    from rina_logs.replay.twin.compensator import NoCompensation, known_compensators, make_compensator

    assert known_compensators() == ["none"]
    with pytest.raises(ConfigError, match=r"unknown compensator 'rina'; known: none$"):
        make_compensator("rina:model")
    with pytest.raises(ConfigError, match="must be non-empty and contain no ':'"):
        make_compensator("none", {"a:b": lambda arg: NoCompensation()})
    with pytest.raises(ConfigError, match="'none' is built in"):
        known_compensators({"none": lambda arg: NoCompensation()})
    assert set(known_compensators(compensator_factories())) >= {"none", "rina", "rina-kalman", "mlp", "physics"}

    # an installed plugin whose module is gone: one error naming it, when a spec uses it (listing still works)
    info = tmp_path / "rl_broken-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: rl-broken\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[rina_logs.compensators]\nbroken = rl_missing_module:make\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    factories = compensator_factories()
    assert "broken" in known_compensators(factories)
    with pytest.raises(ConfigError, match=r"compensator plugin 'broken' \(rl_missing_module:make\) does not load"):
        make_compensator("broken:1", factories)
