"""``rina-logs import``: field logs (ROS 1/2 bags, MCAP, CSV) -> canonical Runs, one Parquet file per log."""

from __future__ import annotations

import argparse
import dataclasses
import sys
import warnings
from pathlib import Path

from rina_logs import execution
from rina_logs._api import collect_logs
from rina_logs._version import __version__
from rina_logs.commands import EXIT_BAD_INPUT, EXIT_OK, EXIT_PARTIAL, add_lcm_types_option, command_help, error_line
from rina_logs.commands.outputs import check_out_folder, removed_if_empty
from rina_logs.errors import ConfigError, DamagedLogWarning, RinaLogsError
from rina_logs.importers.base import detect_importer
from rina_logs.importers.pipeline import DEFAULT_MAX_GAP, import_to_file
from rina_logs.importers.presets import PRESETS, get_preset
from rina_logs.importers.topicmap import TopicMap, load_topic_map
from rina_logs.run import JSONValue, RobotInfo, run_filename


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``import`` subcommand."""
    p = sub.add_parser(
        "import",
        help=command_help("import"),
        description="Import ROS 1 bags (.bag, plain/bz2/lz4), ROS 2 bags (folders with metadata.yaml, sqlite3 or "
        "MCAP storage, split), bare .mcap/.db3 files, CSV and LCM event logs (.lcm, lcmlog-*) into canonical Runs, "
        "one DIR/<stem>.parquet per log. "
        "A folder argument imports every log in it. Topics are resampled onto the joint-state clock; gaps longer "
        "than --max-gap samples are recorded and left as NaN. Exit code 0: all imported; 1: some failed; "
        "2: all failed or bad usage.",
    )
    p.add_argument(
        "paths", nargs="+", type=Path, metavar="PATH", help="log files, ROS 2 bag folders, or folders of logs"
    )
    how = p.add_mutually_exclusive_group()
    how.add_argument(
        "--preset",
        choices=sorted(PRESETS),
        default=None,
        help="topic layout preset (default ros2-standard; CSV in Run column names needs none)",
    )
    how.add_argument(
        "--map",
        type=Path,
        metavar="FILE",
        help="TOML topic map for any other layout (see the README, section Topic maps)",
    )
    p.add_argument("--robot", type=Path, metavar="PATH", help="robot model (MJCF or URDF); default the bundled Go1")
    p.add_argument(
        "--max-gap",
        type=int,
        default=DEFAULT_MAX_GAP,
        metavar="N",
        help=f"a topic silent for more than N of its samples is a gap (default {DEFAULT_MAX_GAP})",
    )
    add_lcm_types_option(
        p,
        "folder of .lcm type files for LCM logs, matched by fingerprint (repeatable; bundled: Cheetah-software "
        "leg, estimator and IMU types). LCM logs use the cheetah-lcm preset unless --preset/--map says otherwise",
    )
    p.add_argument("--force", action="store_true", help="replace existing output files (current ones are skipped)")
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="output folder")
    execution.add_execution_args(p)
    p.set_defaults(func=run)


def _out_names(logs: list[Path]) -> list[str]:
    stems = [log.stem if log.is_file() else log.name for log in logs]
    clash = {s for s in stems if stems.count(s) > 1}
    pairs = zip(stems, logs, strict=True)
    names = [run_filename(f"{s}_{log.suffix.lstrip('.') or 'bag'}" if s in clash else s) for s, log in pairs]
    seen: dict[str, int] = {}
    unique = []
    for name in names:  # the same stem and format from two folders: number the later ones
        seen[name] = seen.get(name, 0) + 1
        unique.append(name if seen[name] == 1 else name.replace(".parquet", f"_{seen[name]}.parquet"))
    return unique


def _topic_map(args: argparse.Namespace, preset: str = "ros2-standard") -> TopicMap:
    # a CSV is read through a map only if the map has a [csv] table; otherwise it must use Run column names
    tmap = load_topic_map(args.map) if args.map is not None else get_preset(args.preset or preset)
    if args.lcm_types:
        tmap = dataclasses.replace(tmap, msg_dirs=[*tmap.msg_dirs, *(str(d) for d in args.lcm_types)])
    return tmap


def _map_for(log: Path, args: argparse.Namespace, default: TopicMap, lcm: TopicMap | None) -> TopicMap:
    """Return the map a log is read through: an LCM log without --preset/--map gets cheetah-lcm."""
    if lcm is not None and args.preset is None and args.map is None:
        try:
            if detect_importer(log) == "lcm":
                return lcm
        except RinaLogsError:
            pass  # the importer reports it with the log's own error
    return default


def run(args: argparse.Namespace) -> int:
    """Import every log; return 0 when all imported, 1 when some failed, 2 when all failed."""
    from rina_logs.robots.model import load_robot  # pinocchio: not for `import --help`

    if args.max_gap < 0:
        raise ConfigError(f"--max-gap must be >= 0, got {args.max_gap}")
    tmap = _topic_map(args)
    lcm_map = _topic_map(args, "cheetah-lcm") if args.preset is None and args.map is None else None
    if args.lcm_types:
        from rina_logs.importers.lcm_schema import type_registry

        type_registry([str(d) for d in args.lcm_types])  # a bad type file is one error before any import
    robot: RobotInfo = load_robot(args.robot).info()
    logs, errors = collect_logs(list(args.paths))
    names = _out_names(logs)
    # existing outputs are the batch layer's to judge (current: skipped; stale: refused without --force)
    check_out_folder(args.out, force=True, inputs=[*args.paths, *logs], targets=[args.out / n for n in names])
    for line in errors:
        print(f"error: {line}", file=sys.stderr)
    tasks = [
        execution.Task(str(log), import_one, (log, lmap, args.out / name, robot, args.max_gap), output=args.out / name,
                       inputs=(log,), params=import_params(lmap, robot, args.max_gap), force=args.force,
                       describe=error_line)
        for log, name in zip(logs, names, strict=True)
        for lmap in [_map_for(log, args, tmap, lcm_map)]
    ]  # fmt: skip
    with removed_if_empty(args.out):  # a failed import leaves no empty --out folder behind
        batch = execution.run_tasks(tasks, jobs=args.jobs, scheduler=args.scheduler, desc="import",
                                    on_outcome=execution.echo)  # fmt: skip
    execution.report(batch, verb="import")
    errors += [o.error or "" for o in batch.failed]
    ok = len(batch.outcomes) - len(batch.failed)
    if not errors:
        return EXIT_OK
    return EXIT_PARTIAL if ok else EXIT_BAD_INPUT


def import_params(tmap: TopicMap, robot: RobotInfo, max_gap: int) -> dict[str, JSONValue]:
    """Return the parameters an import output depends on (recorded for resume)."""
    return {"stage": "import", "version": __version__, "topic_map": repr(tmap), "robot": repr(robot),
            "max_gap": max_gap}  # fmt: skip


def import_one(log: Path, tmap: TopicMap, target: Path, robot: RobotInfo, max_gap: int) -> list[str]:
    """Return the lines of one log imported to ``target``: damage warnings, then its summary.

    Streamed: memory stays bounded however long the log. Runs on a worker, so what it has to say is returned.
    """
    lines: list[str] = []
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", DamagedLogWarning)
        done = import_to_file(log, tmap, target, robot=robot, max_gap=max_gap, overwrite=True)
    for w in caught:  # a damaged log's warning as one line; any other warning as Python shows it
        if issubclass(w.category, DamagedLogWarning):
            lines.append(f"warning: {w.message}")
        else:
            warnings.showwarning(w.message, w.category, w.filename, w.lineno)
    m = done.meta
    lines += [f"warning: {log}: {note}" for note in m.notes if note.startswith("damaged file:")]
    lines.append(f"{done.path}: {done.samples} samples, {done.duration_s:.3f} s at {m.sample_rate_hz:.1f} Hz, "
                 f"{len(m.gaps)} gap(s), payload {m.payload.label}")  # fmt: skip
    return lines
