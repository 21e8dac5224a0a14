"""The Runs a batch verb works on: positional RUNs and folders, narrowed by ``--where`` over ``--catalog``.

One place for the argument block that estimate, diagnose and dataset build share (RUN..., ``--where``,
``--catalog``, ``--jobs``, ``--scheduler``) and for reading it back (``select_runs_from_args``).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from rina_logs import execution
from rina_logs.catalog import add_where_args, select_runs
from rina_logs.commands.outputs import runs_in
from rina_logs.errors import ConfigError
from rina_logs.storage import Location, location, runs_at


def add_run_selection_args(parser: argparse.ArgumentParser, *, runs_help: str) -> None:
    """Add RUN... (``runs``), ``--where``/``--catalog`` and the execution options ``--jobs``/``--scheduler``."""
    parser.add_argument("runs", nargs="*", metavar="RUN", help=runs_help)
    execution.add_execution_args(parser)
    add_where_args(parser)


def select_runs_from_args(args: argparse.Namespace, *, raw_logs: bool = False) -> list[Path]:
    """Return the Runs ``args`` select: RUN... (folders expanded) kept where ``--where`` holds, in the given order.

    ``raw_logs``: the verb also takes raw logs (it imports them itself), so names are used as given. A ``file://``
    URL is its local path; URLs of other protocols are taken by ``remote_runs_from_args`` only.
    """
    places = [location(p) for p in args.runs]
    remote = [p for p in places if not isinstance(p, Path)]
    if remote:
        raise ConfigError(f"this command reads Runs from paths and file:// URLs only, not {remote[0]}")
    local = [p for p in places if isinstance(p, Path)]
    given = local if raw_logs else runs_in(local)
    return select_runs(given, args.where, args.catalog)


def remote_runs_from_args(args: argparse.Namespace, *, raw_logs: bool = False) -> list[Location]:
    """Return the Runs ``args`` select where RUN... may also be URLs of other protocols (folders listed there).

    ``--where``/``--catalog`` read each Run's footer here, so they select local Runs only. ``raw_logs`` as for
    ``select_runs_from_args``.
    """
    places = [location(p) for p in args.runs]
    if all(isinstance(p, Path) for p in places):
        return list(select_runs_from_args(args, raw_logs=raw_logs))
    if args.where is not None or args.catalog is not None:
        raise ConfigError("--where/--catalog select local Runs; give the Runs' URLs without them")
    found: list[Location] = []
    for p in places:
        if isinstance(p, Path):
            found += [p] if raw_logs else runs_in([p])
        else:
            found += runs_at(p)
    return found


def no_match(verb: str) -> int:
    """Say that ``--where`` left nothing to do; return exit code 0 (an empty selection is not an error)."""
    print(f"{verb}: no Run matches --where", file=sys.stderr)
    return 0


__all__ = ["add_run_selection_args", "no_match", "remote_runs_from_args", "select_runs_from_args"]
