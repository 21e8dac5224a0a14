"""Fuzz every reader with seeded mutants of clean logs; print the counts as JSON.

Clean inputs are written by the project's own writers (``write_log``, ``write_run``) into a scratch
folder: a bare MCAP, a ROS 1 bag (plain and lz4), a bare db3, ROS 2 bag folders (sqlite3 and MCAP
storage), a CSV, a Parquet Run and a TOML topic map. Each mutant (a truncation, byte flips, a zeroed
block, a corrupted metadata.yaml, a bad topic map, an odd CSV, a corrupted Run) is read the way
``inspect`` and ``import`` read it, in a worker process with an address-space limit, one mutant at a
time under a wall-clock limit; a worker that overruns is killed (a hang) and replaced.

Each mutant is counted once as:

- ``ok``: read and equal to the clean import (the mutation changed nothing that matters);
- ``recovered``: read with a ``damaged file`` note, and every clock sample it has equals the clean
  import's sample at the same stamp;
- ``clean_errors``: a RinaLogsError whose one-line message names the file;
- ``tracebacks``: any other exception (or an error message that is not one line naming the file);
- ``hangs``: over the time limit, or the worker died (memory limit, crash);
- ``wrong``: read without any note and different from the clean import, in a format that carries
  checksums (MCAP chunks, Parquet pages), or a "recovered" Run that disagrees with the clean one;
- ``unprotected_changed``: read and different from the clean import, in a format with no integrity data
  (ROS 1 bag, sqlite3, a ROS 2 bag's CRC-less MCAP storage, CSV text, metadata.yaml, TOML): a flipped
  digit there is a valid file with another number, which no reader can tell; a cut file is never in this
  class (its start is intact, so it must read back as the clean import's prefix). Counted apart so
  that ``wrong`` stays the figure that must be 0.

Usage: ``python benchmarks/fuzz_readers.py [--mutants 1000] [--seed 0] [--timeout 30] [--mem-mb 4096]``
"""

from __future__ import annotations

import argparse
import json
import os
import random
import resource
import select
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

KINDS = ("mcap", "bag", "bag-lz4", "db3", "ros2-mcap", "ros2-sqlite3", "csv", "run", "map")
PROTECTED = {"mcap", "run"}  # CRC-checked chunks (the mcap library writes them; rosbags does not), page checksums
T0_NS = 1_700_000_000_000_000_000
CSV_MAP = """name = "fuzz-csv"
clock = "js"
[csv]
time = "t_ns"
time_unit = "ns"
[topics.js]
topic = ""
stamp = "log"
q = ["q_FR_hip", "q_FR_thigh", "q_FR_calf", "q_FL_hip", "q_FL_thigh", "q_FL_calf",
     "q_RR_hip", "q_RR_thigh", "q_RR_calf", "q_RL_hip", "q_RL_thigh", "q_RL_calf"]
"""


def _streams(seconds: float, seed: int) -> Any:
    from rina_logs.replay.twin.writers import LogStreams
    from rina_logs.run import JOINT_NAMES

    rng = np.random.default_rng(seed)
    n = round(seconds * 250)
    t = T0_NS + np.arange(n, dtype=np.int64) * 4_000_000
    s = (t - T0_NS) * 1e-9
    q = 0.3 * np.sin(2 * np.pi * 1.5 * s[:, None] + rng.uniform(0, 2 * np.pi, 12))
    quat = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
    tv = t[::10]
    return LogStreams(
        joint_names=[f"{j}_joint" for j in JOINT_NAMES], joint_t_ns=t, q=q, dq=rng.normal(0, 1, (n, 12)),
        tau_meas=rng.normal(0, 5, (n, 12)), cmd_t_ns=t.copy(), tau_cmd=rng.normal(0, 5, (n, 12)), imu_t_ns=t.copy(),
        imu_quat_wxyz=quat, imu_gyro=rng.normal(0, 0.1, (n, 3)),
        imu_acc=np.array([0, 0, 9.81]) + rng.normal(0, 0.1, (n, 3)),
        cmd_vel_t_ns=tv, cmd_lin=rng.normal(0, 0.3, (len(tv), 3)), cmd_ang=rng.normal(0, 0.3, (len(tv), 3)),
        metadata={"payload": {"label": "fuzz", "mass_kg": 1.0, "offset_m": [0.0, 0.0, 0.0]}, "terrain": "flat"},
    )  # fmt: skip


def build_corpus(root: Path, seconds: float = 1.0) -> dict[str, Path]:
    """Return the clean inputs (one per kind) written into ``root``, plus the clean Runs under root/ref."""
    from rina_logs.importers.pipeline import import_log
    from rina_logs.importers.presets import get_preset
    from rina_logs.replay.twin.writers import write_log
    from rina_logs.run import write_run

    s = _streams(seconds, 0)
    src = root / "clean"
    out = {
        "mcap": write_log(src / "log.mcap", s), "bag": write_log(src / "log.bag", s),
        "bag-lz4": write_log(src / "lz4.bag", s, fmt="bag-lz4"), "db3": write_log(src / "log.db3", s),
        "ros2-mcap": write_log(src / "bag_mcap", s, fmt="ros2-mcap"),
        "ros2-sqlite3": write_log(src / "bag_sqlite", s, fmt="ros2-sqlite3"), "csv": write_log(src / "log.csv", s),
    }  # fmt: skip
    out["run"] = write_run(import_log(out["mcap"], get_preset("ros2-standard")), src / "run.parquet")
    (src / "map.toml").write_text(CSV_MAP)
    out["map"] = src / "map.toml"
    ref = root / "ref"
    ref.mkdir()
    for kind, path in out.items():
        run = read_run(path) if kind == "run" else import_log(out["csv"] if kind == "map" else path, _tmap(kind, path))
        write_run(run, ref / f"{kind}.parquet")
    return out


def read_run(path: Path) -> Any:
    from rina_logs.run import read_run as _read

    return _read(path)


def _tmap(kind: str, path: Path) -> Any:
    from rina_logs.importers.presets import get_preset
    from rina_logs.importers.topicmap import load_topic_map

    return load_topic_map(path) if kind == "map" else get_preset("ros2-standard")


# --- mutations ---------------------------------------------------------------------------------------------


def _storage(folder: Path) -> Path:
    return next(p for p in sorted(folder.iterdir()) if p.suffix in (".db3", ".mcap"))


def _bytes_mutation(data: bytes, rng: random.Random) -> tuple[str, bytes]:
    op = rng.choice(("truncate", "flip", "zero", "flip", "truncate"))
    n = len(data)
    if op == "truncate":
        cut = rng.randrange(0, n)
        return f"truncate@{cut}", data[:cut]
    buf = bytearray(data)
    if op == "zero":
        size = rng.choice((16, 512, 4096))
        at = rng.randrange(0, max(1, n - size))
        buf[at : at + size] = bytes(min(size, n - at))
        return f"zero{size}@{at}", bytes(buf)
    k = rng.choice((1, 1, 2, 8))
    where = [rng.randrange(0, n) for _ in range(k)]
    for i in where:
        buf[i] ^= 1 << rng.randrange(8)
    return f"flip{k}@{where[0]}", bytes(buf)


_YAML_EDITS = (
    lambda t, r: t.replace("version: 9", r.choice(("version: -5", "version: nine", "version: 99", "version: [1]"))),
    lambda t, r: t.replace("topic_metadata:", "topic_metadata: oops\n    was:", 1),
    lambda t, r: t.replace("compression_mode: ''", "compression_mode: FILE").replace("compression_format: ''",
                                                                                     "compression_format: zstd"),
    lambda t, r: t.replace("compression_mode: ''", "compression_mode: MESSAGE").replace("compression_format: ''",
                                                                                        "compression_format: zstd"),
    lambda t, r: "a: &a [x,x,x,x,x,x,x,x,x,x]\n" + "".join(
        f"{chr(98 + i)}: &{chr(98 + i)} [" + ",".join([f"*{chr(97 + i)}"] * 10) + "]\n" for i in range(8)),
    lambda t, r: "a: " + "x" * (1 << 20) + "\n",
    lambda t, r: t[: r.randrange(len(t))],
    lambda t, r: "\n".join(ln for i, ln in enumerate(t.splitlines()) if i != r.randrange(len(t.splitlines()))),
    lambda t, r: t.replace("relative_file_paths:", r.choice(("relative_file_paths: 5\n  x:",
                                                             "relative_file_paths: []\n  x:")), 1),
    lambda t, r: t.replace("storage_identifier: ", "storage_identifier: rosbag_v2 #", 1),
    lambda t, r: t.replace("message_count: ", "message_count: -", 1),
    lambda t, r: "[" * 500,
)  # fmt: skip

_MAP_EDITS = (
    lambda t, r: t.replace('clock = "js"', 'clock = "nope"'),
    lambda t, r: t.replace('time_unit = "ns"', 'time_unit = "fortnights"'),
    lambda t, r: t.replace("[topics.js]", "[topics]"),
    lambda t, r: t.replace('"q_FR_hip"', "5"),
    lambda t, r: t.replace('"q_FR_hip"', '"no_such_column"'),
    lambda t, r: t[: r.randrange(len(t))],
    lambda t, r: t + "\nunknown_key = 1\n",
    lambda t, r: t.replace('stamp = "log"', 'stamp = "sometimes"'),
    lambda t, r: "x = [" * 2000,
    lambda t, r: t.replace('time = "t_ns"', "time = 99"),
)

_CSV_EDITS = (
    lambda ls, r: [*ls[:9], ls[9].rstrip("\n") + ",7\n", *ls[10:]],  # extra trailing field
    lambda ls, r: [ls[0], *(ln.replace(",", ";") for ln in ls[1:])],
    lambda ls, r: [ls[0], *(ln.replace(",", "\t") for ln in ls[1:])],
    lambda ls, r: [ls[0], ls[1].replace("q_FL_hip", "q_FR_hip"), *ls[2:]],
    lambda ls, r: ["\ufeff" + ls[0], *ls[1:]],  # BOM
    lambda ls, r: [*ls[:20], "9000000000000000000" + ls[20][ls[20].index(",") :], *ls[21:]],
    lambda ls, r: [*ls[:20], ls[20].replace(",", ",abc,", 1).replace(",", "", 1), *ls[21:]],
    lambda ls, r: [*ls[:20], ls[20][: len(ls[20]) // 2] + "\n", *ls[21:]],  # a short row mid-file
    lambda ls, r: [ls[0], ls[1], *ls[2:][::-1]],  # time backwards
    lambda ls, r: [*ls[:30], ls[30], ls[30], *ls[31:]],  # duplicated row
    lambda ls, r: [*ls[:30], ls[30].replace(ls[30].split(",")[3], "nan"), *ls[31:]],
    lambda ls, r: [ls[0]],  # header only
    lambda ls, r: ["# rina_logs: {not json\n", *ls[1:]],
    lambda ls, r: [*ls[:2]] + [ln.split(",", 1)[1] for ln in ls[2:]],  # first column dropped from data rows
)


def _run_meta_edit(path: Path, rng: random.Random) -> str:
    import pyarrow.parquet as pq

    table = pq.read_table(path)
    meta = json.loads(table.schema.metadata[b"rina_logs"])
    key, value = rng.choice(
        [
            ("sample_rate_hz", "fast"),
            ("sample_rate_hz", -1),
            ("terrain", 5),
            ("notes", "x"),
            ("schema_version", 99),
            ("robot", {"joint_names": [1]}),
            ("gaps", [{"topic": 1}]),
            ("stages", "x"),
            ("nonfinite", {"q_FR_hip": "many"}),
            ("units", {"q_FR_hip": "deg"}),
        ]
    )
    meta[key] = value
    pq.write_table(table.replace_schema_metadata({**table.schema.metadata, b"rina_logs": json.dumps(meta)}), path)
    return f"meta:{key}={value!r}"


def make_mutant(kind: str, clean: Path, dest: Path, rng: random.Random) -> tuple[str, Path]:
    """Return (what was done, path to read) for one mutant of ``clean`` written under ``dest``."""
    dest.mkdir(parents=True)
    if clean.is_dir():
        target = dest / clean.name
        shutil.copytree(clean, target)
        if rng.random() < 0.4:
            meta = target / "metadata.yaml"
            i = rng.randrange(len(_YAML_EDITS))
            meta.write_text(_YAML_EDITS[i](meta.read_text(), rng))
            return f"yaml{i}", target
        f = _storage(target)
        what, data = _bytes_mutation(f.read_bytes(), rng)
        f.write_bytes(data)
        return f"storage:{what}", target
    target = dest / clean.name
    if kind == "map":
        i = rng.randrange(len(_MAP_EDITS))
        target.write_text(_MAP_EDITS[i](clean.read_text(), rng))
        return f"map{i}", target
    if kind == "csv" and rng.random() < 0.5:
        i = rng.randrange(len(_CSV_EDITS))
        target.write_text("".join(_CSV_EDITS[i](clean.read_text().splitlines(keepends=True), rng)))
        return f"csv{i}", target
    if kind == "run" and rng.random() < 0.3:
        shutil.copy(clean, target)
        return _run_meta_edit(target, rng), target
    what, data = _bytes_mutation(clean.read_bytes(), rng)
    target.write_bytes(data)
    return what, target


# --- the worker: reads one mutant as inspect and import would ------------------------------------------------


def _compare(run: Any, ref: Any) -> str:
    """Return 'same', 'prefix' (every stamp is the clean one's, clock columns equal there) or 'different'."""
    a, b = run.table, ref.table
    if list(a.columns) == list(b.columns) and len(a) == len(b) and a.equals(b):
        return "same"
    t_ref = b["t_ns"].to_numpy()
    t = a["t_ns"].to_numpy()
    idx = np.searchsorted(t_ref, t)
    if len(t) == 0 or np.any(idx >= len(t_ref)) or not np.array_equal(t_ref[np.minimum(idx, len(t_ref) - 1)], t):
        return "different"
    cols = [c for c in b.columns if c.startswith(("q_", "dq_", "tau_meas_")) and not c.startswith("q_des")]
    for c in cols:
        if c not in a.columns or not np.array_equal(a[c].to_numpy(), b[c].to_numpy()[idx], equal_nan=True):
            return "different"
    return "prefix"


def _one(task: dict[str, Any], refs: dict[str, Any]) -> dict[str, Any]:
    from rina_logs.errors import RinaLogsError
    from rina_logs.importers.pipeline import import_log, summarize_log

    kind, path = task["kind"], Path(task["path"])
    try:
        if kind == "run":
            run = read_run(path)
        elif kind == "map":
            run = import_log(Path(task["csv"]), _tmap(kind, path))
        else:
            summarize_log(path)
            run = import_log(path, _tmap(kind, path))
    except RinaLogsError as err:
        text = str(err)
        named = (str(path), task["csv"]) if kind == "map" else (str(path),)  # a map's error may name the CSV
        one_line = "\n" not in text and any(n in text for n in named)
        return {"status": "clean_errors" if one_line else "tracebacks", "detail": text[:300]}
    except Exception as err:  # everything else is what the campaign looks for
        return {"status": "tracebacks", "detail": f"{type(err).__name__}: {str(err)[:300]}"}
    damaged = any(n.startswith("damaged file:") for n in run.meta.notes)
    got = _compare(run, refs[kind])
    if got == "same":
        return {"status": "ok"}
    if damaged and got == "prefix":
        return {"status": "recovered"}
    cut = str(task.get("what", "")).startswith(("truncate", "storage:truncate"))
    if kind in PROTECTED or cut:  # checksums, or a cut file (whose start is intact): must be same or prefix
        return {"status": "wrong", "detail": f"{'damaged, ' if damaged else ''}{got}"}
    return {"status": "unprotected_changed", "detail": f"{'flagged damaged, ' if damaged else ''}{got}"}


def worker(ref_dir: Path, mem_mb: int) -> None:
    """Answer one JSON line per task line on stdin (runs inside the memory-limited worker process)."""
    limit = mem_mb << 20
    resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    refs = {p.stem: read_run(p) for p in ref_dir.glob("*.parquet")}
    print(json.dumps({"ready": True}), flush=True)
    for line in sys.stdin:
        task = json.loads(line)
        try:
            answer = _one(task, refs)
        except MemoryError:
            answer = {"status": "hangs", "detail": "MemoryError in the worker"}
        print(json.dumps({"id": task["id"], **answer}), flush=True)


class _Worker:
    def __init__(self, ref_dir: Path, mem_mb: int) -> None:
        env = {**os.environ, "OMP_NUM_THREADS": "1"}
        self.proc = subprocess.Popen(
            [sys.executable, __file__, "--worker", str(ref_dir), "--mem-mb", str(mem_mb)],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True, env=env,
        )  # fmt: skip
        self._read(600)

    def _read(self, timeout: float) -> dict[str, Any] | None:
        assert self.proc.stdout is not None
        ready, _, _ = select.select([self.proc.stdout], [], [], timeout)
        if not ready:
            return None
        line = self.proc.stdout.readline()
        return json.loads(line) if line else None

    def ask(self, task: dict[str, Any], timeout: float) -> dict[str, Any] | None:
        assert self.proc.stdin is not None
        self.proc.stdin.write(json.dumps(task) + "\n")
        self.proc.stdin.flush()
        return self._read(timeout)

    def kill(self) -> None:
        self.proc.kill()
        self.proc.wait()


def campaign(mutants: int, seed: int, timeout: float, mem_mb: int, seconds: float = 1.0,
             keep: int = 20, progress: bool = False) -> dict[str, Any]:  # fmt: skip
    """Return the counts of a campaign of ``mutants`` mutants (seeded), with up to ``keep`` examples per bad class."""
    rng = random.Random(seed)
    counts = dict.fromkeys(("ok", "recovered", "clean_errors", "tracebacks", "hangs", "wrong",
                            "unprotected_changed"), 0)  # fmt: skip
    examples: dict[str, list[str]] = {"tracebacks": [], "hangs": [], "wrong": [], "unprotected_changed": []}
    per_kind: dict[str, dict[str, int]] = {}
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="rina-fuzz-") as tmp:
        root = Path(tmp)
        clean = build_corpus(root, seconds)
        work = _Worker(root / "ref", mem_mb)
        for i in range(mutants):
            kind = KINDS[i % len(KINDS)]
            what, path = make_mutant(kind, clean[kind], root / "m" / str(i), rng)
            task = {"id": i, "kind": kind, "path": str(path), "csv": str(clean["csv"]), "what": what}
            answer = work.ask(task, timeout)
            if answer is None or answer.get("id") != i:
                work.kill()
                answer = {"status": "hangs", "detail": f"no answer within {timeout} s (or the worker died)"}
                work = _Worker(root / "ref", mem_mb)
            status = answer["status"]
            counts[status] += 1
            per_kind.setdefault(kind, {}).setdefault(status, 0)
            per_kind[kind][status] += 1
            if status in examples and len(examples[status]) < keep:
                examples[status].append(f"{kind} {what}: {answer.get('detail', '')}")
            shutil.rmtree(root / "m" / str(i), ignore_errors=True)
            if progress and (i + 1) % 25 == 0:  # partial counts, for a campaign cut short
                print(json.dumps({"done": i + 1, **counts, "seconds": round(time.perf_counter() - t0, 1)}),
                      file=sys.stderr, flush=True)  # fmt: skip
        work.kill()
    return {"mutants": mutants, "seed": seed, **counts, "per_kind": per_kind, "examples": examples,
            "seconds": round(time.perf_counter() - t0, 1), "timeout_s": timeout, "mem_mb": mem_mb}  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    """Run a campaign (or, with --worker, be one worker) and print the counts as JSON."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mutants", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--timeout", type=float, default=30.0, help="seconds one mutant may take")
    ap.add_argument("--mem-mb", type=int, default=4096, help="address-space limit of the worker")
    ap.add_argument("--seconds", type=float, default=1.0, help="length of the clean logs")
    ap.add_argument("--worker", type=Path, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker is not None:
        worker(args.worker, args.mem_mb)
        return 0
    result = campaign(args.mutants, args.seed, args.timeout, args.mem_mb, args.seconds, progress=True)
    print(json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
