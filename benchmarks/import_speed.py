"""Benchmark ``rina-logs import`` against a bare rosbags AnyReader loop; print JSON.

Writes a generated ros2-standard bag (60 s at 500 Hz by default, with foot contacts and
ground-truth odometry, like the twin's logs) with ``write_log`` into a temporary folder, then

- times ``rina-logs import`` on it (in this process: read, align, write the Parquet Run),
- times a bare AnyReader loop that only deserialises the same topics' messages,
- reports messages/s and MB/s of both and their ratio (goal >= 0.7), by wall time and by the process's
  CPU time (the steadier figure on a shared machine; both loops run interleaved, best of ``--repeats``),
- measures peak memory of the import in a fresh subprocess, for this bag and one
  ``--long-factor`` times longer (goal: bounded, not proportional to the log): the growth of each, their
  ratio, and what the longer log costs per extra message (the import keeps each message's stamp, 8 bytes,
  in memory and spills the values to disk; everything else is one window of the clock at a time).

Usage: ``python benchmarks/import_speed.py [--seconds 60] [--rate 500] [--format ros2-sqlite3] [--long-factor 10]``
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.highlevel import AnyReader

from rina_logs.cli import main as cli_main
from rina_logs.importers.presets import default_typestore, get_preset
from rina_logs.replay.twin.writers import LogStreams, write_log
from rina_logs.run import JOINT_NAMES

T0_NS = 1_700_000_000_000_000_000


def generate(seconds: float, rate_hz: float, seed: int = 0) -> LogStreams:
    """Return ros2-standard streams: joints, commands, IMU, contacts, odometry at ``rate_hz``, /cmd_vel at 50 Hz."""
    rng = np.random.default_rng(seed)
    n = round(seconds * rate_hz)
    t = T0_NS + np.arange(n, dtype=np.int64) * round(1e9 / rate_hz)
    s = (t - T0_NS) * 1e-9
    q = 0.3 * np.sin(2 * np.pi * 1.5 * s[:, None] + rng.uniform(0, 2 * np.pi, 12))
    yaw = 0.1 * s
    quat = np.stack([np.cos(yaw / 2), np.zeros(n), np.zeros(n), np.sin(yaw / 2)], axis=1)
    step = max(1, round(rate_hz / 50))
    tv = t[::step]
    noise = rng.normal(0, 1, (n, 12))
    return LogStreams(
        joint_names=[f"{j}_joint" for j in JOINT_NAMES], joint_t_ns=t, q=q, dq=noise, tau_meas=5 * noise,
        cmd_t_ns=t, tau_cmd=5 * noise + 0.1, imu_t_ns=t, imu_quat_wxyz=quat, imu_gyro=noise[:, :3],
        imu_acc=noise[:, 3:6] + [0, 0, 9.81], cmd_vel_t_ns=tv, cmd_lin=rng.normal(0, 0.3, (len(tv), 3)),
        cmd_ang=rng.normal(0, 0.3, (len(tv), 3)), contacts_t_ns=t, foot_forces=np.abs(noise[:, :4]) * 40,
        odom_t_ns=t, odom_pos=np.cumsum(noise[:, :3] * 1e-3, axis=0), odom_quat_wxyz=quat,
        odom_linvel_body=noise[:, 6:9], odom_angvel_body=noise[:, 9:12],
        metadata={"terrain": "flat", "scenario": "benchmark"},
    )  # fmt: skip


def size_bytes(path: Path) -> int:
    """Return the size of a file or of every file in a folder."""
    return path.stat().st_size if path.is_file() else sum(p.stat().st_size for p in path.rglob("*") if p.is_file())


def bare_anyreader(path: Path, topics: set[str]) -> int:
    """Deserialise every message of ``topics`` with AnyReader and return how many there were."""
    files = [path]
    if path.is_dir():  # the same storage files the importer reads
        from rina_logs.importers.rosbag import _storage_files

        files = _storage_files(path)
    count = 0
    with AnyReader(files, default_typestore=default_typestore(ros1=path.suffix == ".bag")) as reader:
        conns = [c for c in reader.connections if c.topic in topics]
        deserialize = reader.deserialize
        for conn, _, raw in reader.messages(connections=conns):
            deserialize(raw, conn.msgtype)
            count += 1
    return count


def count_messages(path: Path, topics: set[str]) -> int:
    """Return how many messages of ``topics`` the bag holds (from its index; nothing is read)."""
    files = [path]
    if path.is_dir():
        from rina_logs.importers.rosbag import _storage_files

        files = _storage_files(path)
    with AnyReader(files, default_typestore=default_typestore(ros1=path.suffix == ".bag")) as reader:
        return sum(c.msgcount for c in reader.connections if c.topic in topics)


def timed(fn: Any) -> tuple[float, float]:
    """Return (wall seconds, CPU seconds of this process) of one call."""
    w0, c0 = time.perf_counter(), time.process_time()
    fn()
    return time.perf_counter() - w0, time.process_time() - c0


_MEMORY_PROBE = """
import argparse, json, sys
from rina_logs.commands import import_cmd  # only the import command: other commands' imports are not its memory
from rina_logs.robots.model import load_robot

def status_kib(key):  # /proc, not getrusage: Linux carries ru_maxrss over exec from the (large) parent
    with open("/proc/self/status") as fh:
        return next(int(line.split()[1]) for line in fh if line.startswith(key + ":"))

load_robot()
parser = argparse.ArgumentParser()
import_cmd.register(parser.add_subparsers())
args = parser.parse_args(["import", sys.argv[1], "--out", sys.argv[2], "--force"])
base = status_kib("VmHWM")
code = args.func(args)
print(json.dumps({"exit": code, "rss_before_kib": base, "rss_peak_kib": status_kib("VmHWM")}))
"""


def memory(path: Path, out: Path) -> dict[str, Any]:
    """Return peak memory of one import in a fresh interpreter."""
    proc = subprocess.run([sys.executable, "-c", _MEMORY_PROBE, str(path), str(out)], capture_output=True, text=True,
                          check=True, env={**os.environ, "RERUN_ANALYTICS": "0"})  # fmt: skip
    probe = json.loads(proc.stdout.strip().splitlines()[-1])
    return {
        "log_mb": round(size_bytes(path) / 1e6, 2),
        "run_mb": round(size_bytes(out / f"{path.stem}.parquet") / 1e6, 2),
        "rss_before_import_mb": round(probe["rss_before_kib"] / 1024, 1),
        "rss_peak_mb": round(probe["rss_peak_kib"] / 1024, 1),
        "rss_growth_mb": round((probe["rss_peak_kib"] - probe["rss_before_kib"]) / 1024, 1),
    }


def main() -> None:
    """Run the benchmark and print its JSON."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--rate", type=float, default=500.0)
    ap.add_argument("--format", default="ros2-sqlite3", help="write_log format of the generated bag")
    ap.add_argument("--long-factor", type=int, default=10, help="the long bag is this many times longer")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--bag", type=Path, help="reuse this generated bag instead of writing one")
    ap.add_argument("--long-bag", type=Path, help="reuse this long bag instead of writing one")
    args = ap.parse_args()
    topics = {s.topic for s in get_preset("ros2-standard").topics} | {"/rina_logs/metadata"}
    with tempfile.TemporaryDirectory(prefix="rina-bench-") as tmp:
        root = Path(tmp)
        suffix = {"mcap": ".mcap", "db3": ".db3", "bag": ".bag"}.get(args.format, "")
        t0 = time.perf_counter()
        bag = args.bag or write_log(root / f"bench{suffix}", generate(args.seconds, args.rate), fmt=args.format)
        write_s = time.perf_counter() - t0
        mb = size_bytes(bag) / 1e6
        n_msgs = bare_anyreader(bag, topics)
        out = root / "out"

        def do_import() -> None:
            with contextlib.redirect_stdout(io.StringIO()):  # keep stdout for the JSON
                code = cli_main(["import", str(bag), "--out", str(out), "--force"])
            if code != 0:
                raise SystemExit("import failed")

        # interleaved, best of N; CPU time as well as wall time: on a shared machine wall time mostly measures
        # the neighbours, while the process's own CPU seconds stay comparable between the two loops
        bare = [timed(lambda: bare_anyreader(bag, topics)) for _ in range(1)]
        imp = [timed(do_import) for _ in range(1)]
        for _ in range(args.repeats - 1):
            bare.append(timed(lambda: bare_anyreader(bag, topics)))
            imp.append(timed(do_import))
        t_bare, c_bare = min(w for w, _ in bare), min(c for _, c in bare)
        t_import, c_import = min(w for w, _ in imp), min(c for _, c in imp)
        mem_short = memory(bag, root / "mem_short")
        long_bag = args.long_bag or write_log(
            root / f"long{suffix}", generate(args.seconds * args.long_factor, args.rate), fmt=args.format
        )
        mem_long = memory(long_bag, root / "mem_long")
        n_long = count_messages(long_bag, topics)
    result = {
        "bag": {"format": args.format, "seconds": args.seconds, "rate_hz": args.rate, "messages": n_msgs,
                "mb": round(mb, 2), "write_s": None if args.bag else round(write_s, 2)},
        "import": {"wall_s": round(t_import, 3), "cpu_s": round(c_import, 3),
                   "messages_per_s": round(n_msgs / t_import), "mb_per_s": round(mb / t_import, 2),
                   "messages_per_cpu_s": round(n_msgs / c_import), "mb_per_cpu_s": round(mb / c_import, 2)},
        "bare_anyreader": {"wall_s": round(t_bare, 3), "cpu_s": round(c_bare, 3),
                           "messages_per_s": round(n_msgs / t_bare), "mb_per_s": round(mb / t_bare, 2),
                           "messages_per_cpu_s": round(n_msgs / c_bare), "mb_per_cpu_s": round(mb / c_bare, 2)},
        "ratio_import_to_bare": round(t_bare / t_import, 3),
        "ratio_import_to_bare_cpu": round(c_bare / c_import, 3),
        "goal_ratio": 0.7,
        "memory": {"short": mem_short, f"long_x{args.long_factor}": {**mem_long, "messages": n_long},
                   "rss_growth_ratio_long_to_short": round(mem_long["rss_growth_mb"] / max(mem_short["rss_growth_mb"],
                                                                                             1e-9), 2),
                   "rss_growth_bytes_per_extra_message": round((mem_long["rss_growth_mb"] - mem_short["rss_growth_mb"])
                                                               * 2**20 / max(n_long - n_msgs, 1), 1),
                   "goal": f"bounded: growth ratio far below the x{args.long_factor} length ratio"},
    }  # fmt: skip
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
