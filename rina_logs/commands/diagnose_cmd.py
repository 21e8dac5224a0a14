"""``rina-logs diagnose``: trace the residual to named physical effects, add them to the model, report before/after."""

from __future__ import annotations

import argparse
import dataclasses
import shlex
import tempfile
from pathlib import Path
from typing import Any, cast

from rina_logs import execution
from rina_logs._api import load_for_diagnosis
from rina_logs._version import __version__
from rina_logs.commands import command_help, deprecation_notes, error_line
from rina_logs.commands.outputs import check_out_folder, removed_if_empty
from rina_logs.commands.selection import add_run_selection_args, no_match, select_runs_from_args
from rina_logs.diagnose.design import SplitConfig
from rina_logs.diagnose.effects import EFFECTS
from rina_logs.diagnose.fit import SelectionConfig
from rina_logs.diagnose.output import check_output_folder, diagnose_into_folder, read_summary, run_names, write_summary
from rina_logs.diagnose.pipeline import DiagnoseConfig
from rina_logs.errors import ConfigError, RinaLogsError
from rina_logs.robots.model import RobotModel, load_robot, robot_for
from rina_logs.run import JSONValue
from rina_logs.storage import Location, exists, join, local_input, location, named_as, send


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``diagnose`` subcommand."""
    p = sub.add_parser(
        "diagnose",
        help=command_help("diagnose"),
        description="For each RUN (a Run .parquet, ideally after `rina-logs estimate`; a raw log is imported with "
        "the ros2-standard preset): forms the contact-free residual r of the nominal model, fits every candidate "
        "effect of the registry (--list-effects) on training time blocks, keeps what explains the residual "
        "with plausible parameters, and judges it on held-out blocks. Writes DIR/report.md, DIR/results.json and, "
        "per Run, DIR/<run>/augmented.xml, params.json (usable as `--compensator physics:params.json`) and plots.",
    )
    add_run_selection_args(p, runs_help="Runs (.parquet) or raw logs; none with --catalog: every catalogued Run "
                           "--where selects")  # fmt: skip
    p.add_argument("--out", metavar="DIR", help="output folder: a path or an fsspec URL (each Run's folder is made "
                   "locally and sent whole, then report.md and results.json)")  # fmt: skip
    p.add_argument("--robot", type=Path, metavar="PATH", help="nominal robot model (MJCF/URDF), default bundled Go1")
    p.add_argument("--effects", metavar="A,B", help="comma-separated effects to test (default: all)")
    p.add_argument("--list-effects", action="store_true", help="list the effect registry and exit")
    p.add_argument("--blocks", type=int, default=SplitConfig.n_blocks, help="time blocks (default %(default)s)")
    p.add_argument(
        "--test-every", type=int, default=SplitConfig.test_every, help="hold out every N-th block (default %(default)s)"
    )
    p.add_argument(
        "--min-gain",
        type=float,
        default=SelectionConfig.min_gain,
        help="share of the residual an effect must explain (default %(default)s)",
    )
    p.add_argument(
        "--min-torque",
        type=float,
        default=SelectionConfig.min_torque_rms,
        help="smallest joint-torque RMS (N*m) an effect may have (default %(default)s)",
    )
    p.add_argument(
        "--bootstrap",
        type=int,
        default=SelectionConfig.n_bootstrap,
        help="bootstrap resamples for uncertainties (default %(default)s)",
    )
    p.add_argument("--seed", type=int, default=0, help="bootstrap seed (default %(default)s)")
    p.add_argument(
        "--no-zoh",
        action="store_true",
        help="the command acts at its own time stamp (default: zero-order hold over the next period)",
    )
    p.add_argument(
        "--command-period",
        type=float,
        metavar="S",
        help="seconds the controller holds each torque command (e.g. 0.002 for 500 Hz); default: fitted "
        "on the training blocks between 0 and the log's sample period",
    )
    p.add_argument("--force", action="store_true",
                   help="replace an existing report in DIR (a rerun with the same Runs and options resumes: the "
                   "Runs whose folders are current are not diagnosed again)")  # fmt: skip
    p.set_defaults(func=run)


def _list_effects() -> int:
    for e in EFFECTS.values():
        params = ", ".join(f"{n} [{u}]" for n, u in e.parameters)
        print(f"{e.name:<15} {e.description}\n{'':<15} parameters: {params}; candidates: {len(e.candidates(0.002))}")
    return 0


def _config(args: argparse.Namespace) -> DiagnoseConfig:
    effects = tuple(EFFECTS) if not args.effects else tuple(e.strip() for e in args.effects.split(",") if e.strip())
    selection = SelectionConfig(
        min_gain=args.min_gain, min_torque_rms=args.min_torque, n_bootstrap=args.bootstrap, seed=args.seed
    )
    if args.min_torque < 0:
        raise ConfigError(f"--min-torque {args.min_torque} must be >= 0")
    with deprecation_notes():  # --effects friction,delay: old names of joint_friction, command_delay
        return DiagnoseConfig(
            effects=effects,
            split=SplitConfig(args.blocks, args.test_every),
            selection=selection,
            zero_order_hold=not args.no_zoh,
            command_period_s=args.command_period,
        )


_ROBOTS: dict[str, RobotModel] = {}  # per process (each worker keeps its own): a model is loaded once


def diagnose_one(
    path: Location, name: str, robot: Path | None, config: DiagnoseConfig, folder: Location
) -> dict[str, Any]:
    """Return one Run's diagnosis summary after writing its folder (the task a worker runs; a path in, a path out).

    ``path`` and ``folder`` may be URLs (``rina_logs.storage``): the worker copies the Run in, makes the folder in a
    local temporary one and sends it whole (nothing is sent when the diagnosis fails); the report names the URLs.
    """
    with local_input(path) as local, named_as(local, path):  # a bad input is named as the user gave it
        run_ = load_for_diagnosis(local)
    model = robot_for(run_, robot, _ROBOTS)
    if isinstance(folder, Path):
        return diagnose_into_folder(run_, model, config, folder, name=name, source=str(path))
    with tempfile.TemporaryDirectory(prefix="rina-logs-diagnose-") as tmp:
        staged = Path(tmp) / name
        summary = diagnose_into_folder(run_, model, config, staged, name=name, source=str(path), cli_dir=folder)
        send(staged, folder)
    return summary


def run(args: argparse.Namespace) -> int:
    """Diagnose every RUN into --out through the execution layer; return 0, 1 when some Runs failed, 2 when all did."""
    if args.list_effects:
        return _list_effects()
    if (not args.runs and args.catalog is None) or args.out is None:
        raise ConfigError("give at least one RUN (or --catalog FILE) and --out DIR (or --list-effects)")
    args.runs = select_runs_from_args(args, raw_logs=True)
    if not args.runs:
        return no_match("diagnose")
    out = location(args.out)
    check_out_folder(out, force=True, inputs=args.runs)  # a file, or an input, as --out
    config = _config(args)
    if args.robot is not None:
        load_robot(args.robot)  # a bad --robot fails before any Run is read
    tasks = diagnose_tasks(args, config, out)
    if not args.force and any(_stale(t) for t in tasks):
        check_output_folder(out, args.force)  # an old report from other inputs or options needs --force
    with removed_if_empty(out):
        batch = execution.run_tasks(tasks, jobs=args.jobs, scheduler=args.scheduler, desc="diagnose",
                                    on_outcome=_echo)  # fmt: skip
        execution.report(batch, verb="diagnose")
        summaries = [read_summary(t.output) if o.skipped and t.output is not None else o.value
                     for t, o in zip(tasks, batch.outcomes, strict=True) if o.error is None]  # fmt: skip
        if not summaries:
            return batch.exit_code()
        failures = [str(o.error) for o in batch.failed]
        write_summary(out, summaries, failures, config, reproducing_command(args), overwrite=True)
    print(f"report: {join(out, 'report.md')}")
    return batch.exit_code()


def diagnose_tasks(
    args: argparse.Namespace, config: DiagnoseConfig, out: Location | None = None
) -> list[execution.Task]:
    """Return one task per Run into ``out`` (default ``--out``; a path or URL): paths and options, never the data."""
    out = location(args.out) if out is None else out
    config_json = cast("JSONValue", config.to_json())
    params: dict[str, JSONValue] = {"stage": "diagnose", "version": __version__, "config": config_json,
                                    "robot": str(args.robot)}  # fmt: skip
    return [
        execution.Task(str(path), diagnose_one, (path, name, args.robot, config, join(out, name)),
                       output=join(out, name), inputs=(path, *([args.robot] if args.robot else [])),
                       params={**params, "name": name}, force=args.force, describe=error_line)
        for path, name in zip(map(location, args.runs), run_names([str(p) for p in args.runs]), strict=True)
    ]  # fmt: skip


def _echo(outcome: execution.Outcome) -> None:
    """Print a finished Run's summary line, or its error."""
    done = outcome.error is None and not outcome.skipped
    execution.echo(dataclasses.replace(outcome, value=outcome.value["line"]) if done else outcome)


def _stale(task: execution.Task) -> bool:
    """Return whether the task's output exists but was not made from these inputs and options."""
    if task.output is None or not exists(task.output):
        return False
    try:
        return not execution.is_current(task)
    except (RinaLogsError, OSError):  # an unreadable input: its task reports it by name
        return False


def reproducing_command(args: argparse.Namespace) -> str:
    """Return the command line that reproduces this diagnosis (every non-default option, plus --force)."""
    parts = ["rina-logs", "diagnose", *map(str, args.runs), "--out", str(args.out)]
    if args.robot:
        parts += ["--robot", str(args.robot)]
    if args.effects:
        parts += ["--effects", args.effects]
    defaults = {
        "blocks": SplitConfig.n_blocks,
        "test_every": SplitConfig.test_every,
        "min_gain": SelectionConfig.min_gain,
        "min_torque": SelectionConfig.min_torque_rms,
        "bootstrap": SelectionConfig.n_bootstrap,
        "seed": 0,
    }
    for key, default in defaults.items():
        if getattr(args, key) != default:
            parts += [f"--{key.replace('_', '-')}", str(getattr(args, key))]
    if args.no_zoh:
        parts.append("--no-zoh")
    if args.command_period is not None:
        parts += ["--command-period", str(args.command_period)]
    parts.append("--force")
    return " ".join(shlex.quote(p) for p in parts)
