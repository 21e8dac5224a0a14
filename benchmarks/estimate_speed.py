"""Speed of ``rina-logs estimate`` (estimation + dynamics) on a 60 s, 500 Hz Run, on one core; prints JSON.

The Run is a short twin log (``--scenario``, default mount) tiled to ``--seconds`` with continuous
time stamps (the motion jumps at the joins, which costs nothing extra). Next to it, the bare cost
of one ``pin.rnea`` call per sample from Python in the same process, the floor of any per-sample
Pinocchio loop. The steady state is the best of ``--repeat`` runs; the first run in the process is
reported apart (``first_call_*``): it also loads the numba kernels from their disk cache, or
compiles them when the cache is cold (``jit`` says which; ``NUMBA_CACHE_DIR=$(mktemp -d)`` forces
a cold start). Usage: ``python benchmarks/estimate_speed.py [--seconds 60] [--repeat 3]``.
"""

# ruff: noqa: E402  (the thread limits must be set before numpy is imported)
from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"  # one core, before numpy loads its BLAS

import argparse
import copy
import json
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pinocchio as pin

from rina_logs.dynamics_stage import dynamics_run
from rina_logs.estimation.pipeline import estimate_run
from rina_logs.jit import compile_stats
from rina_logs.robots.model import load_robot
from rina_logs.run import Run


def tiled_run(scenario: str, seconds: float, base_seconds: float = 6.0) -> Run:
    """Return a twin log of ``base_seconds`` repeated to ``seconds`` with one continuous clock."""
    from rina_logs.importers.pipeline import import_log
    from rina_logs.importers.presets import get_preset
    from rina_logs.replay.twin.scenarios import get_scenario
    from rina_logs.replay.twin.sim import simulate

    with tempfile.TemporaryDirectory() as tmp:
        path = simulate(get_scenario(scenario), duration=base_seconds, seed=0).write(Path(tmp) / "base.mcap")
        base = import_log(path, get_preset("ros2-standard"))
    reps = int(np.ceil(seconds / base_seconds))
    table = pd.concat([base.table] * reps, ignore_index=True)
    n = round(seconds * base.meta.sample_rate_hz)
    table = table.iloc[:n].copy()
    step = int(np.median(np.diff(base.t_ns)))
    table["t_ns"] = base.t_ns[0] + step * np.arange(n, dtype=np.int64)
    table["t"] = (table["t_ns"] - table["t_ns"].iloc[0]).to_numpy(dtype=np.float64) * 1e-9
    return Run(table=table, meta=copy.deepcopy(base.meta))


def bare_rnea_seconds_per_sample(n: int = 20000) -> tuple[float, float]:
    """Return the (wall, CPU) time of one pin.rnea call from Python on varied states (s)."""
    robot = load_robot()
    model, data = robot.model, robot.new_data()
    rng = np.random.default_rng(0)
    qs = np.tile(pin.neutral(model), (n, 1))
    qs[:, robot.q_index] = rng.uniform(-1, 1, (n, 12))
    vs, accs = rng.normal(size=(n, model.nv)), rng.normal(size=(n, model.nv))
    start, cpu = time.perf_counter(), time.process_time()
    for i in range(n):
        pin.rnea(model, data, qs[i], vs[i], accs[i])
    return (time.perf_counter() - start) / n, (time.process_time() - cpu) / n


def main() -> None:
    """Print the benchmark figures as JSON."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--seconds", type=float, default=60.0)
    parser.add_argument("--scenario", default="mount")
    parser.add_argument("--repeat", type=int, default=3, help="best of this many runs")
    args = parser.parse_args()
    run = tiled_run(args.scenario, args.seconds)
    robot = load_robot()
    n = len(run)
    # CPU time of this single-threaded process is the one-core cost, robust to other load on the box
    start, cpu0 = time.perf_counter(), time.process_time()
    dynamics_run(estimate_run(run, robot), robot)
    first_cpu, first_wall = time.process_time() - cpu0, time.perf_counter() - start
    jit = compile_stats()
    t_est, t_dyn, wall = [], [], []
    for _ in range(args.repeat):
        start, cpu0 = time.perf_counter(), time.process_time()
        est = estimate_run(run, robot)
        cpu1 = time.process_time()
        dynamics_run(est, robot)
        t_est.append(cpu1 - cpu0)
        t_dyn.append(time.process_time() - cpu1)
        wall.append(time.perf_counter() - start)
    best = min(a + b for a, b in zip(t_est, t_dyn, strict=True))
    rate = float(run.meta.sample_rate_hz)
    rnea_wall, rnea_cpu = bare_rnea_seconds_per_sample()
    print(json.dumps({
        "samples": n, "seconds_of_log": n / rate, "rate_hz": rate, "clock": "process CPU time, 1 thread",
        "estimate_cpu_s": round(min(t_est), 4), "dynamics_cpu_s": round(min(t_dyn), 4),
        "total_cpu_s": round(best, 4), "total_wall_s_best": round(min(wall), 4),
        "samples_per_s": round(n / best), "real_time_factor": round(n / rate / best, 1),
        "goal_samples_per_s": 100_000,
        "total_us_per_sample": round(best / n * 1e6, 3),
        "bare_pin_rnea_cpu_us_per_sample": round(rnea_cpu * 1e6, 3),
        "bare_pin_rnea_wall_us_per_sample": round(rnea_wall * 1e6, 3),
        "total_over_bare_rnea": round(best / n / rnea_cpu, 2),
        "first_call_cpu_s": round(first_cpu, 3), "first_call_wall_s": round(first_wall, 3),
        "jit": jit, "numba_cache_dir": os.environ.get("NUMBA_CACHE_DIR", "next to the modules (__pycache__)"),
        "load_average_1min": round(os.getloadavg()[0], 2),
    }, indent=2))  # fmt: skip


if __name__ == "__main__":
    main()
