"""Benchmark importing an LCM log against importing the same streams as MCAP, and against a bare EventLog loop.

Writes generated streams (``import_speed.generate``: 60 s at 500 Hz by default, with foot contacts and ground
truth, like the twin's logs) as ``.lcm`` (cheetah-lcm layout) and ``.mcap`` (ros2-standard) into a temporary
folder, then, interleaved, best of ``--repeats``, by wall time and by process CPU time:

- ``import_log`` of the LCM log through ``cheetah-lcm`` (read, decode by fingerprint, align, derive a_ex),
- ``import_log`` of the MCAP log through ``ros2-standard`` (the baseline: the format the twin writes by default),
- a bare ``lcm.EventLog`` loop that only reads the events (the floor for any LCM reader).

Prints JSON: seconds, events/s, and the ratios LCM/MCAP and LCM/bare.

Usage: ``python benchmarks/lcm_import.py [--seconds 60] [--rate 500] [--repeats 3]``
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import lcm

from rina_logs.importers.pipeline import import_log
from rina_logs.importers.presets import get_preset
from rina_logs.replay.twin.writers import write_log

sys.path.insert(0, str(Path(__file__).resolve().parent))
from import_speed import generate


def _bare(path: Path) -> int:
    log = lcm.EventLog(str(path), "r")
    n = 0
    for _ in log:
        n += 1
    log.close()
    return n


def _timed(fn: Callable[[], object]) -> tuple[float, float]:
    w, c = time.perf_counter(), time.process_time()
    fn()
    return time.perf_counter() - w, time.process_time() - c


def main() -> None:
    """Print the benchmark's JSON."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--rate", type=float, default=500.0)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    streams = generate(args.seconds, args.rate)
    with tempfile.TemporaryDirectory() as tmp:
        lcm_path = write_log(Path(tmp) / "log.lcm", streams)
        mcap_path = write_log(Path(tmp) / "log.mcap", streams)
        events = _bare(lcm_path)
        cases: dict[str, Callable[[], object]] = {
            "lcm_import": lambda: import_log(lcm_path, get_preset("cheetah-lcm")),
            "mcap_import": lambda: import_log(mcap_path, get_preset("ros2-standard")),
            "lcm_bare_eventlog": lambda: _bare(lcm_path),
        }
        best: dict[str, list[float]] = {k: [float("inf"), float("inf")] for k in cases}
        for _ in range(args.repeats):
            for name, fn in cases.items():
                wall, cpu = _timed(fn)
                best[name] = [min(best[name][0], wall), min(best[name][1], cpu)]
        sizes = {"lcm_bytes": lcm_path.stat().st_size, "mcap_bytes": mcap_path.stat().st_size}
    out = {
        "seconds_of_log": args.seconds, "rate_hz": args.rate, "events": events, **sizes,
        **{f"{k}_wall_s": round(v[0], 4) for k, v in best.items()},
        **{f"{k}_cpu_s": round(v[1], 4) for k, v in best.items()},
        "lcm_import_events_per_s_cpu": round(events / best["lcm_import"][1]),
        "ratio_lcm_to_mcap_import_cpu": round(best["lcm_import"][1] / best["mcap_import"][1], 3),
        "ratio_lcm_import_to_bare_eventlog_cpu": round(best["lcm_import"][1] / best["lcm_bare_eventlog"][1], 2),
    }  # fmt: skip
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
