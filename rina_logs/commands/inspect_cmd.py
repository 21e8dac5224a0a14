"""``rina-logs inspect``: what a raw log holds, or what a Run (.parquet) says about itself."""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

from rina_logs.commands import add_lcm_types_option, command_help
from rina_logs.errors import CorruptLog

if TYPE_CHECKING:
    from rina_logs.importers.base import LogSummary, TopicSummary
    from rina_logs.run import Run


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``inspect`` subcommand."""
    p = sub.add_parser(
        "inspect",
        help=command_help("inspect"),
        description="On a raw log (.bag, ROS 2 bag folder, .mcap, .db3, .csv): topics, types, message counts, "
        "rates and duration; channels that cannot be decoded are named with the reason. On a Run (.parquet): "
        "columns by group, stages with their parameters, gaps, declared payload and sources. "
        "Exit code 2 with one line when the file cannot be read.",
    )
    p.add_argument("path", type=Path, metavar="PATH", help="a log or a Run (.parquet)")
    p.add_argument("--json", action="store_true", help="print the listing as JSON")
    add_lcm_types_option(
        p,
        "folder of .lcm type files an LCM log's channels are matched against by fingerprint (repeatable; "
        "the bundled Cheetah-software types are always known), as for import",
    )
    p.set_defaults(func=run)


# A rate needs a span: ten messages stamped 0..9 ns are not a 1 GHz topic. Below this span (or under two
# messages) the rate is unknown (null in JSON, "n/a" in the listing); no robot topic runs above 100 kHz.
MIN_RATE_SPAN_NS = 10_000


def topic_rate_hz(t: TopicSummary) -> float | None:
    """Return a topic's mean message rate, or None when its stamps span too little time to tell one."""
    if t.count < 2 or t.first_ns is None or t.last_ns is None or t.last_ns - t.first_ns < MIN_RATE_SPAN_NS:
        return None
    return round(float(t.rate_hz), 3)


def log_listing(summary: LogSummary) -> dict[str, Any]:
    """Return a raw log's summary as plain JSON values (``rate_hz`` None where it cannot be told)."""
    return {
        "path": str(summary.path), "format": summary.format, "duration_s": round(summary.duration_s, 6),
        "start_ns": summary.start_ns, "end_ns": summary.end_ns, "notes": summary.notes,
        "topics": [{"topic": t.topic, "type": t.msgtype, "count": t.count, "rate_hz": topic_rate_hz(t),
                    "encoding": t.encoding, "skipped": t.skipped, "connections": t.connections}
                   for t in summary.topics],
    }  # fmt: skip


def run_listing(run_: Run) -> dict[str, Any]:
    """Return a Run's columns (grouped), stages, gaps, payload and sources as plain JSON values."""
    from rina_logs.run import COLUMN_GROUPS, TIME_COLUMNS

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
        rate = "n/a" if t["rate_hz"] is None else f"{t['rate_hz']:.2f}"
        print(f"  {t['topic']:<{width}}  {t['type']:<36} {t['count']:>8} msgs  {rate:>9} Hz  {t['encoding']}{extra}")
    for note in d["notes"]:
        print(f"  note: {note}")


def _unique(items: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Return ``items`` without repeats, first one kept (a CSV gives each stream the same "csv" topic)."""
    seen: set[str] = set()
    out = []
    for item in items:
        key = json.dumps(item, sort_keys=True)
        if key not in seen:
            seen.add(key)
            out.append(item)
    return out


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
    for t in _unique(d["topic_stats"]):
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
    from rina_logs.importers.pipeline import summarize_log  # imported here: `inspect --help` stays fast
    from rina_logs.run import read_run

    path: Path = args.path
    if path.suffix.lower() == ".parquet":
        listing = run_listing(read_run(path))
        printer = _print_run
    else:
        dirs = [str(d) for d in args.lcm_types]
        if dirs:
            from rina_logs.importers.lcm_reader import type_registry

            type_registry(dirs)  # a bad type file or folder is one error naming it, whatever the log
        summary = summarize_log(path, lcm_types=dirs)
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
