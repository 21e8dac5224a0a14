"""Print JSON: real-time factor of the twin's closed loop on one core and where the time goes per control step.

    .venv/bin/python benchmarks/twin_speed.py [--duration 10] [--scenario mount] [--profile indoor]

Pins the process to one CPU and one thread, runs the closed loop (MuJoCo plant at 1 kHz + WBIC controller at
500 Hz + logging) for ``--duration`` simulated seconds, and splits the wall time into physics, controller,
compensator and logging (the loop's own bookkeeping). Goal: real-time factor >= 3. On a shared machine the wall
clock includes waiting for the core; ``real_time_factor_cpu`` (simulated s / CPU s of this process) does not.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"  # before numpy is imported: one core means one thread

import argparse  # noqa: E402
import json  # noqa: E402
import time  # noqa: E402

from rina_logs.replay.twin.scenarios import get_scenario  # noqa: E402
from rina_logs.replay.twin.sim import simulate  # noqa: E402


def main() -> None:
    """Run the benchmark and print its JSON."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--duration", type=float, default=10.0, help="simulated seconds (default 10)")
    parser.add_argument("--scenario", default="mount")
    parser.add_argument("--profile", default="indoor", help="command profile (default indoor: walking from 0.5 s)")
    args = parser.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    scenario = get_scenario(args.scenario).with_overrides(profile=args.profile)
    simulate(scenario, duration=0.2)  # warm-up: imports, model compilation, first QP set-up
    start, cpu_start = time.perf_counter(), time.process_time()
    log = simulate(scenario, duration=args.duration)
    wall, cpu = time.perf_counter() - start, time.process_time() - cpu_start
    steps = len(log)
    parts = dict(log.timing)
    setup = wall - sum(parts.values())  # plant compilation, controller construction, noise, metadata
    per_step_us = {k: round(1e6 * v / steps, 1) for k, v in parts.items()}
    rmse = log.tracking_rmse()
    print(json.dumps({
        "benchmark": "twin_speed",
        "scenario": scenario.name, "profile": scenario.profile,
        "simulated_s": round(log.duration, 3), "wall_s": round(wall, 3),
        "real_time_factor": round(log.duration / wall, 2), "goal_real_time_factor": 3.0,
        # CPU seconds of this process: what the wall clock would read on an idle core (the machine may be shared)
        "cpu_s": round(cpu, 3), "real_time_factor_cpu": round(log.duration / cpu, 2),
        "load_average_1min": round(os.getloadavg()[0], 2),
        "control_steps": steps, "physics_steps_per_control_step": 2,
        "per_step_us": {**per_step_us, "total": round(1e6 * sum(parts.values()) / steps, 1)},
        "share": {k: round(v / wall, 3) for k, v in {**parts, "setup": setup}.items()},
        "setup_s": round(setup, 3),
        "fell": log.fell, "tracking_rmse": {"linear": round(rmse.linear, 4), "angular": round(rmse.angular, 4)},
        "cpus": 1,
    }, indent=2))  # fmt: skip


if __name__ == "__main__":
    main()
