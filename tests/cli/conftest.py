"""Fixtures for the CLI tests: small real logs written with the project's own writer, and Runs imported from them."""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from rina_logs.cli import main
from rina_logs.replay.twin.writers import LogStreams, write_log
from rina_logs.run import JOINT_NAMES

T0_NS = 1_700_000_000_000_000_000
EXE = str(Path(sys.executable).with_name("rina-logs"))


def streams(seconds: float = 0.4, rate_hz: float = 250.0, seed: int = 0) -> LogStreams:
    """Return smooth random ros2-standard streams: joints, commands, IMU and a /cmd_vel at a tenth of the rate."""
    rng = np.random.default_rng(seed)
    n = round(seconds * rate_hz)
    t = T0_NS + np.arange(n, dtype=np.int64) * round(1e9 / rate_hz)
    s = (t - T0_NS) * 1e-9
    q = 0.3 * np.sin(2 * np.pi * 1.5 * s[:, None] + rng.uniform(0, 2 * np.pi, 12))
    tau = rng.normal(0, 5, (n, 12))
    quat = np.stack([np.cos(0.4 * s), np.zeros(n), np.zeros(n), np.sin(0.4 * s)], axis=1)
    tv = t[::10]
    return LogStreams(
        joint_names=[f"{j}_joint" for j in JOINT_NAMES], joint_t_ns=t, q=q, dq=rng.normal(0, 1, (n, 12)),
        tau_meas=tau, cmd_t_ns=t.copy(), tau_cmd=tau + rng.normal(0, 1, (n, 12)), imu_t_ns=t.copy(),
        imu_quat_wxyz=quat, imu_gyro=rng.normal(0, 0.1, (n, 3)),
        imu_acc=np.array([0.0, 0.0, 9.81]) + rng.normal(0, 0.1, (n, 3)), cmd_vel_t_ns=tv,
        cmd_lin=rng.normal(0, 0.3, (len(tv), 3)), cmd_ang=rng.normal(0, 0.3, (len(tv), 3)),
        metadata={"payload": {"label": "undeclared"}, "terrain": "flat", "scenario": "cli-test"},
    )  # fmt: skip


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
