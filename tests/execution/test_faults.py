"""Faults: a worker SIGKILLed mid-task, an input failing for its own reasons, resume after an interrupted batch."""

from __future__ import annotations

import os
import signal
import sys
import threading
import time
from pathlib import Path

from rina_logs import execution
from rina_logs.cli import main

sys.path.insert(0, str(Path(__file__).resolve().parent))
from conftest import start_cluster
from helpers import make_logs

SIZE = 1_000_000  # a multiple of the probe's 10 steps


def _kill_a_busy_worker(scheduler_file: Path, killed: list[int]) -> None:
    from distributed import Client

    with Client(scheduler_file=str(scheduler_file), timeout="60s") as client:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            busy = [w for w, keys in client.processing().items() if keys]
            if busy:
                time.sleep(0.5)  # mid-task: the probe is writing its temporary file
                pid = int(client.run(os.getpid, workers=[busy[0]])[busy[0]])
                os.kill(pid, signal.SIGKILL)
                killed.append(pid)
                return
            time.sleep(0.1)


def test_worker_killed_mid_task_batch_completes(tmp_path: Path) -> None:
    cluster = start_cluster(tmp_path / "cluster")
    try:
        out = tmp_path / "out"
        tasks = [execution.Task(f"probe{i}", execution.probe_task, (1.0, out / f"p{i}.bin", SIZE), output=out /
                                f"p{i}.bin", params={"i": i}) for i in range(6)]  # fmt: skip
        killed: list[int] = []
        killer = threading.Thread(target=_kill_a_busy_worker, args=(cluster.scheduler_file, killed))
        killer.start()
        batch = execution.run_tasks(tasks, scheduler=str(cluster.scheduler_file))
        killer.join()
        assert killed, "no worker was killed"
        assert sum(w.poll() is not None for w in cluster.workers) == 1
        assert not batch.failed and batch.done == 6
        assert sorted(p.name for p in out.iterdir()) == [".tasks", *(f"p{i}.bin" for i in range(6))]
        assert all((out / f"p{i}.bin").stat().st_size == SIZE for i in range(6))  # complete, nothing partial
        assert sorted(p.name for p in (out / ".tasks").iterdir()) == [f"p{i}.bin.json" for i in range(6)]
    finally:
        cluster.stop()


def test_resume_runs_only_what_is_left(tmp_path: Path, capsys) -> None:
    logs = tmp_path / "logs"
    make_logs(logs, 4)
    good = (logs / "log3.mcap").read_bytes()
    (logs / "log3.mcap").write_bytes(good[: len(good) // 3])  # cut short: this input fails for its own reasons
    out = tmp_path / "out"
    assert main(["import", str(logs), "--out", str(out), "--jobs", "1"]) == 1
    cap = capsys.readouterr()
    assert cap.out.count("samples") == 3
    errors = [line for line in cap.err.splitlines() if line.startswith("error:")]
    assert len(errors) == 1 and errors[0].startswith(f"error: {logs / 'log3.mcap'}: ")
    (logs / "log3.mcap").write_bytes(good)  # repaired: the rerun imports it alone
    assert main(["import", str(logs), "--out", str(out), "--jobs", "1"]) == 0
    cap = capsys.readouterr()
    assert cap.out.count("samples") == 1 and "log3.parquet" in cap.out and "skipped 3 of 4" in cap.err
    # an input that changed makes its output stale: refused without --force, redone with it (only that one)
    make_logs(tmp_path / "other", 2)
    (logs / "log0.mcap").write_bytes((tmp_path / "other" / "log1.mcap").read_bytes())
    assert main(["import", str(logs), "--out", str(out), "--jobs", "1"]) == 1
    assert "log0.parquet: output exists; pass --force to replace it" in capsys.readouterr().err
    assert main(["import", str(logs), "--out", str(out), "--jobs", "1", "--force"]) == 0
    cap = capsys.readouterr()
    assert cap.out.count("samples") == 1 and "log0.parquet" in cap.out and "skipped 3 of 4" in cap.err


def test_serial_layer_runs_in_order_here() -> None:
    order: list[str] = []
    tasks = [execution.Task(f"t{i}", execution.probe_task, (0.0,)) for i in range(3)]
    batch = execution.run_tasks(tasks, jobs=1, on_outcome=lambda o: order.append(o.name))
    assert batch.workers == 1 and order == ["t0", "t1", "t2"] and batch.exit_code() == 0
