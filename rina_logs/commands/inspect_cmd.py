"""``rina-logs inspect``: what a raw log holds, or what a Run (.parquet) says about itself."""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path
from typing import Any

from rina_logs.errors import CorruptLog
from rina_logs.importers.base import LogSummary
from rina_logs.importers.pipeline import summarize_log
from rina_logs.run import COLUMN_GROUPS, TIME_COLUMNS, Run, read_run


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``inspect`` subcommand."""
    p = sub.add_parser(
        "inspect",
        help="list a log's topics, or a Run's columns, stages, gaps and payload",
        description="On a raw log (.bag, ROS 2 bag folder, .mcap, .db3, .csv): topics, types, message counts, "
        "rates and duration; channels that cannot be decoded are named with the reason. On a Run (.parquet): "
        "columns by group, stages with their parameters, gaps, declared payload and sources. "
        "Exit code 2 with one line when the file cannot be read.",
    )
    p.add_argument("path", type=Path, metavar="PATH", help="a log or a Run (.parquet)")
    p.add_argument("--json", action="store_true", help="print the listing as JSON")
    p.set_defaults(func=run)


def log_listing(summary: LogSummary) -> dict[str, Any]:
    """Return a raw log's summary as plain JSON values."""
    return {
        "path": str(summary.path), "format": summary.format, "duration_s": round(summary.duration_s, 6),
        "start_ns": summary.start_ns, "end_ns": summary.end_ns, "notes": summary.notes,
        "topics": [{"topic": t.topic, "type": t.msgtype, "count": t.count, "rate_hz": round(t.rate_hz, 3),
                    "encoding": t.encoding, "skipped": t.skipped, "connections": t.connections}
                   for t in summary.topics],
    }  # fmt: skip


def run_listing(run_: Run) -> dict[str, Any]:
    """Return a Run's columns (grouped), stages, gaps, payload and sources as plain JSON values."""
    groups: dict[str, list[str]] = {}
    claimed: set[str] = set(TIME_COLUMNS)
    for g in sorted(COLUMN_GROUPS, key=lambda g: -len(g.prefix)):  # longest prefix first: tau_cmd before tau
        cols = [c for c in g.columns(run_.joints) if c in run_.table.columns and c not in claimed]
        if cols:
            groups[g.prefix] = cols
            claimed.update(cols)
    other = [c for c in run_.table.columns if c not in claimed]
    order = [g.prefix for g in COLUMN_GROUPS if g.prefix in groups]
    m = run_.meta
    return {
        "path": str(run_.path), "samples": len(run_), "duration_s": round(float(run_.t[-1]), 6),
        "sample_rate_hz": m.sample_rate_hz,
        "columns": {g: groups[g] for g in order} | ({"other": other} if other else {}),
        "stages": [dataclasses.asdict(s) for s in m.stages], "gaps": [dataclasses.asdict(g) for g in m.gaps],
        "topic_stats": [dataclasses.asdict(t) for t in m.topic_stats], "payload": dataclasses.asdict(m.payload),
        "terrain": m.terrain, "sources": [dataclasses.asdict(s) for s in m.sources], "nonfinite": m.nonfinite,
    }  # fmt: skip


def _print_log(d: dict[str, Any]) -> None:
    print(f"{d['path']}: {d['format']}, {len(d['topics'])} topic(s), {d['duration_s']:.3f} s")
    width = max([len(t["topic"]) for t in d["topics"]] + [5])
    for t in d["topics"]:
        extra = f"  SKIPPED: {t['skipped']}" if t["skipped"] else ""
        print(
            f"  {t['topic']:<{width}}  {t['type']:<36} {t['count']:>8} msgs  {t['rate_hz']:>9.2f} Hz"
            f"  {t['encoding']}{extra}"
        )
    for note in d["notes"]:
        print(f"  note: {note}")


def _print_run(d: dict[str, Any]) -> None:
    print(f"{d['path']}: Run, {d['samples']} samples, {d['duration_s']:.3f} s at {d['sample_rate_hz']:.2f} Hz")
    print("columns:")
    for g, cols in d["columns"].items():
        print(f"  {g:<18} {len(cols):>3}  {', '.join(cols[:4])}{' …' if len(cols) > 4 else ''}")
    print("stages:")
    for s in d["stages"]:
        print(f"  {s['name']} (v{s['version']}, {s['created_utc']}): {json.dumps(s['params'], sort_keys=True)}")
    p = d["payload"]
    declared = "undeclared" if p["label"] == "undeclared" else f"{p['label']} ({p['mass_kg']} kg at {p['offset_m']})"
    print(f"payload: {declared}; terrain: {d['terrain']}")
    print(f"gaps: {len(d['gaps'])}")
    for g in d["gaps"]:
        print(f"  {g['topic']}: {g['missing_samples']} samples missing from t_ns {g['start_t_ns']} to {g['end_t_ns']}")
    for t in d["topic_stats"]:
        print(
            f"  {t['topic']}: {t['count']} msgs, {t['rate_hz']:.2f} Hz, dropped {t['dropped']}, "
            f"duplicates {t['duplicates']}, out of order {t['out_of_order']}"
        )
    if d["nonfinite"]:
        print(f"non-finite (NaN) values: {d['nonfinite']}")
    for s in d["sources"]:
        print(f"source: {s['path']} ({s['format']}, sha256 {s['sha256'][:12]}…)")


def run(args: argparse.Namespace) -> int:
    """Print the listing of one log or Run; return 0."""
    path: Path = args.path
    if path.suffix.lower() == ".parquet":
        listing = run_listing(read_run(path))
        printer = _print_run
    else:
        summary = summarize_log(path)
        if not summary.topics or not any(t.count for t in summary.topics):
            listed = ", ".join(t.topic for t in summary.topics) or "none"
            raise CorruptLog(f"log holds no messages (topics listed: {listed})", path=path)
        listing = log_listing(summary)
        printer = _print_log
    if args.json:
        print(json.dumps(listing, indent=2, sort_keys=True))
    else:
        printer(listing)
    return 0
