"""``rina-logs view``: Runs -> one rerun recording with a blueprint (a .rrd file or a live viewer)."""

from __future__ import annotations

import argparse
import os
import sys
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

from rina_logs.commands import command_help
from rina_logs.commands.outputs import check_out_file, runs_in
from rina_logs.errors import ConfigError

DESCRIPTION = """\
Build one rerun recording from one or more Runs (raw, estimated, residual or replayed) with a
ready-made blueprint: per-leg timelines of q, q̇, tau_cmd (a_ex), measured torque, a_act, the
residual y and the compensation ŷ; expected (cmd_vx, cmd_vy, cmd_wz) vs actual base velocity in
the base frame; contact flags and foot forces; the declared payload, stages and gaps as notes;
the diagnosis (--diagnosis results.json) as a document; and the robot in 3D, animated from its
model's geometry, with feet coloured by contact and contact-force arrows (2 mm per N).

Each Run gets its own entity prefix /<name> (default: the file stem); all share the timelines
`t` (seconds since that Run's first sample) and `log_time` (the source clock)."""

EPILOG = """\
examples:
  rina-logs view out/run.parquet --save out/run.rrd      # then: rerun out/run.rrd
  rina-logs view log.parquet replay.parquet --name field --name replay --save cmp.rrd
  rina-logs view out/residual.parquet --diagnosis out/diagnose/results.json --spawn"""


def register(subparsers: Any) -> None:
    """Add the ``view`` subcommand."""
    p = subparsers.add_parser(
        "view", help=command_help("view"), description=DESCRIPTION,
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter,
    )  # fmt: skip
    p.add_argument("runs", nargs="+", type=Path, metavar="RUN", help="Run Parquet files (any stage) or folders of them")
    target = p.add_mutually_exclusive_group(required=True)
    target.add_argument("--save", type=Path, metavar="FILE.rrd", help="write the recording to this file (atomic)")
    target.add_argument("--spawn", action="store_true", help="start a local rerun viewer and stream into it")
    p.add_argument("--diagnosis", type=Path, metavar="FILE", help="results.json of `rina-logs diagnose` to annotate")
    p.add_argument(
        "--name",
        action="append",
        dest="names",
        metavar="NAME",
        help="source name per Run, in order (repeat once per Run; default: file stems)",
    )
    p.add_argument("--model", type=Path, metavar="PATH", help="robot model (MJCF .xml or .urdf; default: bundled Go1)")
    p.add_argument("--force", action="store_true", help="replace an existing --save file")
    p.set_defaults(func=run)


SPAWN_WAIT_S = 300.0  # streaming a long Run takes a while; a viewer that never answers must not hang us


def display_problem() -> str | None:
    """Return why no viewer window can open here (Linux without X11 or Wayland), or None."""
    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        return "no display for the rerun viewer (DISPLAY and WAYLAND_DISPLAY are unset)"
    return None


def _bounded(work: Callable[[], object], seconds: float) -> None:
    """Run ``work`` in a daemon thread; re-raise its error; raise ``ConfigError`` if it is not done in time."""
    failure: list[BaseException] = []

    def target() -> None:
        try:
            work()
        except BaseException as err:  # handed to the caller's thread, which reports it
            failure.append(err)

    thread = threading.Thread(target=target, name="rerun-spawn", daemon=True)
    thread.start()
    thread.join(seconds)
    if thread.is_alive():
        raise ConfigError(f"the rerun viewer did not take the recording within {seconds:.0f} s; "
                          "write it with --save FILE.rrd instead")  # fmt: skip
    if failure:
        raise failure[0]


def run(args: argparse.Namespace) -> int:
    """Read the Runs, then save or stream the recording; return the exit code."""
    from rina_logs._api import view  # rerun and mujoco load with it: not for `view --help`
    from rina_logs.run import read_run

    os.environ.setdefault("RERUN_ANALYTICS", "0")
    paths = runs_in(args.runs)
    if args.spawn:
        problem = display_problem()
        if problem is not None:
            raise ConfigError(f"{problem}; write a recording with --save FILE.rrd and open it where there is a screen")
    else:
        check_out_file(args.save, force=args.force, inputs=paths, suffixes=(".rrd",), flag="--save")
    runs = [read_run(path) for path in paths]
    if args.spawn:
        _bounded(lambda: view(runs, None, diagnosis=args.diagnosis, names=args.names, robot=args.model), SPAWN_WAIT_S)
        print(f"streamed {len(runs)} Run(s) to the rerun viewer")
        return 0
    out = view(runs, args.save, diagnosis=args.diagnosis, names=args.names, robot=args.model, overwrite=args.force)
    print(f"wrote {out} ({len(runs)} Run(s)); open it with: rerun {out}", file=sys.stdout)
    return 0
