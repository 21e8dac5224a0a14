"""``rina-logs compare`` work: run the trials (or open-loop replays) and write table, radar plots and report."""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from rina_logs import execution
from rina_logs.catalog import select_runs
from rina_logs.files import atomic_write_bytes
from rina_logs.models.adaptation import AdaptationConfig
from rina_logs.replay.compare import (
    CONDITION_FIELD,
    DROP_WINDOW_S,
    TABLES,
    MethodSpec,
    TrialResult,
    plan_trials,
    results_json,
    run_drop_trial,
    run_trials,
)
from rina_logs.replay.plots import radar_png
from rina_logs.replay.report import command_line, fmt, markdown_table, write_json, write_text
from rina_logs.replay.tables import FELL, table_data, table_markdown
from rina_logs.run import JSONValue

if TYPE_CHECKING:
    from rina_logs.replay.twin.compensator import Factories

ORACLE_NOTE = (
    "Oracle: no compensator; the same controller with the true payload (mount and plates) in its model: what knowing "
    "the payload exactly does for this controller. A reference, not a strict bound: its force plan changes the gait, "
    "so a compensator can beat it on some axes."
)


SEEDS_NOTE = (
    "**Seeds {seeds} gave identical runs**: with realism {realism!r} on these terrains nothing in the twin is random "
    "(no sensor noise, flat ground), so every cell is one run, repeated. `--realism realistic` or a rough terrain "
    "makes seeds differ."
)


# compare options that only the twin's closed loop reads: an open-loop "Regenerate" line leaves them out
CLOSED_LOOP_ONLY = ("table", "oracle", "methods", "conditions", "terrains", "seeds", "duration", "realism", "jobs",
                    "drop_at", "drop_duration", "drop_profile")  # fmt: skip


def seeds_repeat(results: Sequence[TrialResult]) -> bool:
    """Return True when several seeds were run and every (condition, terrain, method) gave the same numbers."""
    groups: dict[tuple[str, str, str], set[tuple[float, float]]] = {}
    for r in results:
        groups.setdefault((r.condition, r.terrain, r.method), set()).add((r.linear, r.angular))
    several = len({r.seed for r in results}) > 1
    return several and all(len(v) == 1 for v in groups.values())


def _labels(methods: list[MethodSpec]) -> list[str]:
    seen: list[str] = []
    for m in methods:
        if m.label not in seen:
            seen.append(m.label)
    return seen


def closed_loop_compare(
    args: argparse.Namespace, config: AdaptationConfig, specs: list[str], factories: Factories | None = None
) -> int:
    """Run conditions × methods × terrains × seeds in the twin; write report.md, results.json, radar.png.

    ``factories``: the compensators besides replay's learned kinds (``physics``…), passed in by the caller.
    """
    out: Path = args.out
    conditions, terrains, profile = TABLES[args.table]
    conditions = tuple(args.conditions or conditions)
    terrains = tuple(args.terrains or terrains)
    methods = [MethodSpec(s, dict(factories or {})) for s in specs]
    for m in methods:  # build once now so a bad spec or model fails before any simulation
        for cond in conditions if CONDITION_FIELD in m.spec else conditions[:1]:
            m.build(config, cond)
    from rina_logs.replay.compensators import stale_twin_models

    stale = stale_twin_models(specs)
    for warning in stale:
        print(f"warning: {warning}", file=sys.stderr)
    trials = plan_trials(
        conditions, terrains, methods, args.seeds, profile=profile, realism=args.realism, duration=args.duration
    )
    # each finished trial is kept under trials/: an interrupted compare resumes where it stopped
    results = run_trials(trials, config, jobs=args.jobs, scheduler=args.scheduler, store=out / "trials",
                         desc=f"compare {args.table}")  # fmt: skip
    labels = _labels(methods)
    table = table_data(results, conditions, labels)
    md_table = table_markdown(results, conditions, labels)
    groups: list[str | None] = [None] if len(terrains) == 1 else list(terrains)
    fig = "Fig. 3" if args.table == "indoor" else "Fig. 5"
    radar = atomic_write_bytes(
        out / "radar.png", radar_png(results, labels, groups, f"{fig} analogue: per-axis RMSE"), overwrite=True
    )
    drops: list[dict[str, Any]] = []
    if args.drop_at is not None:
        for m in methods:
            if m.kind in ("rina", "rina-kalman"):
                drops.append(
                    run_drop_trial(
                        m, config, t_drop=args.drop_at, duration=args.drop_duration, profile=args.drop_profile
                    )
                )
    cmd = command_line("compare", args, [], skip=["force"])
    params: dict[str, Any] = {
        "adaptation": {law: AdaptationConfig(**{**config.__dict__, "law": law}).describe(16) for law in args.law},
        "table": args.table,
        "conditions": list(conditions),
        "terrains": list(terrains),
        "profile": profile,
        "seeds": list(args.seeds),
        "duration_s": args.duration,
        "realism": args.realism,
        "methods": specs,
        "stale_models": stale,
    }
    repeated = seeds_repeat(results)
    write_json(
        out / "results.json",
        {"command": cmd, "parameters": params, "table": table, "trials": results_json(results),
         "payload_drop": cast("JSONValue", drops), "seeds_repeat_exactly": repeated},
        overwrite=True,
    )  # fmt: skip
    errors = [r for r in results if r.error]
    roman = "I" if args.table == "indoor" else "II"
    lines = [
        f"# Compensator comparison in the twin ({args.table}, analogue of Table {roman})",
        "",
        f"Regenerate: `{cmd}`",
        "",
        f"Tracking RMSE between b_ex and the true base velocity after the first {1.0:g} s: linear over (vx, vy) "
        "in m/s, angular on the yaw rate in rad/s; each cell is the mean over seeds"
        + (" and terrains" if len(terrains) > 1 else "")
        + f". {FELL}: at least one run fell (RMSE up to the fall).",
        "% Im. is the improvement over the uncompensated controller (WBIC). OOD = off-centre payloads (F, L, FL).",
        *([ORACLE_NOTE] if any(m.kind == "oracle" for m in methods) else []),
        *(f"**Warning:** {w}" for w in stale),
        *([SEEDS_NOTE.format(seeds=", ".join(map(str, args.seeds)), realism=args.realism)] if repeated else []),
        "",
        md_table,
        "",
        f"![radar]({radar.name})",
        "",
    ]
    if drops:
        rows = [
            [
                str(d["label"]),
                fmt(d.get("recovery_s")),
                fmt(d.get("steady_rmse")),
                fmt(d.get("peak_rmse")),
                fmt(d.get("rmse_before_drop")),
            ]
            for d in drops
        ]
        lines += [
            "## Payload dropped mid-run",
            "",
            f"10 lb centred, dropped at t = {args.drop_at:g} s of a {args.drop_duration:g} s {args.drop_profile} run. "
            f"Recovery: time until the residual prediction error (rms over joints, trailing {DROP_WINDOW_S:g} s) "
            "stays within 20 % of its steady state (mean over the last 2 s).",
            "",
            markdown_table(
                ["method", "recovery (s)", "steady error (N·m)", "peak error (N·m)", "error before drop (N·m)"], rows
            ),
            "",
        ]
    if errors:
        lines += [
            "## Failed runs",
            "",
            *(f"- {r.condition}@{r.terrain} {r.label} seed {r.seed}: {r.error}" for r in errors),
            "",
        ]
    lines += ["## Parameters", "", "```json", json.dumps(params, indent=2), "```", ""]
    write_text(out / "report.md", "\n".join(lines), overwrite=True)
    print(md_table)
    print(f"wrote {out / 'report.md'}")
    return 1 if errors else 0


def replay_one(
    path: Path, model_paths: tuple[Path, ...], config: AdaptationConfig, laws: tuple[str, ...]
) -> tuple[str, dict[str, Any]]:
    """Return (row label, {method: metrics}) of the open-loop replay of every method over one residual Run."""
    from rina_logs.models import load_model
    from rina_logs.replay.open_loop import methods_for, replay_run
    from rina_logs.run import read_run

    r = read_run(path)
    methods = methods_for([(Path(m).name, load_model(m)) for m in model_paths], config, laws)
    label = r.meta.payload.label if r.meta.payload.declared else path.stem
    return f"{label} ({path.name})", {res.method.name: res.metrics for res in replay_run(r, methods)}


def open_loop_compare(args: argparse.Namespace, config: AdaptationConfig) -> int:
    """Residual prediction over residual Runs per method: the table from logs instead of tracking."""
    from rina_logs.models import load_model
    from rina_logs.replay.open_loop import methods_for

    out: Path = args.out
    models = [(Path(m).name, load_model(m)) for m in args.model]  # loaded here first: a bad model fails at once
    names = [m.name for m in methods_for(models, config, args.law)]
    runs = select_runs(list(args.open_loop), getattr(args, "where", None), getattr(args, "catalog", None))
    tasks = [execution.Task(str(p), replay_one, (p, tuple(args.model), config, tuple(args.law))) for p in runs]
    batch = execution.run_tasks(tasks, jobs=args.jobs, scheduler=args.scheduler, desc="compare open loop",
                                on_outcome=lambda o: execution.echo(o) if o.error else None)  # fmt: skip
    per_run: dict[str, dict[str, Any]] = dict(o.value for o in batch.outcomes if o.error is None)
    failed = len(batch.failed)
    if not per_run:
        return 2
    # "removed" is 1 − RMSE(y − ŷ)/RMSE(y): 0 % by definition for the zero predictor, so it gets no column
    removed = [n for n in names if n != "zero"]
    header = ["Run", *(f"{n} RMSE (N·m)" for n in names), *(f"{n} removed" for n in removed)]
    rows = [
        [
            run,
            *(fmt(m[n]["rmse"]) for n in names),
            *(f"{100 * float(m[n]['share_removed']):.1f}%" for n in removed),
        ]
        for run, m in per_run.items()
    ]
    avg = {n: float(np.mean([float(m[n]["rmse"]) for m in per_run.values()])) for n in names}
    base = avg.get("zero", math.nan)
    rows.append(["Avg.", *(fmt(avg[n]) for n in names), *("" for _ in removed)])
    rows.append(
        [
            "% Im. over zero",
            *(f"{100 * (base - avg[n]) / base:.2f}%" if base > 0 else "–" for n in names),
            *("" for _ in removed),
        ]
    )
    cmd = command_line("compare", args, [], skip=["force", *CLOSED_LOOP_ONLY])
    md = markdown_table(header, rows)
    lines = [
        "# Compensator comparison over logs (open loop, residual prediction)",
        "",
        f"Regenerate: `{cmd}`",
        "",
        "RMSE of y − ŷ over all joints and samples (N·m); removed = 1 − RMSE(y − ŷ)/RMSE(y); causal replay "
        "(M at step t uses only samples before t).",
        "",
        md,
        "",
    ]
    doc: dict[str, JSONValue] = {"command": cmd, "runs": cast("JSONValue", per_run),
                                 "average_rmse": cast("JSONValue", avg)}  # fmt: skip
    write_json(out / "results.json", doc, overwrite=True)
    write_text(out / "report.md", "\n".join(lines), overwrite=True)
    print(md)
    print(f"wrote {out / 'report.md'}")
    return 1 if failed else 0
