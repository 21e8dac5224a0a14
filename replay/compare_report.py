"""``rina-logs compare`` work: run the trials (or open-loop replays) and write table, radar plots and report."""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from rina_logs import execution
from rina_logs.files import atomic_write_bytes
from rina_logs.models.adaptation import AdaptationConfig
from rina_logs.replay.compare import (
    CONDITION_FIELD,
    DROP_WINDOW_S,
    SKIP_S,
    TABLES,
    MethodSpec,
    TrialResult,
    plan_trials,
    results_json,
    run_drop_trial,
    run_trials,
)
from rina_logs.replay.plots import radar_png
from rina_logs.replay.report import fmt, markdown_table, write_json, write_text
from rina_logs.replay.tables import FELL, table_data, table_markdown
from rina_logs.replay.twin.presets import DEFAULT_PRESET
from rina_logs.run import JSONValue
from rina_logs.storage import Location, join, name_of, write_bytes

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


@dataclass(frozen=True)
class ClosedLoopOptions:
    """What ``closed_loop_compare`` runs and where it writes: the sweep, the payload-drop run, the workers.

    ``conditions``/``terrains`` None: the table's. ``drop_at`` None: no payload-drop run. ``command``: the line
    the report gives to regenerate it (the caller's: a CLI command, a script).
    """

    out: Location  # a path or a URL (rina_logs.storage): trials/ and the report files are written there
    command: str = ""
    table: str = "indoor"
    conditions: tuple[str, ...] | None = None
    terrains: tuple[str, ...] | None = None
    seeds: tuple[int, ...] = (0, 1, 2)
    duration: float | None = None
    realism: str = "ideal"
    laws: tuple[str, ...] = ("ls", "kalman")
    drop_at: float | None = None
    drop_duration: float = 16.0
    drop_profile: str = "outdoor"
    feed: str | None = None  # "torque" / "mpc" for every compensator (replay.twin.compensator); None: each one's own
    twin: str = DEFAULT_PRESET  # the twin preset every trial runs on (replay.twin.presets)
    jobs: int | None = None
    scheduler: str | None = None


@dataclass(frozen=True)
class OpenLoopOptions:
    """What ``open_loop_compare`` replays (the residual Runs, already selected; the model folders) and where."""

    out: Location
    runs: tuple[Location, ...]
    models: tuple[Path, ...]
    laws: tuple[str, ...] = ("ls", "kalman")
    command: str = ""
    jobs: int | None = None
    scheduler: str | None = None


def failure_margins(results: Sequence[TrialResult]) -> list[str]:
    """Return the report section on how near each method came to failing: failed runs (the controller's safety stop
    among them) and the largest tilt of the runs that did not fail."""
    rows = []
    for label in dict.fromkeys(r.label for r in results if not r.error):
        mine = [r for r in results if r.label == label and not r.error]
        failed = [r for r in mine if r.fell]
        stops = sum(str(r.extra.get("fall_reason") or "").startswith("safety stop") for r in failed)
        tilts = [float(t) for r in mine if not r.fell and isinstance(t := r.extra.get("max_tilt"), int | float)]
        rows.append([label, f"{len(failed)}/{len(mine)}", str(stops), f"{max(tilts):.2f}" if tilts else "–"])
    if not rows:
        return []
    return [
        "## How near each method came to failing",
        "",
        "A run fails when the robot falls or the controller's orientation safety check stops it (the twin preset's "
        "`safety_tilt` on the estimated roll or pitch); the tilt is the largest true |roll| or |pitch| after the first "
        f"{SKIP_S:g} s.",
        "",
        markdown_table(["method", "failed runs", "of them safety stops", "largest tilt of the others (rad)"], rows),
        "",
    ]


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
    opts: ClosedLoopOptions, config: AdaptationConfig, specs: list[str], factories: Factories | None = None
) -> int:
    """Return 0, or 1 when some trials failed, after running conditions × methods × terrains × seeds in the twin
    and writing report.md, results.json and radar.png to ``opts.out``.

    ``factories``: the compensators besides replay's learned kinds (``physics``…), passed in by the caller.
    """
    out = opts.out
    conditions, terrains, profile = TABLES[opts.table]
    conditions = tuple(opts.conditions or conditions)
    terrains = tuple(opts.terrains or terrains)
    methods = [MethodSpec(s, dict(factories or {})) for s in specs]
    for m in methods:  # build once now so a bad spec or model fails before any simulation
        for cond in conditions if CONDITION_FIELD in m.spec else conditions[:1]:
            m.build(config, cond)
    from rina_logs.replay.compensators import stale_twin_models

    stale = stale_twin_models(specs, opts.twin)  # against the preset these trials run on
    for warning in stale:
        print(f"warning: {warning}", file=sys.stderr)
    trials = plan_trials(
        conditions,
        terrains,
        methods,
        list(opts.seeds),
        profile=profile,
        realism=opts.realism,
        duration=opts.duration,
        feed=opts.feed,
        twin=opts.twin,
    )
    # each finished trial is kept under trials/: an interrupted compare resumes where it stopped
    results = run_trials(trials, config, jobs=opts.jobs, scheduler=opts.scheduler, store=join(out, "trials"),
                         desc=f"compare {opts.table}")  # fmt: skip
    labels = _labels(methods)
    table = table_data(results, conditions, labels)
    md_table = table_markdown(results, conditions, labels)
    groups: list[str | None] = [None] if len(terrains) == 1 else list(terrains)
    fig = "Fig. 3" if opts.table == "indoor" else "Fig. 5"
    radar = join(out, "radar.png")
    png = radar_png(results, labels, groups, f"{fig} analogue: per-axis RMSE")
    if isinstance(radar, Path):
        atomic_write_bytes(radar, png, overwrite=True)
    else:
        write_bytes(radar, png)
    drops: list[dict[str, Any]] = []
    if opts.drop_at is not None:
        for m in methods:
            if m.kind in ("rina", "rina-kalman"):
                drops.append(
                    run_drop_trial(
                        m,
                        config,
                        t_drop=opts.drop_at,
                        duration=opts.drop_duration,
                        profile=opts.drop_profile,
                        feed=opts.feed,
                        twin=opts.twin,
                    )
                )
    cmd = opts.command
    params: dict[str, Any] = {
        "adaptation": {law: AdaptationConfig(**{**config.__dict__, "law": law}).describe(16) for law in opts.laws},
        "table": opts.table,
        "conditions": list(conditions),
        "terrains": list(terrains),
        "profile": profile,
        "seeds": list(opts.seeds),
        "duration_s": opts.duration,
        "realism": opts.realism,
        "twin": opts.twin,
        "feed": opts.feed or "each method's own (torque for rina-eq5, mpc for the others)",
        "methods": specs,
        "stale_models": stale,
    }
    repeated = seeds_repeat(results)
    write_json(
        join(out, "results.json"),
        {"command": cmd, "parameters": params, "table": table, "trials": results_json(results),
         "payload_drop": cast("JSONValue", drops), "seeds_repeat_exactly": repeated},
        overwrite=True,
    )  # fmt: skip
    errors = [r for r in results if r.error]
    roman = "I" if opts.table == "indoor" else "II"
    lines = [
        f"# Compensator comparison in the twin ({opts.table}, analogue of Table {roman})",
        "",
        f"Regenerate: `{cmd}`",
        "",
        *(
            [f"Twin preset: `{opts.twin}` (not the default `{DEFAULT_PRESET}`).", ""]
            if opts.twin != DEFAULT_PRESET
            else []
        ),
        f"Tracking RMSE between b_ex and the true base velocity after the first {1.0:g} s: linear over (vx, vy) "
        "in m/s, angular on the yaw rate in rad/s; each cell is the mean over seeds"
        + (" and terrains" if len(terrains) > 1 else "")
        + f". {FELL}: at least one run fell (RMSE up to the fall).",
        "% Im. is the improvement over the uncompensated controller (WBIC). OOD = off-centre payloads (F, L, FL).",
        *([ORACLE_NOTE] if any(m.kind == "oracle" for m in methods) else []),
        *(f"**Warning:** {w}" for w in stale),
        *([SEEDS_NOTE.format(seeds=", ".join(map(str, opts.seeds)), realism=opts.realism)] if repeated else []),
        "",
        md_table,
        "",
        f"![radar]({name_of(radar)})",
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
            f"10 lb centred, dropped at t = {opts.drop_at:g} s of a {opts.drop_duration:g} s {opts.drop_profile} run. "
            f"Recovery: time until the residual prediction error (rms over joints, trailing {DROP_WINDOW_S:g} s) "
            "stays within 20 % of its steady state (mean over the last 2 s).",
            "",
            markdown_table(
                ["method", "recovery (s)", "steady error (N·m)", "peak error (N·m)", "error before drop (N·m)"], rows
            ),
            "",
        ]
    lines += failure_margins(results)
    if errors:
        lines += [
            "## Failed runs",
            "",
            *(f"- {r.condition}@{r.terrain} {r.label} seed {r.seed}: {r.error}" for r in errors),
            "",
        ]
    lines += ["## Parameters", "", "```json", json.dumps(params, indent=2), "```", ""]
    write_text(join(out, "report.md"), "\n".join(lines), overwrite=True)
    print(md_table)
    print(f"wrote {join(out, 'report.md')}")
    return 1 if errors else 0


def replay_one(
    path: Location, model_paths: tuple[Path, ...], config: AdaptationConfig, laws: tuple[str, ...]
) -> tuple[str, dict[str, Any]]:
    """Return (row label, {method: metrics}) of the open-loop replay of every method over one residual Run."""
    from rina_logs import storage
    from rina_logs.models import load_model
    from rina_logs.replay.open_loop import methods_for, replay_run
    from rina_logs.run import read_run

    with storage.local_input(path) as local, storage.named_as(local, path):
        r = read_run(local)
    methods = methods_for([(Path(m).name, load_model(m)) for m in model_paths], config, laws)
    label = r.meta.payload.label if r.meta.payload.declared else storage.stem(path)
    return f"{label} ({storage.name_of(path)})", {res.method.name: res.metrics for res in replay_run(r, methods)}


def open_loop_compare(opts: OpenLoopOptions, config: AdaptationConfig) -> int:
    """Return 0, 1 when some Runs failed, 2 when all did, after writing the residual prediction of each method
    over the residual Runs (the table from logs instead of tracking) to ``opts.out``."""
    from rina_logs.models import load_model
    from rina_logs.replay.open_loop import methods_for

    out = opts.out
    models = [(Path(m).name, load_model(m)) for m in opts.models]  # loaded here first: a bad model fails at once
    names = [m.name for m in methods_for(models, config, list(opts.laws))]
    tasks = [execution.Task(str(p), replay_one, (p, opts.models, config, opts.laws)) for p in opts.runs]
    batch = execution.run_tasks(tasks, jobs=opts.jobs, scheduler=opts.scheduler, desc="compare open loop",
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
    cmd = opts.command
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
    write_json(join(out, "results.json"), doc, overwrite=True)
    write_text(join(out, "report.md"), "\n".join(lines), overwrite=True)
    print(md)
    print(f"wrote {join(out, 'report.md')}")
    return 1 if failed else 0
