"""Print JSON: start-up time of ``rina-logs --help`` (and other light commands) against ``python -c "import numpy"``.

    .venv/bin/python benchmarks/cli_startup.py [--repeat 15] [--log PATH]

Every command is a fresh process of this Python, run alternately with the baseline so both see the same
machine load; each figure is the median wall time of ``--repeat`` runs. ``ratio`` is each command's median over
the baseline's (goal for ``--help``: ratio <= 3). ``heavy`` lists which of torch, mujoco, rerun, scipy.signal,
pinocchio and numba the command left in ``sys.modules`` (expected: none).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

HEAVY = ("torch", "mujoco", "rerun", "scipy.signal", "pinocchio", "numba")
ROOT = Path(__file__).resolve().parents[1]
DEFAULT_LOG = ROOT.parent / "shared" / "corpus" / "ros1" / "example.bag"

# Runs the CLI in-process (as the console script does), then reports which heavy modules it imported.
PROBE = """
import sys
from rina_logs.cli import main
try:
    main(sys.argv[1:])
except SystemExit:
    pass
sys.stdout.flush()
print(" ".join(m for m in {heavy!r} if m in sys.modules), file=sys.stderr)
"""


def _time(cmd: list[str]) -> float:
    start = time.perf_counter()
    subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=False)
    return time.perf_counter() - start


def _heavy(args: list[str]) -> list[str]:
    probe = subprocess.run([sys.executable, "-c", PROBE.format(heavy=HEAVY), *args], capture_output=True, text=True,
                           check=False)  # fmt: skip
    return (probe.stderr.strip().splitlines() or [""])[-1].split()


def main() -> None:
    """Time each command against the numpy baseline and print the JSON summary."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=15)
    ap.add_argument("--log", type=Path, default=DEFAULT_LOG, help="raw log for `inspect` (default: corpus example.bag)")
    opts = ap.parse_args()
    exe = str(Path(sys.executable).with_name("rina-logs"))
    commands = {name: name.split() for name in ("--help", "inspect --help", "import --help", "view --help")}
    if opts.log.exists():
        commands["inspect LOG"] = ["inspect", str(opts.log)]
    baseline_cmd = [sys.executable, "-c", "import numpy"]
    times: dict[str, list[float]] = {"baseline": [], **{k: [] for k in commands}}
    for _ in range(opts.repeat):  # interleaved: a burst of load on the machine hits both sides alike
        times["baseline"].append(_time(baseline_cmd))
        for name, args in commands.items():
            times[name].append(_time([exe, *args]))
    base = statistics.median(times["baseline"])
    result = {
        "benchmark": "cli_startup", "repeat": opts.repeat, "python": platform.python_version(),
        "cpus": os.cpu_count(), "load_avg_1min": os.getloadavg()[0],
        "baseline": {"command": "python -c 'import numpy'", "median_s": round(base, 4)},
        "commands": {
            name: {"median_s": round(statistics.median(times[name]), 4),
                   "ratio": round(statistics.median(times[name]) / base, 3), "heavy": _heavy(args)}
            for name, args in commands.items()
        },
        "goal": "--help ratio <= 3",
    }  # fmt: skip
    result["goal_met"] = result["commands"]["--help"]["ratio"] <= 3.0
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
