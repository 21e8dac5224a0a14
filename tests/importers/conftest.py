"""Fixtures for the importer tests: synthetic ros2-standard streams and the shared corpus."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from rina_logs.importers.writers import LogStreams
from rina_logs.run import JOINT_NAMES

T0_NS = 1_700_000_000_000_000_000
CORPUS = Path(__file__).resolve().parents[2].parent / "shared" / "corpus"
METADATA: dict[str, Any] = {
    "payload": {"label": "5lb-F", "mass_kg": 2.27, "offset_m": [0.0762, 0.0, 0.05]},
    "terrain": "grass",
    "effects": [{"name": "friction", "params": {"leg": "FR", "viscous": 0.2}}],
    "scenario": "unit-test",
    "gt_contact_threshold_n": 5.0,
}


def synthetic_streams(
    seconds: float = 0.4,
    rate_hz: float = 250.0,
    *,
    seed: int = 0,
    extras: bool = True,
    metadata: dict[str, Any] | None = None,
) -> LogStreams:
    """Return smooth random streams: joints, commands and IMU at ``rate_hz``, /cmd_vel at a tenth of it."""
    rng = np.random.default_rng(seed)
    n = round(seconds * rate_hz)
    t = T0_NS + np.arange(n, dtype=np.int64) * round(1e9 / rate_hz)
    s = (t - T0_NS) * 1e-9
    q = 0.3 * np.sin(2 * np.pi * 1.5 * s[:, None] + rng.uniform(0, 2 * np.pi, 12)) + rng.normal(0, 0.01, (n, 12))
    tau = rng.normal(0, 5, (n, 12))
    yaw = 0.8 * s
    quat = np.stack([np.cos(yaw / 2), np.zeros(n), np.zeros(n), np.sin(yaw / 2)], axis=1)
    tv = t[::10]
    kw: dict[str, Any] = {}
    if extras:
        kw = {
            "contacts_t_ns": t.copy(), "foot_forces": np.abs(rng.normal(10, 10, (n, 4))), "odom_t_ns": t.copy(),
            "odom_pos": np.cumsum(rng.normal(0, 1e-3, (n, 3)), axis=0), "odom_quat_wxyz": quat.copy(),
            "odom_linvel_body": rng.normal(0, 0.5, (n, 3)), "odom_angvel_body": rng.normal(0, 0.5, (n, 3)),
        }  # fmt: skip
    return LogStreams(
        joint_names=[f"{j}_joint" for j in JOINT_NAMES], joint_t_ns=t, q=q, dq=rng.normal(0, 1, (n, 12)),
        tau_meas=tau, cmd_t_ns=t.copy(), tau_cmd=tau + rng.normal(0, 1, (n, 12)), imu_t_ns=t.copy(),
        imu_quat_wxyz=quat, imu_gyro=rng.normal(0, 0.1, (n, 3)),
        imu_acc=np.array([0.0, 0.0, 9.81]) + rng.normal(0, 0.1, (n, 3)), cmd_vel_t_ns=tv,
        cmd_lin=rng.normal(0, 0.3, (len(tv), 3)), cmd_ang=rng.normal(0, 0.3, (len(tv), 3)),
        metadata=dict(METADATA) if metadata is None else metadata, **kw,
    )  # fmt: skip


@pytest.fixture
def make_streams() -> Callable[..., LogStreams]:
    """Return the synthetic stream factory."""
    return synthetic_streams


@pytest.fixture(scope="session")
def corpus() -> Path:
    """Return the shared corpus folder, or skip when this clone has none."""
    if not CORPUS.is_dir():
        pytest.skip(f"corpus folder {CORPUS} is absent")
    return CORPUS
