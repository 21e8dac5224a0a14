"""Inputs for the execution tests, written with the project's own writers: small field logs and small Runs."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rina_logs.replay.twin.writers import write_log
from rina_logs.run import (
    JOINT_NAMES,
    GapInfo,
    PayloadInfo,
    RunMeta,
    SourceInfo,
    StageInfo,
    columns,
    make_run,
    write_run,
)
from tests.fixtures.streams import synthetic_streams

PAYLOADS = (("0lb", 0.0), ("5lb-F", 2.27), ("5lb", 2.27), ("10lb", 4.54), ("7.5lb-L", 3.4))
TERRAINS = ("grass", "concrete", "gravel", "dirt")


def write_runs(folder: Path, n: int) -> list[Path]:
    """Write ``n`` 50-sample Runs cycling payloads and terrains; return those with 5lb-F on grass."""
    folder.mkdir(parents=True, exist_ok=True)
    t_ns = 1_000_000_000 + np.arange(50, dtype=np.int64) * 10_000_000
    rng = np.random.default_rng(0)
    chosen = []
    for i in range(n):
        label, mass = PAYLOADS[i % len(PAYLOADS)]
        terrain = TERRAINS[i % len(TERRAINS)]
        gaps = [GapInfo("/imu", int(t_ns[10]), int(t_ns[20]), 9)] if i % 10 == 0 else []
        meta = RunMeta(payload=PayloadInfo(label, mass), terrain=terrain, sample_rate_hz=100.0, gaps=gaps,
                       sources=[SourceInfo(f"/logs/r{i}.mcap", f"{i:064x}", "mcap")],
                       stages=[StageInfo("import", {"max_gap_samples": 5})])  # fmt: skip
        values = {c: rng.normal(size=50) for c in columns("q", JOINT_NAMES)}
        path = write_run(make_run(t_ns, values, meta), folder / f"r{i:03d}.parquet")
        if label == "5lb-F" and terrain == "grass":
            chosen.append(path)
    return chosen


def make_logs(folder: Path, n: int, seconds: float = 0.3) -> list[Path]:
    """Return ``n`` small field logs (MCAP) with different payloads and terrains."""
    streams = synthetic_streams
    folder.mkdir(parents=True, exist_ok=True)
    payloads = [("5lb-F", 2.27), ("0lb", 0.0), ("10lb", 4.54)]
    out = []
    for i in range(n):
        label, mass = payloads[i % 3]
        meta = {"payload": {"label": label, "mass_kg": mass}, "terrain": ("grass", "concrete")[i % 2]}
        out.append(write_log(folder / f"log{i}.mcap", streams(seconds=seconds, seed=i, metadata=meta)))
    return out


DASK = str(Path(sys.executable).with_name("dask"))
TESTS = Path(__file__).resolve().parents[1]


@dataclass
class Cluster:
    """A running scheduler (its scheduler file) and its worker processes."""

    scheduler_file: Path
    scheduler: subprocess.Popen[bytes]
    workers: list[subprocess.Popen[bytes]] = field(default_factory=list)

    def stop(self) -> None:
        """Terminate every process this cluster started, workers first."""
        for proc in [*self.workers, self.scheduler]:
            if proc.poll() is None:
                proc.send_signal(signal.SIGTERM)
        for proc in [*self.workers, self.scheduler]:
            try:
                # a worker's graceful close can wait for a scheduler that is closing too: give it a moment,
                # then kill (the tests' outputs are all written and checked before the cluster stops)
                proc.wait(timeout=3)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


def start_cluster(folder: Path, n_workers: int = 2) -> Cluster:
    """Return a started cluster whose ``n_workers`` single-thread workers (no nanny) have joined."""
    from distributed import Client

    folder.mkdir(parents=True, exist_ok=True)
    sched_file = folder / "scheduler.json"
    env = {**os.environ, "OMP_NUM_THREADS": "1", "DASK_DISTRIBUTED__WORKER__DAEMON": "False"}
    log = open(folder / "scheduler.log", "wb")  # noqa: SIM115 - closed with the process
    sched = subprocess.Popen([DASK, "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                              "--scheduler-file", str(sched_file)], stdout=log, stderr=log, env=env)  # fmt: skip
    cluster = Cluster(sched_file, sched)
    deadline = time.monotonic() + 120
    while not sched_file.is_file():
        if time.monotonic() > deadline or sched.poll() is not None:
            cluster.stop()
            raise RuntimeError(f"dask scheduler did not start: {(folder / 'scheduler.log').read_text()[-2000:]}")
        time.sleep(0.2)
    for i in range(n_workers):
        wlog = open(folder / f"worker{i}.log", "wb")  # noqa: SIM115
        cluster.workers.append(subprocess.Popen(
            [DASK, "worker", "--scheduler-file", str(sched_file), "--nthreads", "1", "--no-nanny", "--no-dashboard",
             "--host", "127.0.0.1", "--name", f"w{i}", "--local-directory", str(folder / f"w{i}")],
            stdout=wlog, stderr=wlog, env=env))  # fmt: skip
    with Client(scheduler_file=str(sched_file), timeout="60s") as client:
        client.wait_for_workers(n_workers, timeout=180)
    return cluster


def seeded_value(seed: int, n: int = 64) -> float:
    """Return a value that depends on ``seed`` only: the trace of a product of seeded random matrices (BLAS)."""
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(n, n))
    return float(np.trace(a @ a.T @ a))


def fail_on(value: int, bad: int, folder: Path) -> int:
    """Return ``value`` after leaving a marker file for it in ``folder``; raise ValueError when it is ``bad``."""
    if value == bad:
        raise ValueError(f"item {value} is bad")
    (folder / f"done{value}").write_text("")
    return value
