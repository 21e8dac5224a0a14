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


def add_run_selection_args(parser: argparse.ArgumentParser, *, runs_help: str) -> None:
    """Add RUN... (``runs``), ``--where``/``--catalog`` and the execution options ``--jobs``/``--scheduler``."""
    parser.add_argument("runs", nargs="*", type=Path, metavar="RUN", help=runs_help)
    execution.add_execution_args(parser)
    add_where_args(parser)


def select_runs_from_args(args: argparse.Namespace, *, raw_logs: bool = False) -> list[Path]:
    """Return the Runs ``args`` select: RUN... (folders expanded) kept where ``--where`` holds, in the given order.

    ``raw_logs``: the verb also takes raw logs (it imports them itself), so names are used as given.
    """
    given = [Path(p) for p in args.runs] if raw_logs else runs_in(args.runs)
    return select_runs(given, args.where, args.catalog)


def no_match(verb: str) -> int:
    """Say that ``--where`` left nothing to do; return exit code 0 (an empty selection is not an error)."""
    print(f"{verb}: no Run matches --where", file=sys.stderr)
    return 0


__all__ = ["add_run_selection_args", "no_match", "select_runs_from_args"]
