"""Shared fixtures for the diagnosis tests: the nominal robot, twin logs with undeclared effects, their diagnoses.

Twin logs go through the real path: closed-loop simulation -> .mcap -> importer -> Run. They are short (6 s of
the indoor profile) and built once per session. The undeclared off-centre payload is made as a plant MJCF with a
payload body (the twin's own ``payload`` effect is not used for it, see test_twin_acceptance.py).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

import pytest

from rina_logs.diagnose import mjcf
from rina_logs.diagnose.pipeline import DiagnoseConfig, RunDiagnosis, diagnose_run
from rina_logs.robots.model import RobotModel, default_model_path, load_robot
from rina_logs.run import Run

TWIN_SECONDS = 6.0


@pytest.fixture(scope="session")
def robot() -> RobotModel:
    return load_robot()


def payload_plant(folder: Path, mass: float, com: tuple[float, float, float]) -> Path:
    """Write go1.xml plus a rigid payload body on the trunk; return its path."""
    import xml.etree.ElementTree as ET

    root = mjcf.parse_mjcf(default_model_path())
    mjcf.add_point_mass(root, "trunk", "test_payload", mass, com)
    path = folder / f"plant_payload_{mass:g}kg.xml"
    path.write_text(ET.tostring(root, encoding="unicode"))
    return path


def make_twin_run(folder: Path, name: str, effects: Sequence[str] = (), *, plant: Path | None = None,
                  duration: float = TWIN_SECONDS, profile: str = "indoor", seed: int = 0) -> Run:
    """Return the Run of a twin log with these undeclared effects (simulated, written as .mcap, imported)."""
    from rina_logs.importers.pipeline import import_log
    from rina_logs.importers.presets import get_preset
    from rina_logs.replay.twin.effects import parse_effect
    from rina_logs.replay.twin.scenarios import get_scenario
    from rina_logs.replay.twin.sim import simulate

    scenario = get_scenario("mount").with_overrides(
        profile=profile, effects=tuple(parse_effect(e, declared=False) for e in effects))
    log = simulate(scenario, duration=duration, plant=plant, seed=seed)
    assert not log.fell, f"twin run {name} fell: {log.summary()}"
    path = log.write(folder / f"{name}.mcap", overwrite=True)
    return import_log(path, get_preset("ros2-standard"))


@pytest.fixture(scope="session")
def make_payload_plant() -> Callable[[Path, float, tuple[float, float, float]], Path]:
    return payload_plant


@pytest.fixture(scope="session")
def twin_folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("diagnose_twin")


@pytest.fixture(scope="session")
def diagnose_twin(twin_folder: Path, robot: RobotModel) -> Callable[..., tuple[Run, RunDiagnosis]]:
    """Return a cached maker: (name, effects, plant=None) -> (Run, its diagnosis with the default config)."""
    cache: dict[str, tuple[Run, RunDiagnosis]] = {}

    def make(name: str, effects: Sequence[str] = (), plant: Path | None = None) -> tuple[Run, RunDiagnosis]:
        if name not in cache:
            run = make_twin_run(twin_folder, name, effects, plant=plant)
            cache[name] = (run, diagnose_run(run, robot, DiagnoseConfig()))
        return cache[name]

    return make
