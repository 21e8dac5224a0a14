"""Shared fixtures for the diagnosis tests: the nominal robot and twin logs with undeclared effects, diagnosed.

Twin logs go through the real path: closed-loop simulation -> .mcap -> importer -> Run (tests.fixtures.diagnose_cases:
6 s of the indoor profile, the mount declared, the effects not). Each is built and diagnosed once per session.
The undeclared off-centre payload is a rigid body in a plant MJCF: the twin's own ``payload`` effect is not used
because it leaves the body's COM at the trunk origin (MuJoCo's body_sameframe is fixed at compile time).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest

from rina_logs.diagnose.pipeline import DiagnoseConfig, RunDiagnosis, diagnose_run
from rina_logs.robots.model import RobotModel, load_robot
from rina_logs.run import Run
from tests.fixtures.diagnose_cases import CASES, case_run


@pytest.fixture(scope="session")
def robot() -> RobotModel:
    return load_robot()


@pytest.fixture(scope="session")
def twin_folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("diagnose_twin")


@pytest.fixture(scope="session")
def diagnose_twin(twin_folder: Path, robot: RobotModel) -> Callable[[str], tuple[Run, RunDiagnosis]]:
    """Return a cached maker: case name -> (its twin Run, its diagnosis with the default config)."""
    cache: dict[str, tuple[Run, RunDiagnosis]] = {}

    def make(name: str) -> tuple[Run, RunDiagnosis]:
        if name not in cache:
            run = case_run(CASES[name], twin_folder)
            cache[name] = (run, diagnose_run(run, robot, DiagnoseConfig()))
        return cache[name]

    return make
