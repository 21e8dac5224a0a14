"""Print JSON: a compare sweep's wall time on 1 and 2 local dask workers, and the scheduler's overhead per task.

    .venv/bin/python benchmarks/dask_speed.py            # full: 8 trials of 4 s, 3 interleaved rounds (~10 min idle)
    .venv/bin/python benchmarks/dask_speed.py --quick    # 8 trials of 1.5 s, 1 round, 4 probe tasks (<= 4 min idle)
    options: [--duration S] [--seeds ...] [--conditions ...] [--repeat R] [--task-s 10] [--tasks 4]

Sweep: the closed-loop trials of ``rina-logs compare`` (conditions x WBIC x seeds, ``--duration`` s each, all of
the same length so that no worker idles at the tail; the trial count must be a multiple of 2) run in this process
(``--jobs 1``, the baseline) and through a LocalCluster of 2 single-thread worker processes, in ``--repeat``
interleaved rounds (serial, cluster, serial, ...) so that a change of the machine's load hits both alike; the
figures are the medians. The cluster's start and each process's first trial (imports, compilation) are timed
apart (``cluster_start_s``, warm-ups), and the results must be equal value for value. Goal: ``speedup`` >= 1.7
on 2 cores. Overhead: ``--tasks`` sleeps of ``--task-s`` s on the same cluster; the wall time beyond the ideal
(ceil(tasks / workers) x task-s) per task, as a share of one task. Goal: < 5 % of a 10 s task. The machine's
load (os.getloadavg) before and after is printed beside the figures: on a shared machine the sweep's speed-up is
bounded by the cores the other processes leave free.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"  # before numpy is imported: a worker is one core

import argparse  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402
from dataclasses import asdict  # noqa: E402

from rina_logs import execution  # noqa: E402
from rina_logs.models.adaptation import AdaptationConfig  # noqa: E402
from rina_logs.replay.compare import MethodSpec, TrialResult, plan_trials, run_trials  # noqa: E402


def _values(results: list[TrialResult]) -> list[dict[str, object]]:
    rows = [asdict(r) for r in results]
    for r in rows:
        r.pop("wall_seconds")
    return rows


def main() -> None:
    """Run the benchmark and print its JSON."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true",
                        help="8 trials of 1.5 s, one round: <= 4 minutes on 2 idle cores")  # fmt: skip
    parser.add_argument("--duration", type=float, default=None, help="simulated seconds per trial (default 4)")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3])
    parser.add_argument("--conditions", nargs="+", default=["0lb", "5lb-F"])
    parser.add_argument("--realism", default="realistic")
    parser.add_argument("--repeat", type=int, default=None, help="interleaved rounds, medians reported (default 3)")
    parser.add_argument("--task-s", type=float, default=10.0, help="length of the overhead probe task (default 10)")
    parser.add_argument("--tasks", type=int, default=4, help="overhead probe tasks (default 4)")
    args = parser.parse_args()
    duration = args.duration if args.duration is not None else 1.5 if args.quick else 4.0
    repeat = args.repeat if args.repeat is not None else 1 if args.quick else 3
    from distributed import LocalCluster

    load_before = os.getloadavg()
    config = AdaptationConfig()
    trials = plan_trials(args.conditions, ["concrete"], [MethodSpec("none")], args.seeds, profile="indoor",
                         realism=args.realism, duration=duration)  # fmt: skip
    if len(trials) % 2:
        parser.error(f"{len(trials)} trials: give a multiple of 2 (conditions x seeds) so no worker idles at the tail")
    run_trials(trials[:1], config, jobs=1, desc="warm-up")  # imports and model compilation, as each worker does
    serial_s: list[float] = []
    dist_s: list[float] = []
    start = time.perf_counter()
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:  # type: ignore[no-untyped-call]
        cluster_start_s = time.perf_counter() - start
        address = cluster.scheduler_address
        from distributed import Client

        with Client(address) as client:  # type: ignore[no-untyped-call]
            # every worker imports and compiles once before the timing (a queue could give both warm-ups to one)
            client.run(run_trials, trials[:1], config, jobs=1, desc="warm-up")
        for _ in range(repeat):
            start = time.perf_counter()
            serial = run_trials(trials, config, jobs=1, desc="1 worker")
            serial_s.append(time.perf_counter() - start)
            start = time.perf_counter()
            dist = run_trials(trials, config, scheduler=address, desc="2 workers")
            dist_s.append(time.perf_counter() - start)
        tasks = [execution.Task(f"probe{i}", execution.probe_task, (args.task_s,)) for i in range(args.tasks)]
        start = time.perf_counter()
        batch = execution.run_tasks(tasks, scheduler=address, desc="overhead")
        probe_wall = time.perf_counter() - start
    rounds = math.ceil(args.tasks / 2)
    ideal = rounds * args.task_s
    per_task = (probe_wall - ideal) / rounds
    one, two = statistics.median(serial_s), statistics.median(dist_s)
    print(json.dumps({
        "benchmark": "dask_speed", "quick": args.quick,
        "cpu_cores_usable": execution.usable_cores(),
        "load_avg_1_5_15_before": [round(x, 2) for x in load_before],
        "load_avg_1_5_15_after": [round(x, 2) for x in os.getloadavg()],
        "sweep": {
            "trials": len(trials), "sim_seconds_each": duration, "realism": args.realism, "rounds": repeat,
            "wall_s_1_worker": round(one, 3), "wall_s_2_workers": round(two, 3),
            "wall_s_1_worker_rounds": [round(x, 3) for x in serial_s],
            "wall_s_2_workers_rounds": [round(x, 3) for x in dist_s],
            "speedup": round(one / two, 3), "goal_speedup": 1.7,
            "speedup_per_round": [round(a / b, 3) for a, b in zip(serial_s, dist_s, strict=True)],
            "cluster_start_s": round(cluster_start_s, 3),
            "speedup_including_cluster_start": round(one / (two + cluster_start_s), 3),
            "results_equal": _values(serial) == _values(dist),
        },
        "overhead": {
            "task_s": args.task_s, "tasks": args.tasks, "workers": 2, "wall_s": round(probe_wall, 3),
            "ideal_s": ideal, "per_task_s": round(per_task, 4),
            "share_of_task": round(per_task / args.task_s, 5), "goal_share": 0.05,
            "tasks_failed": len(batch.failed),
        },
    }, indent=2))  # fmt: skip


if __name__ == "__main__":
    main()
