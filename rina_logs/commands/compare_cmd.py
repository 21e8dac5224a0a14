"""``rina-logs compare``: the paper's Tables I/II and Figs. 3/5 for the twin (closed loop) or for logs (open loop)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING, Any

from rina_logs.commands import command_help, command_line
from rina_logs.commands.outputs import check_out_folder
from rina_logs.commands.replay_cmd import adaptation_from_args, add_adaptation_args
from rina_logs.commands.selection import add_execution_args, add_where_args, no_match, select_runs_from_args
from rina_logs.errors import ConfigError
from rina_logs.models.adaptation import CLOSED_LOOP_ADAPTATION, AdaptationConfig
from rina_logs.replay.twin.presets import DEFAULT_PRESET
from rina_logs.storage import join, location

if TYPE_CHECKING:
    from rina_logs.replay.compare_report import ClosedLoopOptions

# compare options that only the twin's closed loop reads: an open-loop "Regenerate" line leaves them out
CLOSED_LOOP_ONLY = ("table", "oracle", "methods", "conditions", "terrains", "seeds", "duration", "realism", "jobs",
                    "drop_at", "drop_duration", "drop_profile", "feed", "twin")  # fmt: skip


def register(sub: Any) -> None:
    """Add the ``compare`` subcommand."""
    p = sub.add_parser(
        "compare",
        help=command_help("compare"),
        description="Closed loop (default): run every payload condition with every method over several seeds in "
        "the MuJoCo twin and write the analogue of Table I (indoor) or II (outdoor, averaged over terrains): "
        "linear/angular velocity RMSE, % improvement over the uncompensated controller (WBIC), failures marked; "
        "radar plots of per-axis RMSE (Figs. 3/5); a Markdown report with the command that regenerates it. "
        "--drop-at adds a payload-drop run and the time the residual prediction needs to recover. "
        "--open-loop RUN... makes the same table from residual prediction over historical residual Runs.",
    )
    p.add_argument("--table", choices=("indoor", "outdoor"), default="indoor", help="paper protocol (default indoor)")
    p.add_argument("--model", nargs="*", default=[], type=Path, metavar="MODEL",
                   help="trained model folders: a rina model adds RINA (and RINA-Kalman with --law kalman), "
                   "an mlp model adds MLP")  # fmt: skip
    p.add_argument("--law", nargs="+", choices=("ls", "kalman"), default=["ls", "kalman"],
                   help="adaptation laws for rina models (default both)")  # fmt: skip
    p.add_argument(
        "--methods",
        nargs="*",
        default=[],
        metavar="SPEC",
        help="extra compensator specs as the twin names them (e.g. physics:PARAMS.json); {condition} in a spec "
        "is replaced by each run's payload condition (physics:ids/{condition}/params.json: one diagnosis each)",
    )
    p.add_argument("--oracle", action="store_true",
                   help="add the Oracle column: the same controller with the true payload in its model, what knowing "
                   "the payload exactly does for it (closed loop only)")  # fmt: skip
    p.add_argument("--conditions", nargs="+", default=None, help="payload conditions (default: the table's)")
    p.add_argument("--terrains", nargs="+", default=None, help="terrains (default: the table's)")
    p.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2], help="seeds per cell (default 0 1 2)")
    p.add_argument("--duration", type=float, default=None, help="seconds per run (default: the whole profile)")
    p.add_argument("--realism", default="ideal", help="twin realism preset (default ideal)")
    p.add_argument(
        "--twin",
        default=DEFAULT_PRESET,
        help="twin preset every trial runs on: controller, plant and state estimate (go1, go1-calibrated, legacy; "
        f"`rina-logs twin list` shows them; default {DEFAULT_PRESET})",
    )
    p.add_argument(
        "--drop-at",
        type=float,
        default=None,
        metavar="S",
        help="also drop a 10 lb payload at S seconds and time the recovery of each RINA method",
    )
    p.add_argument("--feed", choices=("torque", "mpc"), default=None,
                   help="how every compensator's prediction reaches the robot: mpc = the stance legs' share as a known "
                   "trunk wrench for the MPC and the whole-body step, torque = subtracted from the motors' command "
                   "(default: each method's own: torque for rina-eq5, mpc for the others)")  # fmt: skip
    p.add_argument("--drop-duration", type=float, default=16.0, help="length of the payload-drop run (default 16 s)")
    p.add_argument("--drop-profile", default="outdoor",
                   help="command profile of the payload-drop run (default outdoor: a steady straight line, so the "
                   "error changes only because of the drop)")  # fmt: skip
    p.add_argument(
        "--open-loop",
        nargs="+",
        default=None,
        metavar="RUN",
        help="instead of the twin: residual prediction over these residual Runs (paths or fsspec URLs, or folders)",
    )
    add_adaptation_args(p, open_loop_defaults=False)
    add_execution_args(p)
    add_where_args(p)
    p.add_argument("--out", required=True, metavar="DIR",
                   help="output folder: a path or an fsspec URL (trials/, report.md, results.json, "
                   "radar.png)")  # fmt: skip
    p.add_argument("--force", action="store_true", help="replace existing outputs")
    p.set_defaults(func=run)


def _method_specs(args: argparse.Namespace) -> list[str]:
    from rina_logs.models import load_model

    specs = ["none"]
    if getattr(args, "oracle", False):
        specs.append("oracle")
    for path in args.model:
        kind = load_model(path).kind
        if kind == "mlp":
            specs.append(f"mlp:{path}")
        else:
            specs += [f"{'rina' if law == 'ls' else 'rina-kalman'}:{path}" for law in args.law]
    return specs + list(args.methods)


def adaptation_of(args: argparse.Namespace, law: str = "ls") -> AdaptationConfig:
    """Return the adaptation law the options give, options not given at the defaults of the mode that runs.

    The twin's closed loop (ŷ acts back on what is measured) has its own defaults (``CLOSED_LOOP_ADAPTATION``);
    ``--open-loop`` over recorded Runs keeps ``replay``'s.
    """
    defaults = AdaptationConfig() if args.open_loop is not None else CLOSED_LOOP_ADAPTATION
    return adaptation_from_args(args, law, defaults)


def run(args: argparse.Namespace) -> int:
    """Run the comparison and write table, plots and report; return 0, or 1 when some trials failed."""
    out = location(args.out)
    inputs = [*args.model, *map(location, args.open_loop or [])]
    check_out_folder(out, force=args.force, inputs=inputs, targets=[join(out, "report.md")])
    if not args.model and not args.methods and not args.oracle:
        raise ConfigError("nothing to compare with the uncompensated controller: give --model MODEL (rina and/or "
                          "mlp folders), --methods SPEC (e.g. physics:PARAMS.json) or --oracle")  # fmt: skip
    config = adaptation_of(args)
    for law in args.law:
        adaptation_of(args, law)
    if args.open_loop is not None:
        if args.oracle:
            raise ConfigError("--oracle needs the twin's closed loop; it has no meaning with --open-loop")
        from rina_logs.replay.compare_report import OpenLoopOptions, open_loop_compare

        selection = argparse.Namespace(runs=args.open_loop, where=args.where, catalog=args.catalog)
        runs = tuple(select_runs_from_args(selection))
        if not runs:
            return no_match("compare")
        opts = OpenLoopOptions(
            out=out, runs=runs, models=tuple(args.model), laws=tuple(args.law),
            command=command_line("compare", args, [], skip=["force", *CLOSED_LOOP_ONLY]), jobs=args.jobs,
            scheduler=args.scheduler,
        )  # fmt: skip
        return int(open_loop_compare(opts, config))
    if args.where is not None or args.catalog is not None:
        raise ConfigError("--where/--catalog select residual Runs: they need --open-loop")
    from rina_logs.plugins import compensator_factories
    from rina_logs.replay.compare_report import closed_loop_compare

    return int(closed_loop_compare(closed_loop_options(args), config, _method_specs(args), compensator_factories()))


def closed_loop_options(args: argparse.Namespace) -> ClosedLoopOptions:
    """Return the closed-loop comparison the options describe, with the command line that regenerates it."""
    from rina_logs.replay.compare_report import ClosedLoopOptions

    return ClosedLoopOptions(
        out=location(args.out), command=command_line("compare", args, [], skip=["force"]), table=args.table,
        conditions=None if args.conditions is None else tuple(args.conditions),
        terrains=None if args.terrains is None else tuple(args.terrains), seeds=tuple(args.seeds),
        duration=args.duration, realism=args.realism, laws=tuple(args.law), drop_at=args.drop_at,
        drop_duration=args.drop_duration, drop_profile=args.drop_profile, feed=args.feed, twin=args.twin,
        jobs=args.jobs, scheduler=args.scheduler,
    )  # fmt: skip
