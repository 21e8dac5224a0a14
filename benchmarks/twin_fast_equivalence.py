"""Print JSON: how far the twin's compiled controller path drifts from the numpy reference path over a closed loop.

    .venv/bin/python benchmarks/twin_fast_equivalence.py [--duration 20] [--payload 7.5lb-FL] [--twin go1]

Runs the same scenario and seed twice in one process: with the default ``WBICController`` (task list, task
priorities, QP set-up and MPC condensing in compiled kernels that sum in another order) and with
``WBICController(reference=True)`` (the plain numpy code), then reports, per logged column, the largest absolute
difference and that difference over the column's largest magnitude. The goal is < 1e-9 relative on every column.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import json  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from rina_logs.replay.twin.controller import WBICController  # noqa: E402
from rina_logs.replay.twin.presets import controller_config  # noqa: E402
from rina_logs.replay.twin.scenarios import get_scenario  # noqa: E402
from rina_logs.replay.twin.sim import simulate  # noqa: E402


def main() -> None:
    """Run both paths and print the JSON."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--duration", type=float, default=20.0)
    parser.add_argument("--payload", default="7.5lb-FL")
    parser.add_argument("--twin", default="go1")
    parser.add_argument("--scenario", default="mount")
    args = parser.parse_args()
    scenario = get_scenario(args.scenario).with_overrides(twin=args.twin, payload=args.payload)
    simulate(scenario, duration=0.05)  # compiled kernels loaded outside the timings
    t0 = time.process_time()
    fast = simulate(scenario, duration=args.duration)
    t1 = time.process_time()
    ref_ctl = WBICController(config=controller_config(args.twin), reference=True)
    ref = simulate(scenario, duration=args.duration, controller=ref_ctl)
    t2 = time.process_time()
    columns: dict[str, dict[str, float]] = {}
    for f in dataclasses.fields(fast):
        a, b = getattr(fast, f.name), getattr(ref, f.name)
        if not isinstance(a, np.ndarray) or not a.size:
            continue
        if a.shape != b.shape:
            columns[f.name] = {"max_abs": float("inf"), "max_rel": float("inf")}
            continue
        diff = np.abs(a.astype(float) - b.astype(float))
        scale = max(float(np.abs(b.astype(float)).max()), 1e-300)
        columns[f.name] = {"max_abs": float(diff.max()), "max_rel": float(diff.max()) / scale}
    worst = max(c["max_rel"] for c in columns.values())
    print(json.dumps({
        "benchmark": "twin_fast_equivalence",
        "scenario": args.scenario, "twin": args.twin, "payload": args.payload, "simulated_s": args.duration,
        "fell": [bool(fast.fell), bool(ref.fell)],
        "cpu_s": {"compiled": round(t1 - t0, 2), "reference": round(t2 - t1, 2)},
        "worst_relative": worst, "goal_relative": 1e-9, "met": worst < 1e-9,
        "columns": columns,
    }, indent=2))  # fmt: skip


if __name__ == "__main__":
    main()
