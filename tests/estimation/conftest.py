"""Shared fixtures: the Go1 model and short twin logs imported as Runs (built once per session)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest

from rina_logs.robots.model import RobotModel, load_robot
from rina_logs.run import Run

TWIN_SECONDS = 5.0
SKIP_S = 0.5  # start-up transient (robot settling from the keyframe) left out of the figures


@pytest.fixture(scope="session")
def robot() -> RobotModel:
    return load_robot()


@pytest.fixture(scope="session")
def twin_run(tmp_path_factory: pytest.TempPathFactory) -> Callable[[str], Run]:
    """Return a function scenario name -> imported Run of a short twin log (cached per session)."""
    from rina_logs.importers.pipeline import import_log
    from rina_logs.importers.presets import get_preset
    from rina_logs.replay.twin.scenarios import get_scenario
    from rina_logs.replay.twin.sim import simulate

    folder: Path = tmp_path_factory.mktemp("twin")
    cache: dict[str, Run] = {}

    def make(name: str) -> Run:
        if name not in cache:
            # the nominal (legacy) twin: its plant is the model the estimator assumes, so errors are the estimator's
            log = simulate(get_scenario(name).with_overrides(twin="legacy"), duration=TWIN_SECONDS, seed=0)
            assert not log.fell, f"twin scenario {name} fell"
            path = log.write(folder / f"{name}.mcap")
            cache[name] = import_log(path, get_preset("ros2-standard"))
        return cache[name]

    return make
