"""Closed-loop twin trials per compensator variant on payload conditions and seeds; prints one JSON line per trial.

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/compensation_variants.py --condition 7.5lb-FL --duration 20 \
        --models outputs/ra_go1 wbic=none rina=rina:M/model_rina "r1e3=rina:M/model_rina|ridge=1e3" \
        "diff=rina:M/model_rina|probe=diff" "kal0=rina-kalman:M/model_rina|kalman_forget=0"

Each variant is ``NAME=SPEC[|OPTION=VALUE,...]``: SPEC is a compare method (``none``, ``rina:MODEL``,
``rina-kalman:MODEL``, ``rina-eq5:MODEL``, ``mlp:MODEL``; ``M/`` stands for ``--models``), the options change the
closed loop's adaptation law (``CLOSED_LOOP_ADAPTATION``: ridge, beta, gamma, window, kalman_r, kalman_q,
kalman_forget, …), ``probe=imu|diff`` how the go1 twin's residual probe gets the base's linear acceleration and
``feed=torque|mpc[:S[:AXES]]`` how ŷ reaches the robot (compare --feed; mpc: the stance legs' share as a trunk
wrench for the MPC and the whole-body step, here low-passed over S s and kept on AXES, e.g. 001110 = fz, mx, my).
Figures per trial: the paper's three-axis linear / angular RMSE against the truth (``lin3``, ``ang3``) and against
the robot's estimate (``lin3_est``), the commanded-axes linear RMSE (``lin_xy``), the per-axis body-frame errors,
the residual left in the loop (N·m rms) and when the robot fell. With several conditions or seeds a last line
``{"summary": ...}`` gives each variant's mean errors, falls and gain over the first variant. ``--set`` and
``--contact`` run a changed go1 twin (as ``twin_calibration.py``). Issue 16's evidence for the loop's defaults.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import time
from pathlib import Path

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

INT_OPTIONS = ("K", "window")


def parse_variant(text: str, models: str) -> tuple[str, str, str, str | None, dict[str, float | int]]:
    """Return (name, compare spec, probe source, feed, adaptation overrides) of ``NAME=SPEC[|KEY=VALUE,...]``."""
    name, sep, rest = text.partition("=")
    if not sep or not name:
        raise SystemExit(f"error: variant {text!r}: expected NAME=SPEC[|KEY=VALUE,...]")
    spec, _, opts = rest.partition("|")
    probe, feed = "imu", None
    overrides: dict[str, float | int] = {}
    for item in filter(None, opts.split(",")):
        key, eq, value = item.partition("=")
        if not eq:
            raise SystemExit(f"error: variant {name!r}: option {item!r} is not KEY=VALUE")
        if key == "probe":
            probe = value
        elif key == "feed":  # feed=mpc:0.1 -> the wrench low-passed over 0.1 s
            feed = value
        else:
            overrides[key] = int(value) if key in INT_OPTIONS else float(value)
    return name, spec.replace("M/", models.rstrip("/") + "/"), probe, feed, overrides


def summary(rows: list[dict[str, object]]) -> dict[str, dict[str, object]]:
    """Return per variant the mean three-axis errors over its trials (a fall counts with the error it had until
    then), its falls, and its gain over the first variant (1 − its mean / the first's), as compare's averages."""
    names = list(dict.fromkeys(str(r["variant"]) for r in rows))
    out: dict[str, dict[str, object]] = {}
    for name in names:
        mine = [r for r in rows if r["variant"] == name]
        lins: list[float] = [float(r["lin3"]) for r in mine]  # type: ignore[arg-type]
        angs: list[float] = [float(r["ang3"]) for r in mine]  # type: ignore[arg-type]
        lin, ang = sum(lins) / len(lins), sum(angs) / len(angs)
        out[name] = {
            "trials": len(mine),
            "lin3": lin,
            "ang3": ang,
            "falls": sum(r["fell_at"] is not None for r in mine),
        }
    first = out[names[0]]
    for v in out.values():
        v["gain_lin3"] = 1.0 - float(v["lin3"]) / float(first["lin3"])  # type: ignore[arg-type]
        v["gain_ang3"] = 1.0 - float(v["ang3"]) / float(first["ang3"])  # type: ignore[arg-type]
    return out


def main(argv: list[str] | None = None) -> int:
    """Run every variant and print its figures."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    ap.add_argument("--condition", nargs="+", default=["7.5lb-FL"], help="one or more payload conditions")
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--seed", nargs="+", type=int, default=[0], help="one or more seeds")
    ap.add_argument("--terrain", default="concrete", help="concrete, dirt, gravel, grass")
    ap.add_argument("--profile", default="indoor", help="command profile: indoor (Table I), outdoor (Table II)")
    ap.add_argument("--models", default="outputs/ra_go1", help="folder that M/ in a spec stands for")
    ap.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="change a controller setting of the go1 twin (JSON value), as twin_calibration.py --set",
    )
    ap.add_argument(
        "--contact",
        metavar="TIMECONST,DAMPRATIO",
        help="concrete's MuJoCo contact solref instead of (0.02, 1.0), as twin_calibration.py --contact",
    )
    ap.add_argument(
        "variants",
        nargs="+",
        help="NAME=SPEC[|KEY=VALUE,...]; after the options (or after --), since --condition and --seed take several",
    )
    args = ap.parse_args(argv)
    here = str(Path(__file__).resolve().parent)  # run as a script this is sys.path[0] already
    if here not in sys.path:
        sys.path.insert(0, here)
    from twin_calibration import parse_contact, parse_value, variant_terrain

    terrain = args.terrain
    if args.contact:
        if terrain != "concrete":
            ap.error(f"--contact changes concrete only, not --terrain {terrain!r}")
        try:
            terrain = variant_terrain(parse_contact(args.contact))
        except ValueError as err:
            ap.error(str(err))
    controller = {k: parse_value(v) for k, _, v in (item.partition("=") for item in args.set)}

    from rina_logs.models.adaptation import CLOSED_LOOP_ADAPTATION, AdaptationConfig
    from rina_logs.plugins import compensator_factories
    from rina_logs.replay import compensators
    from rina_logs.replay.compare import MethodSpec, Trial, run_trial
    from rina_logs.replay.twin import presets

    go1 = presets.TWIN_PRESETS["go1"]
    factories = compensator_factories()
    variants = [parse_variant(text, args.models) for text in args.variants]  # a bad one fails before any run
    rows: list[dict[str, object]] = []
    for condition in args.condition:
        for seed in args.seed:
            for name, spec, probe, feed, overrides in variants:
                build = compensators.build_compensator
                feed_kind, _, feed_rest = (feed or "").partition(":")
                if feed_rest:  # the wrench's smoothing and axes: replay's learned compensators only

                    def with_feed(*a: object, _build: object = build, _feed: str = feed_rest, **kw: object) -> object:
                        comp = _build(*a, **kw)  # type: ignore[operator]
                        smooth, _, axes = _feed.partition(":")  # mpc:0.3:001110 -> 0.3 s, fz, mx, my only
                        comp.feed_smoothing_s = float(smooth or 0.0)
                        comp.feed_wrench_axes = tuple(float(c) for c in axes) if axes else None
                        return comp

                    compensators.build_compensator = with_feed  # type: ignore[assignment]
                config = AdaptationConfig(**{**CLOSED_LOOP_ADAPTATION.__dict__, **overrides})
                presets.TWIN_PRESETS["go1"] = dataclasses.replace(
                    go1, residual_base_acc=probe, controller={**go1.controller, **controller}
                )
                try:
                    start = time.perf_counter()
                    trial = Trial(condition, terrain, MethodSpec(spec, factories), seed, profile=args.profile,
                                  duration=args.duration, feed=feed_kind or None)  # fmt: skip
                    r = run_trial(trial, config)
                finally:
                    presets.TWIN_PRESETS["go1"] = go1
                    compensators.build_compensator = build
                row = {
                    "variant": name, "spec": spec, "probe": probe, "feed": feed, "adaptation": overrides,
                    "condition": condition, "terrain": args.terrain, "seed": seed,
                    "twin_changes": {"controller": controller, "contact": args.contact},
                    "lin3": r.extra.get("paper_linear"), "ang3": r.extra.get("paper_angular"),
                    "lin3_est": r.extra.get("paper_linear_est"), "lin_xy": r.linear, "lin_axes": r.linear_axes,
                    "ang_axes": r.angular_axes, "residual_rms": r.residual_rmse, "fell_at": r.fell_at,
                    "error": r.error, "wall_s": round(time.perf_counter() - start, 1),
                }  # fmt: skip
                rows.append(row)
                print(json.dumps(row), flush=True)
    if len(args.condition) * len(args.seed) > 1:
        print(json.dumps({"summary": summary(rows)}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
