"""CLI subcommands: one module each, exposing ``register(subparsers)``.

Each module's ``register`` adds its parser(s) and sets ``func`` (``args -> int``)
as the parser default. The CLI imports only the modules listed here.
"""

# Exit codes of every subcommand: all done; some inputs failed (the rest were processed); bad input or usage.
EXIT_OK, EXIT_PARTIAL, EXIT_BAD_INPUT = 0, 1, 2

COMMAND_MODULES: tuple[str, ...] = (
    "import_cmd",
    "inspect_cmd",
    "catalog_cmd",
    "twin_cmd",
    "estimate_cmd",
    "dataset_cmd",
    "train_cmd",
    "evaluate_cmd",
    "replay_cmd",
    "compare_cmd",
    "diagnose_cmd",
    "view_cmd",
    "demo_cmd",
)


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
