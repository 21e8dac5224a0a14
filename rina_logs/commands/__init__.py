"""CLI subcommands: one module each, exposing ``register(subparsers)``.

Each module's ``register`` adds its parser(s) and sets ``func`` (``args -> int``)
as the parser default. The CLI imports only the module of the command being run
(the others are listed from :data:`COMMANDS` alone), so ``--help`` stays fast; command
modules import their heavy dependencies (torch, mujoco, rerun, scipy) inside ``run``.
"""

from __future__ import annotations

import argparse
import shlex
import sys
import warnings
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import NamedTuple

# Exit codes of every subcommand: all done; some inputs failed (the rest were processed); bad input or usage.
EXIT_OK, EXIT_PARTIAL, EXIT_BAD_INPUT = 0, 1, 2
# A bug (an exception that is not about the user's input), and Ctrl-C (128 + SIGINT, as shells report it).
EXIT_INTERNAL, EXIT_INTERRUPTED = 3, 130


class Command(NamedTuple):
    """One subcommand: the module that registers it and its one-line help for the top-level listing."""

    module: str
    help: str


COMMANDS: dict[str, Command] = {
    "import": Command("import_cmd", "import field logs into canonical Runs (Parquet)"),
    "inspect": Command("inspect_cmd", "list a log's topics, or a Run's columns, stages, gaps and payload"),
    "catalog": Command("catalog_cmd", "one row per Run (source, robot, duration, payload, stages...) into a catalog"),
    "twin": Command("twin_cmd", "MuJoCo Go1 twin: list scenarios, run one into a log"),
    "estimate": Command("estimate_cmd", "estimate base state, contacts and accelerations; compute a_act, y and r"),
    "dataset": Command("dataset_cmd", "build or describe a residual dataset (x, y, payload condition)"),
    "train": Command("train_cmd", "train RINA (Psi, zeta; Algorithm 1) or the MLP baseline on a dataset"),
    "evaluate": Command("evaluate_cmd", "residual prediction RMSE: zero, MLP, RINA adapted, RINA oracle; ID vs OOD"),
    "replay": Command("replay_cmd", "replay compensators open loop over residual Runs (RINA Algorithm 2, MLP, none)"),
    "compare": Command(
        "compare_cmd", "compare compensators over payload conditions x methods (x terrains) x seeds, as Tables I/II"
    ),
    "diagnose": Command(
        "diagnose_cmd",
        "find the physical effect behind a Run's residual, fit it, write the augmented model and a report",
    ),
    "view": Command("view_cmd", "rerun timelines and 3D robot for Runs (.rrd file or live viewer)"),
    "demo": Command("demo_cmd", "run every stage on the sample logs and write a report + .rrd"),
}

COMMAND_MODULES: tuple[str, ...] = tuple(c.module for c in COMMANDS.values())


def add_lcm_types_option(p: argparse.ArgumentParser, help: str) -> None:
    """Add the repeatable ``--lcm-types DIR`` option (folders of .lcm type files) that import and inspect share."""
    p.add_argument("--lcm-types", type=Path, action="append", default=[], metavar="DIR", help=help)


def command_help(name: str) -> str:
    """Return the one-line help of command ``name`` (one source for the listing and the command's parser)."""
    return COMMANDS[name].help


@contextmanager
def deprecation_notes() -> Iterator[None]:
    """Return a context that prints each deprecation raised inside it once, as a ``note:`` line on stderr.

    Python hides DeprecationWarning outside ``__main__``; a user of an old option name (``--effect friction:...``)
    should still read that it changed. Other warnings are shown as Python shows them.
    """
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", DeprecationWarning)
        yield
    seen: set[str] = set()
    for w in caught:
        if not issubclass(w.category, DeprecationWarning):
            warnings.showwarning(w.message, w.category, w.filename, w.lineno)
        elif str(w.message) not in seen:
            seen.add(str(w.message))
            print(f"note: {w.message}", file=sys.stderr)


# The library argument an error is about (RinaLogsError.parameter) -> what the CLI user changes instead.
PARAMETER_OPTIONS: dict[str, str] = {
    "names": "--name, once per Run",
    "save": "--save FILE.rrd",
    "adapt_s": "--adapt-s",
    "jobs": "--jobs",
    "threads": "--threads",
    "where": "--where",
    "catalog": "RUN paths or --catalog FILE",
    "drop_at": "--drop-at",
    "feed": "compare --feed",
    "lcm_types": "--lcm-types",
    "effect": "--effect",
    "payload": "rina-logs import --payload LABEL",
}


def error_line(err: Exception) -> str:
    """Return the text after ``error: `` for ``err``: the library's message plus the option that fixes it, if any.

    The library says what is wrong (and which of its arguments changes that); only the CLI knows its options.
    """
    from rina_logs.errors import OutputExists, RinaLogsError, RobotModelMissing

    if isinstance(err, OutputExists) and err.replaceable:
        return f"{err}; pass --force to replace it"
    if isinstance(err, RobotModelMissing):
        return f"{err}; pass --robot PATH (MJCF or URDF)"
    option = PARAMETER_OPTIONS.get(err.parameter or "") if isinstance(err, RinaLogsError) else None
    return f"{err} ({option})" if option else str(err)


def command_line(prog: str, args: argparse.Namespace, positional: Sequence[str], skip: Sequence[str] = ()) -> str:
    """Return the shell command that regenerates an output, every option spelled out from ``args``."""
    words = ["rina-logs", *prog.split()]
    for name in positional:
        value = getattr(args, name)
        words += [str(v) for v in value] if isinstance(value, list) else [str(value)]
    for key, value in sorted(vars(args).items()):
        if key in positional or key in skip or key in ("func", "command") or callable(value):
            continue
        flag = "--" + key.replace("_", "-")
        if isinstance(value, bool):
            words += [flag] if value else []
        elif value is None or (isinstance(value, list) and not value):
            continue
        elif isinstance(value, list):
            words += [flag, *(str(v) for v in value)]
        else:
            words += [flag, str(value)]
    return shlex.join(words)
