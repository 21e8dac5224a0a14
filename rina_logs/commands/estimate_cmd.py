"""``rina-logs estimate``: canonical Runs -> Runs with base state, contacts, accelerations and residuals."""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

from rina_logs import execution
from rina_logs._api import estimate_with_notes
from rina_logs._version import __version__
from rina_logs.commands import command_help, error_line
from rina_logs.commands.outputs import check_out_folder, run_targets
from rina_logs.commands.selection import add_run_selection_args, no_match, select_runs_from_args
from rina_logs.dynamics_stage import ALIGNMENTS, STANCE_PRIORS
from rina_logs.estimation.config import EstimateConfig
from rina_logs.estimation.pipeline import KALMAN_IMPLEMENTATIONS
from rina_logs.robots.model import RobotModel
from rina_logs.run import JSONValue, read_run, run_filename, write_run
from rina_logs.storage import Location, local_input, location, staged_output, stem


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``estimate`` subcommand."""
    p = sub.add_parser(
        "estimate",
        help=command_help("estimate"),
        description="Read canonical Runs and write DIR/<name>.parquet with the estimated base pose and velocity "
        "(Kalman filter + RTS smoother on IMU and leg kinematics; est_linvel_causal is the filter alone), contact "
        "flags, joint accelerations, and the inverse-dynamics columns a_act, fhat_<leg>, res (y = a_act - a_ex) "
        "and rfree / rfree_base (r, the contact-force-free residual). Every parameter is recorded in the Run's "
        "stages 'estimate' and 'dynamics'. A Run without tau_cmd gets the state estimate and a_act only (a note "
        "says so). Inputs are never modified. Exit code 0: all done; 1: some failed; 2: all failed or bad usage.",
    )
    add_run_selection_args(p, runs_help="canonical Run files (.parquet) or folders of them; none with --catalog: "
                           "every catalogued Run --where selects")  # fmt: skip
    p.add_argument("--out", required=True, metavar="DIR",
                   help="output folder: a path or an fsspec URL (file://, s3://... with s3fs installed); "
                   "for one input, a .parquet file name writes that file")  # fmt: skip
    p.add_argument("--robot", type=Path, metavar="PATH",
                   help="robot model (MJCF .xml or .urdf, same joint names); default: the model the Run names, "
                        "else the bundled Go1")  # fmt: skip
    p.add_argument("--causal-only", action="store_true",
                   help="use the causal Kalman filter as the estimate (no RTS smoother)")  # fmt: skip
    p.add_argument("--kalman", choices=sorted(KALMAN_IMPLEMENTATIONS), default="banded",
                   help="implementation of the same filter and smoother: 'banded' (default, fastest), 'scan' "
                        "(parallel prefix scan) or 'filterpy' (the reference, per-step Python)")  # fmt: skip
    p.add_argument(
        "--config",
        type=Path,
        metavar="FILE",
        help="TOML with any EstimateConfig key at top level and KalmanConfig keys under [kalman] "
        "(see rina_logs/estimation/config.py and kalman.py); the options below override it",
    )
    p.add_argument(
        "--sg-window",
        type=float,
        default=None,
        metavar="S",
        help=f"Savitzky-Golay window for joint derivatives, s (default {EstimateConfig.sg_window_s})",
    )
    p.add_argument(
        "--sg-order",
        type=int,
        default=None,
        metavar="N",
        help=f"Savitzky-Golay polynomial order (default {EstimateConfig.sg_order})",
    )
    p.add_argument(
        "--foot-radius",
        type=float,
        default=None,
        metavar="M",
        help=f"radius of the round feet, m (default {EstimateConfig.foot_radius_m}; 0 for point feet)",
    )
    p.add_argument(
        "--no-foot-height",
        action="store_true",
        help="do not assume flat ground at z = 0 for planted feet (rough terrain)",
    )
    p.add_argument(
        "--alignment",
        choices=ALIGNMENTS,
        default="zoh",
        help="pair the command at t_k with the motion over [t_k, t_k+1) ('zoh', default) or at t_k",
    )
    p.add_argument(
        "--stance-prior",
        choices=STANCE_PRIORS,
        default="auto",
        help="start the stance-force estimate f̂ from the foot-force sensors (N) ('foot_force'; 'auto', "
        "default: when the Run has them) or use the minimum-norm split ('none')",
    )
    p.add_argument("--force", action="store_true", help="replace existing output files (current ones are skipped)")
    p.set_defaults(func=run)


def config_from_args(args: argparse.Namespace) -> EstimateConfig:
    """Return the validated estimation configuration: ``--config`` (or the defaults) with the options applied."""
    base = EstimateConfig.from_toml(args.config) if args.config is not None else EstimateConfig()
    kalman = dataclasses.replace(base.kalman, use_foot_height=False) if args.no_foot_height else base.kalman
    changes: dict[str, object] = {"kalman": kalman}
    for key, value in (("sg_window_s", args.sg_window), ("sg_order", args.sg_order),
                       ("foot_radius_m", args.foot_radius)):  # fmt: skip
        if value is not None:
            changes[key] = value
    if args.causal_only:
        changes["causal_only"] = True
    return dataclasses.replace(base, **changes)  # type: ignore[arg-type]


_ROBOTS: dict[str, RobotModel] = {}  # per process (each worker keeps its own): a model is loaded once


def estimate_one(path: Location, target: Location, args: argparse.Namespace, config: EstimateConfig) -> list[str]:
    """Return the lines to print for one Run estimated into ``target`` (warnings first); either may be a URL."""
    with local_input(path) as local, staged_output(target) as staged:
        result, notes = estimate_with_notes(
            read_run(local),
            robot=args.robot,
            config=config,
            kalman=args.kalman,
            alignment=args.alignment,
            stance_prior=args.stance_prior,
            cache=_ROBOTS,
        )
        write_run(result, staged, inputs=[local], overwrite=True)
    return [f"warning: {path}: {note}" for note in notes] + [f"{path} -> {target}"]


def run(args: argparse.Namespace) -> int:
    """Run ``rina-logs estimate``; return the exit code (0 all done, 1 some failed, 2 all failed)."""
    config = config_from_args(args)
    runs = select_runs_from_args(args)
    out, targets = run_targets(location(args.out), [run_filename(stem(p)) for p in runs])
    if isinstance(out, Path):
        # existing outputs are the batch layer's to judge (current: skipped; stale: refused without --force)
        check_out_folder(out, force=True, inputs=[p for p in runs if isinstance(p, Path)],
                         targets=[t for t in targets if isinstance(t, Path)])  # fmt: skip
    if not runs:
        return no_match("estimate")
    params: dict[str, JSONValue] = {
        "stage": "estimate", "version": __version__, "config": repr(config), "kalman": args.kalman,
        "alignment": args.alignment, "stance_prior": args.stance_prior, "robot": str(args.robot),
    }  # fmt: skip
    # resume records live beside the outputs, at a URL too (an input's sha256 is streamed where it lies)
    tasks = [execution.Task(str(path), estimate_one, (path, target, args, config), output=target, inputs=(path,),
                            params=params, force=args.force, describe=error_line)
             for path, target in zip(runs, targets, strict=True)]  # fmt: skip
    batch = execution.run_tasks(tasks, jobs=args.jobs, scheduler=args.scheduler, desc="estimate",
                                on_outcome=execution.echo)  # fmt: skip
    execution.report(batch, verb="estimate")
    return batch.exit_code()
