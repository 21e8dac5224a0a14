"""Fixtures for the CLI tests: small real logs written with the project's own writer, and Runs imported from them."""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest

from rina_logs.cli import main
from rina_logs.replay.twin.writers import LogStreams, write_log
from tests.fixtures.streams import synthetic_streams

EXE = str(Path(sys.executable).with_name("rina-logs"))


def streams(seconds: float = 0.4, rate_hz: float = 250.0, seed: int = 0) -> LogStreams:
    """Return smooth random ros2-standard streams: joints, commands, IMU and a /cmd_vel at a tenth of the rate."""
    meta = {"payload": {"label": "undeclared"}, "terrain": "flat", "scenario": "cli-test"}
    return synthetic_streams(seconds, rate_hz, seed=seed, extras=False, q_noise=0.0, metadata=meta)


@pytest.fixture
def raw_log(tmp_path: Path) -> Path:
    """Return a 0.4 s MCAP log written by the project's writer."""
    return write_log(tmp_path / "logs" / "walk.mcap", streams())


@pytest.fixture
def csv_log(tmp_path: Path) -> Path:
    """Return the same kind of log as a wide CSV written by the project's writer."""
    return write_log(tmp_path / "csv" / "walk.csv", streams())


@pytest.fixture
def run_file(raw_log: Path, tmp_path: Path) -> Path:
    """Return the Run imported from ``raw_log`` by ``rina-logs import``."""
    assert main(["import", str(raw_log), "--out", str(tmp_path / "runs")]) == 0
    return tmp_path / "runs" / "walk.parquet"


def _cli(*args: str, timeout: float = 300) -> subprocess.CompletedProcess[str]:
    return subprocess.run([EXE, *args], capture_output=True, text=True, timeout=timeout, check=False)


@pytest.fixture
def cli() -> Callable[..., subprocess.CompletedProcess[str]]:
    """Return a runner of ``rina-logs ARGS`` as a real console-script process (text output captured)."""
    return _cli
