"""The options batch verbs share: RUN... narrowed by ``--where`` over ``--catalog``, and ``--jobs``/``--scheduler``.

One place for the argument blocks (the library modules ``execution`` and ``catalog`` take plain values and do
not know about argparse) and for reading them back (``select_runs_from_args``). Runs, folders of Runs and the
catalog may be paths or fsspec URLs (``rina_logs.storage``).
"""

from __future__ import annotations

import argparse
import sys

from rina_logs.catalog import select_runs
from rina_logs.commands.outputs import runs_in
from rina_logs.execution import JOBS_ENV, SCHEDULER_ENV
from rina_logs.storage import Location, exists, is_dir, join, location


def add_execution_args(parser: argparse.ArgumentParser) -> None:
    """Add ``--jobs`` and ``--scheduler`` (``execution.run_tasks``'s ``jobs`` and ``scheduler``) to a batch verb."""
    parser.add_argument("--jobs", type=int, default=None, metavar="N",
                        help=f"local dask worker processes (default: ${JOBS_ENV}, else min(inputs, usable cores); "
                        "1 = in this process, in order)")  # fmt: skip
    parser.add_argument("--scheduler", default=None, metavar="ADDRESS",
                        help=f"run on an existing dask cluster: tcp://HOST:PORT or a scheduler file "
                        f"(default: ${SCHEDULER_ENV})")  # fmt: skip


def add_where_args(parser: argparse.ArgumentParser) -> None:
    """Add ``--where`` and ``--catalog`` (``catalog.select_runs``'s ``where`` and ``catalog``) to a verb."""
    parser.add_argument("--where", metavar="SQL", default=None,
                        help="keep only the Runs where this SQL predicate holds (DuckDB) over the catalog columns, "
                        "e.g. \"payload_label = '5lb-F' AND terrain = 'grass'\" (see `rina-logs catalog`)")  # fmt: skip
    parser.add_argument("--catalog", metavar="FILE", default=None,
                        help="catalog (rina-logs catalog; a path or an fsspec URL) that --where reads instead of the "
                        "Runs' footers; with no RUN given, every catalogued Run that matches is processed")  # fmt: skip


def add_run_selection_args(parser: argparse.ArgumentParser, *, runs_help: str) -> None:
    """Add RUN... (``runs``), ``--where``/``--catalog`` and the execution options ``--jobs``/``--scheduler``."""
    parser.add_argument("runs", nargs="*", metavar="RUN", help=runs_help)
    add_execution_args(parser)
    add_where_args(parser)


def select_runs_from_args(args: argparse.Namespace, *, raw_logs: bool = False) -> list[Location]:
    """Return the Runs ``args`` select: RUN... (folders expanded) kept where ``--where`` holds, in the given order.

    A RUN or ``--catalog`` may be a path or a URL (``file://`` is its local path; a folder at another protocol's
    URL is listed there; ``--where`` reads each Run's footer where it lies). ``raw_logs``: the verb also takes raw
    logs (it imports them itself), so files and ROS 2 bag folders are used as given; other folders are expanded.
    """
    given: list[Location] = []
    for place in map(location, args.runs):
        if raw_logs and not (is_dir(place) and not exists(join(place, "metadata.yaml"))):
            given.append(place)  # a file, or a ROS 2 bag folder: the verb imports a raw log itself
        else:
            given += runs_in([place])  # a folder with no Runs is an error here as at a path
    catalog = location(args.catalog) if args.catalog is not None else None
    return select_runs(given, args.where, catalog)


def no_match(verb: str) -> int:
    """Say that ``--where`` left nothing to do; return exit code 0 (an empty selection is not an error)."""
    print(f"{verb}: no Run matches --where", file=sys.stderr)
    return 0


__all__ = ["add_execution_args", "add_run_selection_args", "add_where_args", "no_match", "select_runs_from_args"]
