"""``rina-logs view``: Runs -> one rerun recording with a blueprint (a .rrd file or a live viewer)."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import Any

from rina_logs._api import view
from rina_logs.run import read_run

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
        "view", help="rerun timelines and 3D robot for Runs (.rrd file or live viewer)", description=DESCRIPTION,
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter,
    )  # fmt: skip
    p.add_argument("runs", nargs="+", type=Path, metavar="RUN", help="Run Parquet file(s) (any stage)")
    target = p.add_mutually_exclusive_group(required=True)
    target.add_argument("--save", type=Path, metavar="FILE.rrd", help="write the recording to this file (atomic)")
    target.add_argument("--spawn", action="store_true", help="start a local rerun viewer and stream into it")
    p.add_argument("--diagnosis", type=Path, metavar="FILE", help="results.json of `rina-logs diagnose` to annotate")
    p.add_argument("--name", action="append", dest="names", metavar="NAME",
                   help="source name per Run, in order (repeat once per Run; default: file stems)")
    p.add_argument("--model", type=Path, metavar="PATH", help="robot model (MJCF .xml or .urdf; default: bundled Go1)")
    p.add_argument("--force", action="store_true", help="replace an existing --save file")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Read the Runs, then save or stream the recording; return the exit code."""
    os.environ.setdefault("RERUN_ANALYTICS", "0")
    runs = [read_run(path) for path in args.runs]
    out = view(runs, None if args.spawn else args.save, diagnosis=args.diagnosis, names=args.names, robot=args.model,
               overwrite=args.force)  # fmt: skip
    if out is None:
        print(f"streamed {len(runs)} Run(s) to the rerun viewer")
        return 0
    print(f"wrote {out} ({len(runs)} Run(s)); open it with: rerun {out}", file=sys.stdout)
    return 0
