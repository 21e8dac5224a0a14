"""``rina-logs replay``: Algorithm 2 (and the MLP, and no compensation) open loop over residual Runs."""

from __future__ import annotations

import argparse
from collections.abc import Mapping
from pathlib import Path
from typing import Any, cast

from rina_logs.commands import command_help, command_line, error_line
from rina_logs.commands.outputs import check_out_folder
from rina_logs.errors import RinaLogsError
from rina_logs.models.adaptation import CLOSED_LOOP_ADAPTATION, LAWS, AdaptationConfig
from rina_logs.run import JSONValue, read_run, run_filename, write_run

_ADAPTATION_FIELDS = ("K", "beta", "gamma", "ridge", "window", "kalman_q", "kalman_r", "kalman_p0", "kalman_forget")


def add_adaptation_args(p: argparse.ArgumentParser, open_loop_defaults: bool = True) -> None:
    """Add the options of the adaptation law (shared by replay and compare).

    With ``open_loop_defaults`` (replay) the options default to AdaptationConfig()'s; without (compare) they default
    to None and :func:`adaptation_from_args` fills in the defaults of the mode that runs: the closed loop's
    (``CLOSED_LOOP_ADAPTATION``) or, for ``compare --open-loop``, the open loop's.
    """
    d, c = AdaptationConfig(), CLOSED_LOOP_ADAPTATION

    def default(name: str) -> str:
        open_value, closed = getattr(d, name), getattr(c, name)
        if open_loop_defaults or open_value == closed:
            return f"default {open_value:g}"
        return f"default {closed:g} in the twin's closed loop, {open_value:g} with --open-loop"

    def value(name: str) -> object:
        return getattr(d, name) if open_loop_defaults else None

    g = p.add_argument_group("adaptation (Algorithm 2)")
    g.add_argument("--K", type=int, default=value("K"), help=f"samples per M update; M is re-solved every K steps "
                   f"({default('K')}: 100 Hz at 500 Hz)")  # fmt: skip
    g.add_argument("--beta", type=float, default=value("beta"), help=f"blend weight of a new M* in (0, 1] "
                   f"({default('beta')})")  # fmt: skip
    g.add_argument("--gamma", type=float, default=value("gamma"), help=f"Frobenius bound on M* ({default('gamma')})")
    g.add_argument("--ridge", type=float, default=value("ridge"), help=f"ridge rho of the M* solve "
                   f"({default('ridge')}); 0 with W < 16 gives minimum-norm LS")  # fmt: skip
    g.add_argument("--window", type=int, default=None, help="rows W >= K in each M* solve (default K, as in the paper)")
    g.add_argument("--kalman-q", type=float, default=value("kalman_q"),
                   help=f"Kalman law process noise ({default('kalman_q')})")  # fmt: skip
    g.add_argument("--kalman-r", type=float, default=value("kalman_r"),
                   help=f"Kalman law measurement noise ({default('kalman_r')})")  # fmt: skip
    g.add_argument("--kalman-p0", type=float, default=value("kalman_p0"),
                   help=f"Kalman law initial covariance ({default('kalman_p0')})")  # fmt: skip
    g.add_argument("--kalman-forget", type=float, default=value("kalman_forget"),
                   help=f"Kalman law decay of M per step in [0, 1) ({default('kalman_forget')})")  # fmt: skip


def adaptation_from_args(
    args: argparse.Namespace, law: str = "ls", defaults: AdaptationConfig | None = None
) -> AdaptationConfig:
    """Return the validated AdaptationConfig the options describe; options left None take ``defaults``'s values."""
    base = defaults or AdaptationConfig()
    given = {name: getattr(args, name) for name in _ADAPTATION_FIELDS}
    values = {name: getattr(base, name) if v is None and name != "window" else v for name, v in given.items()}
    return AdaptationConfig(law=law, **values)


def register(sub: Any) -> None:
    """Add the ``replay`` subcommand."""
    p = sub.add_parser(
        "replay",
        help=command_help("replay"),
        description="Replay RINA's on-the-go adaptation (Algorithm 2) causally over whole residual Runs, plus the "
        "MLP baseline and zero compensation. Writes, per Run and method, a new Run with yhat_* and a_rina_* "
        "(= tau_cmd - yhat) and metrics.json / metrics.md: residual prediction RMSE per joint and the share of the "
        "residual the compensation would have removed.",
    )
    p.add_argument(
        "runs", nargs="+", metavar="RUN", type=Path, help="residual Run(s) (Parquet with res_* and tau_cmd_*)"
    )
    p.add_argument(
        "--model",
        nargs="+",
        required=True,
        type=Path,
        metavar="MODEL",
        help="trained model folder(s) from `rina-logs train` (rina and/or mlp)",
    )
    p.add_argument(
        "--law",
        nargs="+",
        choices=LAWS,
        default=["ls", "kalman"],
        help="adaptation law(s) for RINA models: ls = Algorithm 2 as written, kalman = Neural-Fly KF form "
        "(default both, as `compare`)",
    )
    p.add_argument(
        "--init-m",
        choices=("none", "train"),
        default="none",
        help="M before the first update: none (no compensation, as Algorithm 2) or the training fit",
    )
    add_adaptation_args(p)
    p.add_argument("--out", required=True, type=Path, help="output folder")
    p.add_argument("--force", action="store_true", help="replace existing outputs")
    p.set_defaults(func=run)


def _number(value: JSONValue) -> float:
    """Return a metric as a float (metrics are JSON values; these ones are numbers)."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise TypeError(f"metric {value!r} is not a number")
    return float(value)


def run(args: argparse.Namespace) -> int:
    """Replay every model over every Run; return 0, or 1 when some Runs failed."""
    import sys

    from rina_logs.models import load_model
    from rina_logs.replay.open_loop import compensated_run, methods_for, replay_run
    from rina_logs.replay.report import open_loop_markdown, write_json, write_text

    config = adaptation_from_args(args)
    for law in args.law:
        adaptation_from_args(args, law)  # validate every law's parameters before any work
    out: Path = args.out
    metrics_path, md_path = out / "metrics.json", out / "metrics.md"
    check_out_folder(out, force=args.force, inputs=[*args.runs, *args.model], targets=[metrics_path, md_path])
    models = [(Path(m).name, load_model(m)) for m in args.model]
    methods = methods_for(models, config, args.law, init_from_training=args.init_m == "train")
    per_run: dict[str, dict[str, JSONValue]] = {}
    params: dict[str, JSONValue] = {}
    failed = 0
    joints: list[str] = []
    for path in args.runs:
        try:
            r = read_run(path)
            results = replay_run(r, methods)
            joints = r.joints
            entry: dict[str, JSONValue] = {}
            for res in results:
                entry[res.method.name] = {**res.metrics, "seconds": res.seconds, "steps": len(r)}
                params[res.method.name] = res.params
                if res.method.kind != "zero":
                    slug = res.method.name.replace(":", "_")
                    target = out / run_filename(f"{path.stem}.{slug}")
                    write_run(compensated_run(r, res), target, inputs=args.runs, overwrite=args.force)
            per_run[path.name] = entry
            best = min(results, key=lambda x: _number(x.metrics["rmse"]))
            print(
                f"{path.name}: {len(r)} steps; best {best.method.name} "
                f"RMSE {_number(best.metrics['rmse']):.3f} N*m, removes "
                f"{100 * _number(best.metrics['share_removed']):.1f}% of the residual"
            )
        except RinaLogsError as err:
            failed += 1
            print(f"error: {error_line(err)}", file=sys.stderr)
            if len(args.runs) == 1:
                raise
    if not per_run:
        return 2
    cmd = command_line("replay", args, ["runs"], skip=["force"])
    write_json(metrics_path, {"command": cmd, "runs": cast("JSONValue", per_run), "parameters": params}, overwrite=True)
    table = cast("Mapping[str, Mapping[str, Mapping[str, JSONValue]]]", per_run)
    write_text(md_path, open_loop_markdown(table, joints, cmd, params), overwrite=True)
    print(f"wrote {md_path}")
    return 1 if failed else 0
