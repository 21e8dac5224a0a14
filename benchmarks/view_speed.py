"""Print JSON: seconds to export a synthetic Run with every column group to .rrd, vs writing its Parquet.

    .venv/bin/python benchmarks/view_speed.py [--duration 60] [--rate 500] [--repeat 3]

Both timings are taken in this process on the same Run: ``parquet_write_s`` (``write_run``, the
baseline) and ``export_s`` (``export_rrd`` with the bundled Go1 model: timelines, 3D robot, blueprint,
atomic save). ``export_first_s`` is the first export in the process (rerun start-up included);
``export_s`` is the median of the repeats after it. The target is export_s < 5 s for 60 s at 500 Hz.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import tempfile
import time
from pathlib import Path

os.environ.setdefault("RERUN_ANALYTICS", "0")

import numpy as np

from rina_logs.export.rerun_view import export_rrd
from rina_logs.robots.model import load_robot
from rina_logs.run import COLUMN_GROUPS, LEGS, PayloadInfo, Run, RunMeta, make_run, write_run


def synthetic_run(duration_s: float, rate_hz: float, seed: int = 0) -> Run:
    """Return a Run with every column group of the schema: a trotting robot walking forward while turning."""
    rng = np.random.default_rng(seed)
    n = round(duration_s * rate_hz)
    t = np.arange(n) / rate_hz
    phase = 2 * np.pi * 2.0 * t
    yaw = 0.2 * t
    quat = np.column_stack((np.cos(yaw / 2), np.zeros(n), np.zeros(n), np.sin(yaw / 2)))
    stance = np.column_stack([np.sin(phase + (0 if leg in ("FR", "RL") else np.pi)) > 0 for leg in LEGS])
    values: dict[str, np.ndarray] = {}
    for g in COLUMN_GROUPS:
        cols = g.columns()
        if "quat" in g.prefix:
            arr = quat
        elif g.prefix in ("contact", "gt_contact"):
            arr = stance.astype(np.float64)
        elif g.prefix == "q":
            arr = np.array([0.0, 0.8, -1.5] * 4) + 0.2 * np.sin(phase)[:, None]
        else:
            arr = rng.normal(size=(n, len(cols)))
        values.update({c: arr[:, i] for i, c in enumerate(cols)})
    meta = RunMeta(payload=PayloadInfo(label="5lb", mass_kg=2.27, offset_m=[0.0, 0.0, 0.05]), sample_rate_hz=rate_hz)
    return make_run(np.round(t * 1e9).astype(np.int64), values, meta)


def main() -> None:
    """Time the export and the Parquet baseline; print one JSON object."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--duration", type=float, default=60.0, help="seconds of synthetic data (default 60)")
    parser.add_argument("--rate", type=float, default=500.0, help="sample rate in Hz (default 500)")
    parser.add_argument("--repeat", type=int, default=3, help="timed exports after the first (default 3)")
    args = parser.parse_args()
    run = synthetic_run(args.duration, args.rate)
    robot = load_robot()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        t0 = time.perf_counter()
        parquet = write_run(run, folder / "run.parquet")
        parquet_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        rrd = export_rrd([run], folder / "view.rrd", robot=robot)
        first_s = time.perf_counter() - t0
        warm: list[float] = []
        for _ in range(max(args.repeat, 1)):
            t0 = time.perf_counter()
            export_rrd([run], rrd, robot=robot, overwrite=True)
            warm.append(time.perf_counter() - t0)
        export_s = statistics.median(warm)
        result = {
            "benchmark": "view_speed",
            "samples": len(run),
            "duration_s": args.duration,
            "rate_hz": args.rate,
            "columns": len(run.table.columns),
            "parquet_write_s": round(parquet_s, 3),
            "export_first_s": round(first_s, 3),
            "export_s": round(export_s, 3),
            "export_over_parquet": round(export_s / parquet_s, 2),
            "rrd_bytes": rrd.stat().st_size,
            "parquet_bytes": parquet.stat().st_size,
            "target_export_s": 5.0,
            "meets_target": export_s < 5.0,
            "cpu": platform.processor() or platform.machine(),
            "cpus": os.cpu_count(),
        }
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
