"""The ``rina-logs`` command line: subcommands, one-line errors, exit codes.

Exit codes: 0 success, 1 partial failure (some inputs failed, the rest succeeded),
2 bad input or configuration (one line on stderr, no traceback), 3 an internal error
(a bug: one line, ``--debug`` shows the traceback), 130 interrupted (Ctrl-C),
141 stdout closed early (``rina-logs ... | head``; nothing is printed).

Only the command being run is imported (see :mod:`rina_logs.commands`), and this module
imports nothing but the standard library, so ``--help`` and Ctrl-C during start-up stay cheap.
"""

from __future__ import annotations

import os
import signal
import sys


def _interrupted_outside_main(signum: int, frame: object) -> None:
    # Ctrl-C while the CLI starts (before main's handlers) or shuts down: nothing is half-written then
    os.write(2, b"error: interrupted\n")
    os._exit(130)


# First thing when this process *is* the CLI (console script or `python -m rina_logs`), so that Ctrl-C
# during the imports below and the start of entry() cannot end in a KeyboardInterrupt traceback. A program
# that merely imports rina_logs.cli keeps its own SIGINT handling.
if os.path.basename(sys.argv[0]) == "rina-logs" or sys.argv[0].endswith(os.path.join("rina_logs", "__main__.py")):
    signal.signal(signal.SIGINT, _interrupted_outside_main)

import argparse  # noqa: E402
import importlib  # noqa: E402
import importlib.util  # noqa: E402
import traceback  # noqa: E402
from collections.abc import Sequence  # noqa: E402

from rina_logs._version import __version__  # noqa: E402
from rina_logs.commands import COMMANDS, EXIT_BAD_INPUT, EXIT_INTERNAL, EXIT_INTERRUPTED, error_line  # noqa: E402
from rina_logs.errors import RinaLogsError  # noqa: E402

EXIT_BROKEN_PIPE = 128 + 13  # what a shell reports for a writer killed by SIGPIPE


def command_in(argv: Sequence[str]) -> str | None:
    """Return the subcommand named by ``argv`` (the first word that is not a top-level option), if any."""
    for word in argv:
        if word == "--":
            return None
        if not word.startswith("-"):
            return word
    return None


def build_parser(argv: Sequence[str] | None = None) -> argparse.ArgumentParser:
    """Return the top-level parser: every subcommand registered, or with ``argv`` only the one it names.

    The others are listed with their one-line help but not imported, which keeps ``--help`` fast.
    """
    parser = argparse.ArgumentParser(
        prog="rina-logs",
        description="Quadruped field logs -> canonical Runs -> residual dynamics, RINA compensation, diagnosis.",
    )
    parser.add_argument("--version", action="version", version=f"rina-logs {__version__}")
    parser.add_argument("--debug", action="store_true", help="show the full traceback when a command fails")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    wanted = None if argv is None else command_in(argv)
    for name, cmd in COMMANDS.items():
        modname = f"rina_logs.commands.{cmd.module}"
        if (argv is None or name == wanted) and importlib.util.find_spec(modname) is not None:
            importlib.import_module(modname).register(sub)
        else:
            sub.add_parser(name, help=cmd.help, add_help=False)
    return parser


def describe_os_error(err: OSError) -> str:
    """Return an OSError as ``<file>: <what>`` (the file first, as every other error line)."""
    what = err.strerror or str(err) or type(err).__name__
    if err.filename is None:
        return what
    if err.filename2 is not None:
        return f"{err.filename} -> {err.filename2}: {what}"
    return f"{err.filename}: {what}"


def _fail(line: str, debug: bool) -> None:
    if debug:
        traceback.print_exc()
    print(line, file=sys.stderr)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI and return its exit code; every error ends as one line on stderr (``--debug``: a traceback)."""
    os.environ.setdefault("RERUN_ANALYTICS", "0")  # never let the rerun SDK phone home
    # No command renders with MuJoCo, and `import mujoco` otherwise loads an OpenGL backend: GLFW by default,
    # whose loader starts a Python subprocess to read its library's version (≈ 0.08 s of CPU at every start
    # of twin/replay, 0.2 s without bytecode). A MUJOCO_GL the user set is kept.
    os.environ.setdefault("MUJOCO_GL", "disable")
    words = list(sys.argv[1:] if argv is None else argv)
    cmd = command_in(words)
    debug = "--debug" in (words[: words.index(cmd)] if cmd is not None else words)
    try:
        parser = build_parser(words)
        args = parser.parse_args(words)
        func = getattr(args, "func", None)
        if func is None:
            parser.print_help()
            return EXIT_BAD_INPUT
        return int(func(args))
    except RinaLogsError as err:
        _fail(f"error: {error_line(err)}", debug)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        _fail("error: interrupted", debug)
        return EXIT_INTERRUPTED
    except BrokenPipeError:
        raise  # the reader of stdout went away: entry() exits quietly
    except OSError as err:  # a file that cannot be read or written is the user's (or the disk's) to fix
        _fail(f"error: {describe_os_error(err)}", debug)
        return EXIT_BAD_INPUT
    except Exception as err:
        if _from_interrupt(err):  # Ctrl-C inside a compiled kernel's call: numba reports it as a SystemError
            _fail("error: interrupted", debug)
            return EXIT_INTERRUPTED
        first = str(err).splitlines()[0] if str(err) else ""
        what = f"{type(err).__name__}: {first}" if first else type(err).__name__
        _fail(f"internal error: {what} (rerun with --debug for the traceback)", debug)
        return EXIT_INTERNAL


def _from_interrupt(err: BaseException) -> bool:
    """Return whether ``err`` was raised because of a KeyboardInterrupt (its cause or context, a few links deep).

    A SIGINT that lands while numba's dispatcher is between Python and machine code becomes "SystemError:
    CPUDispatcher(...) returned a result with an exception set", with the KeyboardInterrupt behind it.
    """
    seen = err.__cause__ or err.__context__
    for _ in range(8):
        if seen is None or isinstance(seen, KeyboardInterrupt):
            return seen is not None
        seen = seen.__cause__ or seen.__context__
    return False


def _quiet_broken_pipe() -> None:
    # Python docs, "Note on SIGPIPE": point stdout at devnull so the flush at exit cannot fail again
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.stdout.fileno())


def entry() -> None:
    """Console-script entry point: ``main`` plus a quiet exit on a closed stdout and on Ctrl-C at any moment."""
    code: int | str | None
    try:
        # from here on Ctrl-C is a KeyboardInterrupt, so that a command can clean up on its way out
        signal.signal(signal.SIGINT, signal.default_int_handler)
        try:
            code = main()
        except SystemExit as exit_:  # --help, --version and usage errors: argparse exits after printing
            code = exit_.code
        sys.stdout.flush()  # a closed pipe shows here, inside the handler, not as "Exception ignored" at exit
    except BrokenPipeError:
        _quiet_broken_pipe()
        code = EXIT_BROKEN_PIPE
    except KeyboardInterrupt:  # between main's handlers and here (or during the flush)
        print("error: interrupted", file=sys.stderr)
        code = EXIT_INTERRUPTED
    signal.signal(signal.SIGINT, _interrupted_outside_main)  # and during the interpreter's shutdown
    sys.exit(code)


if __name__ == "__main__":
    entry()
