"""The ``rina-logs`` command line: subcommands, one-line errors, exit codes.

Exit codes: 0 success, 1 partial failure (some inputs failed, the rest succeeded),
2 bad input or configuration (one line on stderr, no traceback).
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import os
import sys
from collections.abc import Sequence

from rina_logs import __version__
from rina_logs.commands import COMMAND_MODULES, EXIT_BAD_INPUT, error_line
from rina_logs.errors import RinaLogsError


def build_parser() -> argparse.ArgumentParser:
    """Return the top-level parser with every available subcommand registered."""
    parser = argparse.ArgumentParser(
        prog="rina-logs",
        description="Quadruped field logs -> canonical Runs -> residual dynamics, RINA compensation, diagnosis.",
    )
    parser.add_argument("--version", action="version", version=f"rina-logs {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        modname = f"rina_logs.commands.{name}"
        if importlib.util.find_spec(modname) is None:
            continue
        importlib.import_module(modname).register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI and return its exit code."""
    os.environ.setdefault("RERUN_ANALYTICS", "0")  # never let the rerun SDK phone home
    parser = build_parser()
    args = parser.parse_args(argv)
    func = getattr(args, "func", None)
    if func is None:
        parser.print_help()
        return EXIT_BAD_INPUT
    try:
        return int(func(args))
    except RinaLogsError as err:
        print(f"error: {error_line(err)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 130


def entry() -> None:
    """Console-script entry point."""
    sys.exit(main())


if __name__ == "__main__":
    entry()
