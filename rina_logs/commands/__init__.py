"""CLI subcommands: one module each, exposing ``register(subparsers)``.

Each module's ``register`` adds its parser(s) and sets ``func`` (``args -> int``)
as the parser default. The CLI imports only the module of the command being run
(the others are listed from :data:`COMMANDS` alone), so ``--help`` stays fast; command
modules import their heavy dependencies (torch, mujoco, rerun, scipy) inside ``run``.
"""

from __future__ import annotations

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


def command_help(name: str) -> str:
    """Return the one-line help of command ``name`` (one source for the listing and the command's parser)."""
    return COMMANDS[name].help


def error_line(err: Exception) -> str:
    """Return the text after ``error: `` for ``err``: the library's message plus the flag that fixes it, if any.

    The library says what is wrong; only the CLI knows which of its options changes that.
    """
    from rina_logs.errors import OutputExists, RobotModelMissing

    if isinstance(err, OutputExists) and err.replaceable:
        return f"{err}; pass --force to replace it"
    if isinstance(err, RobotModelMissing):
        return f"{err}; pass --robot PATH (MJCF or URDF)"
    return str(err)
