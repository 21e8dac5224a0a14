"""``rina-logs import``: field logs (ROS 1/2 bags, MCAP, CSV) -> canonical Runs, one Parquet file per log."""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import sys
import warnings
from pathlib import Path

from rina_logs import execution, storage
from rina_logs._api import collect_log_locations
from rina_logs._version import __version__
from rina_logs.commands import EXIT_BAD_INPUT, EXIT_OK, EXIT_PARTIAL, add_lcm_types_option, command_help, error_line
from rina_logs.commands.outputs import check_out_folder, removed_if_empty, run_targets
from rina_logs.commands.selection import add_execution_args
from rina_logs.errors import ConfigError, DamagedLogWarning, RinaLogsError
from rina_logs.importers.base import detect_importer
from rina_logs.importers.pipeline import DEFAULT_MAX_GAP, import_to_file
from rina_logs.importers.presets import PRESETS, get_preset
from rina_logs.importers.topicmap import TopicMap, load_topic_map
from rina_logs.run import JSONValue, RobotInfo, run_filename
from rina_logs.storage import Location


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
    p.add_argument("paths", nargs="+", metavar="PATH",
                   help="log files, ROS 2 bag folders, or folders of logs (paths or fsspec URLs)")  # fmt: skip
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
    p.add_argument("--out", required=True, metavar="DIR",
                   help="output folder: a path or an fsspec URL (file://, s3://... with s3fs installed); "
                   "for one input, a .parquet file name writes that file")  # fmt: skip
    add_execution_args(p)
    p.set_defaults(func=run)


def _out_names(logs: list[Location]) -> list[str]:
    kinds = [(log, storage.is_dir(log)) for log in logs]
    stems = [storage.name_of(log) if folder else storage.stem(log) for log, folder in kinds]
    clash = {s for s in stems if stems.count(s) > 1}
    suffixes = ["" if folder else Path(storage.name_of(log)).suffix.lstrip(".") for log, folder in kinds]
    pairs = zip(stems, suffixes, strict=True)
    names = [run_filename(f"{s}_{suffix or 'bag'}" if s in clash else s) for s, suffix in pairs]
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


def _map_for(log: Location, args: argparse.Namespace, default: TopicMap, lcm: TopicMap | None) -> TopicMap:
    """Return the map a log is read through: an LCM log without --preset/--map gets cheetah-lcm.

    A log at a URL is judged by its name (.lcm, lcmlog-*) or its first bytes, read there.
    """
    if lcm is not None and args.preset is None and args.map is None:
        try:
            if isinstance(log, str):
                if _lcm_at_url(log):
                    return lcm
            elif detect_importer(log) == "lcm":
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
    logs, errors = collect_log_locations([storage.location(p) for p in args.paths])
    out, targets = run_targets(storage.location(args.out), _out_names(logs))
    if isinstance(out, Path):
        # existing outputs are the batch layer's to judge (current: skipped; stale: refused without --force)
        local = [p for p in [*map(storage.location, args.paths), *logs] if isinstance(p, Path)]
        check_out_folder(out, force=True, inputs=local, targets=[t for t in targets if isinstance(t, Path)])
    for line in errors:
        print(f"error: {line}", file=sys.stderr)
    tasks = [
        execution.Task(str(log), import_one, (log, lmap, target, robot, args.max_gap), output=target,
                       inputs=(log,), params=import_params(lmap, robot, args.max_gap), force=args.force,
                       describe=error_line)
        for log, target in zip(logs, targets, strict=True)
        for lmap in [_map_for(log, args, tmap, lcm_map)]
    ]  # fmt: skip
    with removed_if_empty(out) if isinstance(out, Path) else contextlib.nullcontext():  # no empty --out left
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


def import_one(log: Location, tmap: TopicMap, target: Location, robot: RobotInfo, max_gap: int) -> list[str]:
    """Return the lines of one log imported to ``target``: damage warnings, then its summary.

    Streamed: memory stays bounded however long the log. Runs on a worker, so what it has to say is returned.
    Either may be a URL: the worker copies the log in and sends the Run out whole (``rina_logs.storage``); the
    Run records the URL as its source, and messages name it.
    """
    lines: list[str] = []
    with (
        storage.local_input(log) as local,
        storage.named_as(local, log),
        storage.staged_output(target) as staged,
        warnings.catch_warnings(record=True) as caught,
    ):
        warnings.simplefilter("always", DamagedLogWarning)
        done = import_to_file(local, tmap, staged, robot=robot, max_gap=max_gap, overwrite=True,
                              source=None if local == log else str(log))  # fmt: skip
    for w in caught:  # a damaged log's warning as one line; any other warning as Python shows it
        if issubclass(w.category, DamagedLogWarning):
            lines.append(f"warning: {str(w.message).replace(str(local), str(log))}")
        else:
            warnings.showwarning(w.message, w.category, w.filename, w.lineno)
    m = done.meta
    lines += [f"warning: {log}: {note}" for note in m.notes if note.startswith("damaged file:")]
    lines.append(f"{target}: {done.samples} samples, {done.duration_s:.3f} s at {m.sample_rate_hz:.1f} Hz, "
                 f"{len(m.gaps)} gap(s), payload {m.payload.label}")  # fmt: skip
    return lines


def _lcm_at_url(log: str) -> bool:
    """Return whether the log at the URL ``log`` is an LCM event log (by its name or its first bytes)."""
    from rina_logs.importers.base import LCM_MAGIC

    name = storage.name_of(log)
    if name.endswith(".lcm") or name.startswith("lcmlog"):
        return True
    if storage.is_dir(log):
        return False
    with storage.opened(log) as fh:
        return bool(fh.read(len(LCM_MAGIC)) == LCM_MAGIC)
