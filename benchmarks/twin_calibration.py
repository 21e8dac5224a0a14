"""Calibration of the twin against the real Go1: uncompensated errors per payload next to the paper's Table I (WBIC).

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/twin_calibration.py --duration 63 --jobs 2 --seeds 0 1 2 \\
        --md outputs/calib.md

Runs the uncompensated controller of a twin preset (default ``go1``) on the indoor operator profile (its first
``--duration`` seconds) for each payload condition and seed, and prints JSON: per condition the paper's three-axis
errors (linear over x, y, z in the world frame, angular over roll, pitch, yaw rates; sqrt of the summed per-axis
mean squared errors after the first second) against the truth and against the robot's own estimate, the
commanded-axes figures ((vx, vy) and yaw rate, base frame), per run the per-axis figures, whether and when it
fell, the cost over 0 lb, and the Table I WBIC figures. The targets (issue 16): 0 lb linear 0.07-0.12 m/s,
three-axis angular 0.3-0.5 rad/s, 7.5 lb FL linear cost +30-60 % (judged against the truth and, as the real robot
could only measure itself, against its estimate), 10 lb off-centre (F, L, FL) failing or nearly so. Each run's
angular error is also split by what the profile commands (standing, forward/back, lateral, rotation, blends),
which shows where the trunk rocks. ``--md`` also writes the Markdown tables.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

# Table I (paper, indoor concrete), WBIC column: linear m/s, angular rad/s (three-axis, as its radar plots show)
TABLE_I_WBIC: dict[str, tuple[float, float]] = {
    "0lb": (0.091, 0.398),
    "5lb": (0.108, 0.416),
    "10lb": (0.124, 0.464),
    "5lb-F": (0.125, 0.466),
    "7.5lb-F": (0.131, 0.463),
    "5lb-L": (0.117, 0.427),
    "7.5lb-L": (0.117, 0.424),
    "5lb-FL": (0.118, 0.477),
    "7.5lb-FL": (0.133, 0.480),
}
# the paper left 10 lb off-centre out of Table I because every method failed there (Sec. IV-B): all three places
OFF_CENTRE_10LB = ("10lb-F", "10lb-L", "10lb-FL")
DEFAULT_CONDITIONS = ("0lb", "5lb", "10lb", "7.5lb-F", "7.5lb-L", "7.5lb-FL", *OFF_CENTRE_10LB)
TARGETS = {"lin0": (0.07, 0.12), "ang0": (0.3, 0.5), "cost_fl": (0.30, 0.60)}


def variant_preset(base: str, controller: dict[str, object], estimate: dict[str, float]) -> str:
    """Register (in this process) a variant of preset ``base`` with some settings changed; return its name."""
    import dataclasses

    from rina_logs.replay.twin.presets import TWIN_PRESETS, get_preset

    if not controller and not estimate:
        return base
    p = get_preset(base)
    name = f"{base}-variant"
    TWIN_PRESETS[name] = dataclasses.replace(
        p, name=name, controller={**p.controller, **controller}, estimate=dataclasses.replace(p.estimate, **estimate)
    )
    return name


def variant_terrain(solref: tuple[float, float] | None) -> str:
    """Register (in this process) concrete with contact ``solref`` (time constant s, damping ratio); return its name."""
    import dataclasses

    from rina_logs.replay.twin.terrain import TERRAINS

    if solref is None:
        return "concrete"
    name = f"concrete-{solref[0]:g}-{solref[1]:g}"
    TERRAINS[name] = dataclasses.replace(TERRAINS["concrete"], name=name, solref=solref)
    return name


def margins(log: object) -> dict[str, float]:
    """Return how near a run came to falling: largest |roll| / |pitch| (rad), lowest trunk height (m), and the 99th
    percentile of the commanded joint torque over the joint's limit (largest over the 12 joints), after 1 s."""
    from rina_logs.replay.twin.controller_config import ControllerConfig
    from rina_logs.replay.twin.twinlog import TwinLog

    keep = log.t > 1.0  # type: ignore[attr-defined]
    if not keep.any():
        return dict.fromkeys(("max_tilt_rad", "min_height_m", "torque_p99_of_limit"), float("nan"))
    limit = np.tile(np.asarray(ControllerConfig().tau_max, dtype=float), 4)
    return {
        "max_tilt_rad": TwinLog.max_tilt(log, 1.0),  # type: ignore[arg-type]
        "min_height_m": float(np.min(log.gt_pos[keep, 2])),  # type: ignore[attr-defined]
        "torque_p99_of_limit": float(np.max(np.percentile(np.abs(log.tau_cmd[keep]) / limit, 99, axis=0))),  # type: ignore[attr-defined]
    }


COMMAND_KINDS = ("stand", "forward/back", "lateral", "rotation", "turning walk", "diagonal walk")


def command_kinds(b_ex: np.ndarray, eps: float = 1e-6) -> np.ndarray:
    """Return each step's command kind (one of COMMAND_KINDS) from b_ex (vx, vy, vz, wx, wy, wz); a ramp counts as
    the kind it leads into or out of (any non-zero axis)."""
    vx, vy, wz = (np.abs(b_ex[:, i]) > eps for i in (0, 1, 5))
    kind = np.full(len(b_ex), "stand", dtype=object)
    kind[vx & ~vy & ~wz] = "forward/back"
    kind[vy & ~vx & ~wz] = "lateral"
    kind[wz & ~vx & ~vy] = "rotation"
    kind[vx & wz & ~vy] = "turning walk"
    kind[vy & (vx | wz)] = "diagonal walk"
    return kind


def by_command(log: object, skip_s: float = 1.0) -> dict[str, dict[str, float]]:
    """Return, per command kind of the profile, the seconds it lasts and its three-axis angular error with the
    roll and pitch rates' shares (against the truth, after ``skip_s``): where in the profile the trunk rocks.

    The paper found indoors that lateral moves and rotations caused large roll, pitch and lateral errors (Sec. IV-C).
    """
    b_ex, t = log.b_ex, log.t  # type: ignore[attr-defined]
    err = log.gt_angvel - b_ex[:, 3:6]  # type: ignore[attr-defined]
    kind = command_kinds(b_ex)
    dt = float(t[1] - t[0]) if len(t) > 1 else 0.0
    out: dict[str, dict[str, float]] = {}
    for k in COMMAND_KINDS:
        sel = (t >= skip_s) & (kind == k)
        if sel.any():
            rpy = np.sqrt(np.mean(err[sel] ** 2, axis=0))
            out[k] = {"s": round(float(sel.sum() * dt), 2), "angular": float(np.sqrt(np.sum(rpy**2))),
                      "roll": float(rpy[0]), "pitch": float(rpy[1]), "yaw": float(rpy[2])}  # fmt: skip
    return out


def parse_contact(text: str) -> tuple[float, float]:
    """Return (time constant s, damping ratio) of ``--contact TIMECONST,DAMPRATIO``; ValueError says what is wrong."""
    try:
        tc, zeta = (float(v) for v in text.split(","))
    except ValueError:
        raise ValueError(f"--contact: expected TIMECONST,DAMPRATIO (two numbers), got {text!r}") from None
    if not (tc > 0 and zeta > 0):
        raise ValueError(f"--contact: both numbers must be positive, got {text!r}")
    return tc, zeta


def parse_value(text: str) -> object:
    """Return ``text`` as JSON if it parses (numbers, lists, booleans), else as the string."""
    try:
        value: object = json.loads(text)
    except json.JSONDecodeError:
        return text
    return tuple(value) if isinstance(value, list) else value


RunArgs = tuple[str, int, float, str, dict[str, object], dict[str, float], tuple[float, float] | None]


def run_one(args: RunArgs) -> dict[str, object]:
    """Return the measured errors of one uncompensated run (condition, seed, duration, preset, overrides, contact)."""
    from rina_logs.replay.twin.scenarios import Scenario
    from rina_logs.replay.twin.sim import simulate

    condition, seed, duration, base, ctrl, est_over, solref = args
    preset = variant_preset(base, ctrl, est_over)
    terrain = variant_terrain(solref)
    start = time.perf_counter()
    scenario = Scenario(f"calib-{condition}", payload=condition, terrain=terrain, twin=preset, seed=seed)
    log = simulate(scenario, duration=duration, seed=seed)
    truth, est, cmd = log.paper_rmse(reference="truth"), log.paper_rmse(reference="estimate"), log.tracking_rmse()
    lin_axes, ang_axes = log.paper_axis_rmse(reference="truth")
    return {
        "condition": condition,
        "seed": seed,
        "fell": bool(log.fell),
        "fell_at": log.fell_at,
        "fall_reason": log.fall_reason,
        "sim_s": float(log.duration),
        "linear": truth.linear,
        "angular": truth.angular,
        "linear_est": est.linear,
        "angular_est": est.angular,
        "linear_cmd_axes": cmd.linear,
        "yaw_rate_cmd_axis": cmd.angular,
        "linear_xyz": [round(float(v), 5) for v in lin_axes],  # per axis, against the truth
        "angular_rpy": [round(float(v), 5) for v in ang_axes],
        **margins(log),
        "angular_by_command": by_command(log),
        "wall_s": time.perf_counter() - start,
    }


def _mean_by_command(runs: list[dict[str, dict[str, float]]]) -> dict[str, dict[str, float]]:
    """Return the seed means of :func:`by_command`'s figures, per kind over the runs that reached it."""
    out: dict[str, dict[str, float]] = {}
    for k in COMMAND_KINDS:
        have = [r[k] for r in runs if k in r]
        if have:
            out[k] = {f: float(np.mean([h[f] for h in have])) for f in have[0]}
    return out


def summarise(rows: list[dict[str, object]], conditions: list[str]) -> list[dict[str, object]]:
    """Return one row per condition: seed means of every figure, falls counted, cost over 0 lb, Table I."""
    out: list[dict[str, object]] = []
    keys = ("linear", "angular", "linear_est", "angular_est", "linear_cmd_axes", "yaw_rate_cmd_axis")
    worst = {"max_tilt_rad": max, "min_height_m": min, "torque_p99_of_limit": max}
    for c in conditions:
        mine = [r for r in rows if r["condition"] == c]
        row: dict[str, object] = {
            "condition": c,
            "runs": len(mine),
            "falls": sum(bool(r["fell"]) for r in mine),
            "fell_at": [r["fell_at"] for r in mine if r["fell"]],
        }
        for k in keys:
            row[k] = float(np.mean([float(r[k]) for r in mine]))  # type: ignore[arg-type]
        for k, pick in worst.items():  # the worst seed: how near the condition came to a fall
            row[k] = float(pick(float(r[k]) for r in mine))  # type: ignore[arg-type]
        row["angular_by_command"] = _mean_by_command([r["angular_by_command"] for r in mine])  # type: ignore[misc]
        paper = TABLE_I_WBIC.get(c)
        row["paper_linear"], row["paper_angular"] = paper if paper else (None, None)
        out.append(row)
    base = next((r for r in out if r["condition"] == "0lb"), None)
    for r in out:
        if base is not None:
            r["cost_linear"] = float(r["linear"]) / float(base["linear"]) - 1.0  # type: ignore[arg-type]
            # against the robot's own estimate: what the real robot's Table I could measure (no motion capture)
            r["cost_linear_est"] = float(r["linear_est"]) / float(base["linear_est"]) - 1.0  # type: ignore[arg-type]
            if r["paper_linear"] is not None:
                r["paper_cost_linear"] = float(r["paper_linear"]) / TABLE_I_WBIC["0lb"][0] - 1.0  # type: ignore[arg-type]
    return out


NEARLY = 0.9  # a run "nearly fails" when its largest tilt reaches this fraction of where the run would end


def verdicts(table: list[dict[str, object]], safety_tilt: float | None = None) -> list[str]:
    """Return one line per calibration target: met, or missed and by how much. ``safety_tilt`` is the preset's
    orientation safety stop (rad), where a run fails before it falls."""
    by = {str(r["condition"]): r for r in table}
    lines = []

    def check(name: str, value: float, lo: float, hi: float, unit: str) -> None:
        ok = lo <= value <= hi
        miss = "" if ok else f" (missed by {min(abs(value - lo), abs(value - hi)):.3g}{unit})"
        lines.append(f"{name}: {value:.3f}{unit} vs target {lo}-{hi}{unit}: {'met' if ok else 'MISSED'}{miss}")

    if "0lb" in by:
        check("0 lb linear", float(by["0lb"]["linear"]), *TARGETS["lin0"], " m/s")  # type: ignore[arg-type]
        check("0 lb three-axis angular", float(by["0lb"]["angular"]), *TARGETS["ang0"], " rad/s")  # type: ignore[arg-type]
    if "7.5lb-FL" in by and "cost_linear" in by["7.5lb-FL"]:
        check("7.5 lb FL linear cost", float(by["7.5lb-FL"]["cost_linear"]), *TARGETS["cost_fl"], "")  # type: ignore[arg-type]
        est = float(by["7.5lb-FL"]["cost_linear_est"])  # type: ignore[arg-type]
        check("7.5 lb FL linear cost vs the robot's estimate", est, *TARGETS["cost_fl"], "")
    from rina_logs.replay.twin.sim import FALL_TILT_SUSTAINED

    end = FALL_TILT_SUSTAINED if safety_tilt is None else min(safety_tilt, FALL_TILT_SUSTAINED)
    ends = f"a fall: {FALL_TILT_SUSTAINED} rad held"
    if safety_tilt is not None:
        ends = f"the controller stops at {safety_tilt} rad, {ends}"
    for c in OFF_CENTRE_10LB:
        if c not in by:
            continue
        r = by[c]
        tilt = float(r["max_tilt_rad"])  # type: ignore[arg-type]
        if int(r["falls"]) > 0:  # type: ignore[call-overload]
            verdict = "fails: met"
        elif tilt >= NEARLY * end:
            verdict = f"nearly fails (tilt >= {NEARLY * 100:.0f} % of {end} rad): met"
        else:
            verdict = f"MISSED (tilt {tilt:.2f} rad, {tilt / end * 100:.0f} % of {end} rad)"
        lines.append(
            f"{c}: {r['falls']}/{r['runs']} runs failed, linear {float(r['linear']):.3f} m/s, "  # type: ignore[arg-type]
            f"tilt up to {tilt:.2f} rad ({ends}), "
            f"torque p99 {float(r['torque_p99_of_limit']) * 100:.0f} % of the limit "  # type: ignore[arg-type]
            f"(real robot: all methods failed): {verdict}"
        )
    return lines


def markdown(table: list[dict[str, object]], lines: list[str], meta: dict[str, object]) -> str:
    """Return the calibration table as Markdown."""

    def f(v: object, pct: bool = False) -> str:
        if v is None:
            return "–"
        return f"{float(v) * 100:+.0f} %" if pct else f"{float(v):.3f}"  # type: ignore[arg-type]

    changed = {**meta.get("controller_overrides", {}), **meta.get("estimate_overrides", {})}  # type: ignore[dict-item]
    if meta.get("contact_solref"):
        changed["contact solref"] = meta["contact_solref"]
    with_changes = f" with {changed}" if changed else ""
    out = [
        f"Twin calibration (preset `{meta['preset']}`{with_changes}, indoor profile, first {meta['duration']} s, "
        f"seeds "
        f"{meta['seeds']}); three-axis errors (paper's definition) vs truth / vs the robot's estimate; "
        "Table I = real Go1 under WBIC.",
        "",
        "| payload | lin truth | lin est | ang truth | ang est | cmd-axes lin | falls | lin cost (truth) "
        "| lin cost (est) | Table I lin | Table I ang | Table I cost | max tilt | torque p99 / limit |",
        "|" + "---|" * 14,
    ]
    for r in table:
        cost = {k: None if r["condition"] == "0lb" else r.get(k) for k in ("cost_linear", "cost_linear_est")}
        paper_cost = None if r["condition"] == "0lb" else r.get("paper_cost_linear")  # the base: no cost to show
        out.append(
            f"| {r['condition']} | {f(r['linear'])} | {f(r['linear_est'])} | {f(r['angular'])} | "
            f"{f(r['angular_est'])} | {f(r['linear_cmd_axes'])} | {r['falls']}/{r['runs']} | "
            f"{f(cost['cost_linear'], True)} | {f(cost['cost_linear_est'], True)} | {f(r['paper_linear'])} | "
            f"{f(r['paper_angular'])} | {f(paper_cost, True)} | {f(r['max_tilt_rad'])} rad | "
            f"{float(r['torque_p99_of_limit']) * 100:.0f} % |"  # type: ignore[arg-type]
        )
    kinds = [k for k in COMMAND_KINDS if any(k in r["angular_by_command"] for r in table)]  # type: ignore[operator]
    out += [
        "",
        "Three-axis angular error (truth) by what the profile commands, rad/s (roll / pitch rate in brackets):",
        "",
        "| payload | " + " | ".join(f"{k} ({_seconds(table, k):.0f} s)" for k in kinds) + " |",
        "|" + "---|" * (len(kinds) + 1),
    ]
    for r in table:
        cells = []
        for k in kinds:
            v = r["angular_by_command"].get(k)  # type: ignore[attr-defined]
            cells.append("–" if v is None else f"{v['angular']:.3f} ({v['roll']:.3f} / {v['pitch']:.3f})")
        out.append(f"| {r['condition']} | " + " | ".join(cells) + " |")
    return "\n".join([*out, "", *(f"- {line}" for line in lines), ""])


def _seconds(table: list[dict[str, object]], kind: str) -> float:
    """Return how long the profile commands ``kind`` (the longest over the table's conditions)."""
    return max(float(r["angular_by_command"].get(kind, {}).get("s", 0.0)) for r in table)  # type: ignore[attr-defined]


def main(argv: list[str] | None = None) -> int:
    """Run the calibration and print its JSON."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    ap.add_argument("--preset", default="go1", help="twin preset (go1, legacy)")
    ap.add_argument("--conditions", nargs="+", default=list(DEFAULT_CONDITIONS))
    ap.add_argument("--seeds", nargs="+", type=int, default=[0])
    ap.add_argument("--duration", type=float, default=20.0, help="seconds of the indoor profile per run")
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--md", type=Path, help="also write the Markdown table here")
    ap.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="change a controller setting of the preset (JSON value), e.g. kd_pos=[5,5,25]",
    )
    ap.add_argument(
        "--estimate",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="change the estimate error model, e.g. sigma=0.03",
    )
    ap.add_argument(
        "--contact",
        metavar="TIMECONST,DAMPRATIO",
        help="run on concrete with this MuJoCo contact solref instead of (0.02, 1.0), e.g. 0.02,0.3 (a bouncier foot)",
    )
    args = ap.parse_args(argv)
    solref: tuple[float, float] | None = None
    if args.contact:
        try:
            solref = parse_contact(args.contact)
        except ValueError as err:
            ap.error(str(err))
    ctrl = {k: parse_value(v) for k, _, v in (item.partition("=") for item in args.set)}
    est = {k: float(v) for k, _, v in (item.partition("=") for item in args.estimate)}
    work = [(c, s, args.duration, args.preset, ctrl, est, solref) for c in args.conditions for s in args.seeds]
    start = time.perf_counter()
    from rina_logs.execution import TasksFailed, map_values

    try:  # --jobs 1: in this process, in order; more: a LocalCluster (seeds are in each item, not the worker's)
        rows = map_values(run_one, [(w,) for w in work], jobs=args.jobs, desc="calibration")
    except TasksFailed as err:
        raise SystemExit(str(err)) from None
    table = summarise(rows, args.conditions)
    from rina_logs.replay.twin.presets import get_preset

    lines = verdicts(table, get_preset(args.preset).safety_tilt)
    meta: dict[str, object] = {
        "preset": args.preset,
        "controller_overrides": ctrl,
        "estimate_overrides": est,
        "contact_solref": None if solref is None else list(solref),
        "duration": args.duration,
        "seeds": args.seeds,
        "wall_s": round(time.perf_counter() - start, 1),
    }
    print(json.dumps({**meta, "table": table, "verdicts": lines, "runs": rows}, indent=1))
    if args.md is not None:
        args.md.parent.mkdir(parents=True, exist_ok=True)
        tmp = args.md.with_suffix(args.md.suffix + ".tmp")
        tmp.write_text(markdown(table, lines, meta))
        tmp.replace(args.md)
    return 0


if __name__ == "__main__":
    sys.exit(main())
