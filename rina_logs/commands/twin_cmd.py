"""``rina-logs twin``: list the twin's scenarios and building blocks, or run one and write a field-format log."""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path
from typing import Any

from rina_logs.commands import command_help, deprecation_notes
from rina_logs.commands.outputs import check_out_file
from rina_logs.errors import ConfigError

# the endings the log writer tells formats by (rina_logs/replay/twin/writers.py)
OUT_SUFFIXES = (".mcap", ".db3", ".bag", ".csv", ".lcm")

EPILOG = """examples:
  rina-logs twin list
  rina-logs twin run --scenario 7.5lb-F --duration 20 --out runs/7.5lb-F.mcap
  rina-logs twin run --scenario mount --terrain gravel --profile outdoor --seed 3 --out runs/gravel.db3
  rina-logs twin run --scenario mount --effect joint_friction:joints=FR_*,coulomb=0.3,viscous=0.05 \\
      --effect command_delay:steps=2 --undeclared --out runs/hidden.bag
effect syntax: KIND:key=value,key=value (joint globs joined by '+'); `rina-logs twin list` shows every kind."""


def register(subparsers: Any) -> None:
    """Add ``twin list`` and ``twin run``."""
    twin = subparsers.add_parser(
        "twin",
        help=command_help("twin"),
        description="MuJoCo Go1 twin with the nominal WBIC controller; writes ros2-standard "
        "logs (.mcap, .db3, .bag, .csv) with ground truth.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = twin.add_subparsers(dest="twin_command", metavar="ACTION", required=True)
    lst = sub.add_parser("list", help="show scenarios, payloads, terrains, profiles, realism presets, effects")
    lst.add_argument("--scenarios", type=Path, help="also list the scenarios of this TOML file")
    lst.set_defaults(func=run_list)
    r = sub.add_parser(
        "run",
        help="simulate one scenario and write the log",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    r.add_argument("--scenario", required=True, help="scenario name (see `twin list`)")
    r.add_argument("--scenarios", type=Path, help="TOML file with more [scenario.NAME] tables")
    r.add_argument("--payload", help="replace the scenario's payload condition (e.g. 10lb, 7.5lb-FL)")
    r.add_argument("--terrain", help="replace the scenario's terrain (concrete, dirt, grass, gravel)")
    r.add_argument("--profile", help="replace the command profile (indoor, outdoor, forward, lateral, yaw, stand)")
    r.add_argument("--realism", help="replace the realism preset (ideal, realistic)")
    r.add_argument(
        "--twin",
        help="replace the twin preset: go1 (default: MPC, armature, estimate error), "
        "go1-calibrated (go1 fitted to Table I) or legacy",
    )
    r.add_argument("--plant", type=Path, help="MJCF of the simulated robot (the controller keeps the nominal Go1)")
    r.add_argument("--compensator", default="none", help="compensator in the loop, NAME or NAME:ARG (default none)")
    r.add_argument(
        "--effect",
        action="append",
        default=[],
        metavar="KIND:K=V,...",
        help="inject an effect (repeatable), e.g. motor_scale:joints=FR_calf,scale=0.8",
    )
    r.add_argument("--undeclared", action="store_true", help="the log's metadata marks the --effect effects undeclared")
    r.add_argument("--undeclared-payload", action="store_true", help="leave the payload out of the log's metadata")
    r.add_argument("--duration", type=float, help="seconds to simulate (default: the profile's length)")
    r.add_argument("--seed", type=int, help="seed for terrain and sensor noise (default: the scenario's)")
    r.add_argument("--rate", type=float, help="rate of the joint/IMU topics in the log, Hz (default 500)")
    r.add_argument(
        "--sensors",
        choices=("full", "real"),
        default="full",
        help="full: every channel, ideal units (default); real: a real robot's set (joint positions, "
        "biased IMU at 250 Hz held on the log clock, foot counts; CSV only; gt_* kept)",
    )
    r.add_argument(
        "--stamp-jitter-ms",
        type=float,
        default=0.0,
        help="with --sensors real: standard deviation of each row's stamp, ms (default 0)",
    )
    r.add_argument(
        "--drop-fraction",
        type=float,
        default=0.0,
        help="with --sensors real: share of rows lost at random, in [0, 0.5) (default 0)",
    )
    r.add_argument("--force", action="store_true", help="replace the output if it exists")
    r.add_argument("--no-progress", action="store_true", help="no progress bar")
    r.add_argument("--out", type=Path, required=True, help="output log: FILE.{mcap,db3,bag,csv,lcm}")
    r.set_defaults(func=run_sim)


def run_list(args: argparse.Namespace) -> int:
    """Print every scenario and building block; return 0."""
    from rina_logs.plugins import compensator_factories
    from rina_logs.replay.twin.compensator import known_compensators
    from rina_logs.replay.twin.effects import EFFECT_KINDS
    from rina_logs.replay.twin.scenarios import PAYLOADS, PROFILES, REALISM, SCENARIOS, load_scenarios
    from rina_logs.replay.twin.terrain import TERRAINS

    scenarios = {**SCENARIOS, **(load_scenarios(args.scenarios) if args.scenarios else {})}
    print("scenarios:")
    for s in scenarios.values():
        print(
            f"  {s.name:<16} payload={s.payload} terrain={s.terrain} profile={s.profile} realism={s.realism}"
            f"{'  ' + s.description if s.description else ''}"
        )
    print("payloads (the 1.50 kg mount is always on):")
    for p in PAYLOADS.values():
        print(f"  {p.label:<10} {p.mass_kg:6.3f} kg at x={p.x:+.4f} m, y={p.y:+.4f} m")
    print("terrains:")
    for t in TERRAINS.values():
        print(f"  {t.name:<10} {t.description}")
    print("profiles:")
    for pr in PROFILES.values():
        print(f"  {pr.name:<10} {pr.duration:5.1f} s  {pr.description}")
    print("realism presets:")
    for r in REALISM.values():
        print(f"  {r.name:<10} {r.description}")
    from rina_logs.replay.twin.presets import DEFAULT_PRESET, TWIN_PRESETS

    print(f"twin presets (--twin, default {DEFAULT_PRESET}):")
    for tp in TWIN_PRESETS.values():
        print(f"  {tp.name:<14} {tp.description}")
    print("effects (--effect KIND:key=value,...):")
    for kind, (desc, params) in EFFECT_KINDS.items():
        keys = ", ".join(f"{k}={spec.default}" for k, spec in params.items())
        print(f"  {kind:<14} {desc}; {keys}")
    print(f"compensators: {', '.join(known_compensators(compensator_factories()))}")
    return 0


def run_sim(args: argparse.Namespace) -> int:
    """Simulate the scenario, write the log, print a one-line summary; return 0."""
    from rina_logs.plugins import compensator_factories
    from rina_logs.replay.twin.compensator import make_compensator
    from rina_logs.replay.twin.effects import parse_effect
    from rina_logs.replay.twin.scenarios import get_scenario, load_scenarios
    from rina_logs.replay.twin.sim import simulate

    out: Path = args.out
    check_out_file(out, force=args.force, suffixes=OUT_SUFFIXES, flag="--out")
    with deprecation_notes():  # an effect under its old name (friction, delay, spring), on the line or in a TOML
        scenario = get_scenario(args.scenario, load_scenarios(args.scenarios) if args.scenarios else None)
        added = tuple(parse_effect(e, declared=not args.undeclared) for e in args.effect or ())
    overridable = ("payload", "terrain", "profile", "realism", "twin")
    changes: dict[str, object] = {k: getattr(args, k) for k in overridable if getattr(args, k) is not None}
    if added:
        changes["effects"] = scenario.effects + added
    if args.undeclared_payload:
        changes["declare_payload"] = False
    if args.seed is not None:
        changes["seed"] = args.seed
    if changes:
        scenario = scenario.with_overrides(**changes)
    # gathering the factories imports the models and the diagnosis (seconds of start-up): only when one is named
    wanted = args.compensator not in (None, "none")
    compensator = make_compensator(args.compensator, compensator_factories() if wanted else None)
    if compensator is not None:
        from rina_logs.replay.compensators import stale_twin_models

        for warning in stale_twin_models([args.compensator], scenario.twin):
            print(f"warning: {warning}", file=sys.stderr)
    if args.duration is not None and not 0 < args.duration <= 3600:
        raise ConfigError(f"--duration {args.duration!r} must be in (0, 3600] s")
    if args.rate is not None and not 0 < args.rate <= 500:
        raise ConfigError(f"--rate {args.rate!r} must be in (0, 500] Hz")
    if args.sensors == "real" and (out.suffix.lower() != ".csv" or args.rate is not None):
        raise ConfigError(
            "--sensors real writes a CSV on the control clock: use --out FILE.csv and no --rate", path=out
        )
    irregular = args.stamp_jitter_ms != 0 or args.drop_fraction != 0
    if irregular and args.sensors != "real":
        raise ConfigError("--stamp-jitter-ms and --drop-fraction need --sensors real", path=out)
    if not (math.isfinite(args.stamp_jitter_ms) and 0 <= args.stamp_jitter_ms <= 100):
        raise ConfigError(f"--stamp-jitter-ms {args.stamp_jitter_ms!r} must be in [0, 100] ms", path=out)
    if not (math.isfinite(args.drop_fraction) and 0 <= args.drop_fraction < 0.5):
        raise ConfigError(f"--drop-fraction {args.drop_fraction!r} must be in [0, 0.5)", path=out)
    start = time.perf_counter()
    log = simulate(
        scenario,
        duration=args.duration,
        plant=args.plant,
        compensator=compensator,
        progress=not args.no_progress and sys.stderr.isatty(),
    )
    wall = time.perf_counter() - start
    if args.sensors == "real":
        from rina_logs.replay.twin.sensors import RealSensors, write_real_sensors

        sensors = RealSensors(stamp_jitter_s=args.stamp_jitter_ms / 1e3, drop_fraction=args.drop_fraction)
        write_real_sensors(log, out, sensors, overwrite=args.force)
    else:
        log.write(out, overwrite=args.force, rate_hz=args.rate)
    print(f"{log.summary()}; {log.duration / wall:.1f}x real time; wrote {out}")
    return 0
