"""Fixtures for the rerun export tests: synthetic Runs with every column group, written with write_run."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from rina_logs.run import COLUMN_GROUPS, LEGS, PayloadInfo, Run, RunMeta, StageInfo, make_run, write_run

os.environ["RERUN_ANALYTICS"] = "0"

RATE_HZ = 200.0
STANCE_Q = np.array([0.0, 0.8, -1.5] * 4)


def synthetic_run(duration_s: float = 2.0, rate_hz: float = RATE_HZ, seed: int = 0, *, t0_ns: int = 0) -> Run:
    """Return a Run with every column group: a trotting robot moving forward at 0.5 m/s while turning."""
    rng = np.random.default_rng(seed)
    n = round(duration_s * rate_hz)
    t = np.arange(n) / rate_hz
    phase = 2 * np.pi * 2.0 * t
    values: dict[str, np.ndarray] = {}
    yaw = 0.2 * t
    quat = np.column_stack((np.cos(yaw / 2), np.zeros(n), np.zeros(n), np.sin(yaw / 2)))
    v_world = np.column_stack((0.5 * np.cos(yaw), 0.5 * np.sin(yaw), np.zeros(n)))
    stance = np.column_stack([np.sin(phase + (0 if leg in ("FR", "RL") else np.pi)) > 0 for leg in LEGS])
    for g in COLUMN_GROUPS:
        k = len(g.columns())
        if g.unit == "1" and k == 4 and "quat" in g.prefix:
            arr = quat
        elif g.prefix in ("contact", "gt_contact"):
            arr = stance.astype(np.float64)
        elif g.prefix in ("gt_linvel", "est_linvel", "est_linvel_causal"):
            arr = v_world
        elif g.prefix in ("gt_pos", "est_pos"):
            arr = np.column_stack(
                (np.cumsum(v_world[:, 0]) / rate_hz, np.cumsum(v_world[:, 1]) / rate_hz, np.full(n, 0.3))
            )
        elif g.prefix == "q":
            arr = STANCE_Q + 0.2 * np.sin(phase)[:, None]
        elif g.prefix.startswith("fhat_"):
            leg = g.prefix.split("_")[1]
            arr = np.column_stack((np.zeros(n), np.zeros(n), 30.0 * stance[:, LEGS.index(leg)]))
        else:
            arr = rng.normal(size=(n, k))
        for i, col in enumerate(g.columns()):
            values[col] = arr[:, i]
    values["cmd_vx"] = np.full(n, 0.5)
    values["cmd_wz"] = np.full(n, 0.2)
    meta = RunMeta(
        payload=PayloadInfo(label="5lb-F", mass_kg=2.27, offset_m=[0.076, 0.0, 0.05]),
        sample_rate_hz=rate_hz,
        terrain="concrete",
        stages=[StageInfo(name="estimate", params={"smoother": "rts"})],
    )
    t_ns = t0_ns + np.round(t * 1e9).astype(np.int64)
    return make_run(t_ns, values, meta)


@pytest.fixture(scope="session")
def run_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Return a Parquet Run with every column group (2 s at 200 Hz)."""
    path = tmp_path_factory.mktemp("runs") / "trot.parquet"
    return write_run(synthetic_run(), path)


@pytest.fixture(scope="session")
def raw_run_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Return a raw Run as an importer writes it: joints, commands, IMU, cmd_vel; nothing estimated."""
    full = synthetic_run(duration_s=1.0, seed=1, t0_ns=1_700_000_000 * 10**9)
    keep = ["t_ns", "t"] + [c for c in full.table.columns
                            if c.split("_")[0] in ("q", "dq", "tau", "imu", "cmd", "foot")]  # fmt: skip
    raw = make_run(
        full.t_ns,
        {c: full.table[c].to_numpy() for c in keep if c not in ("t_ns", "t")},
        RunMeta(sample_rate_hz=RATE_HZ),
    )
    return write_run(raw, tmp_path_factory.mktemp("runs") / "raw.parquet")
