"""Regenerate sample_logs/: short twin logs in every supported format, plus MANIFEST.json describing them.

    .venv/bin/python scripts/make_sample_logs.py            # rewrite every sample and the manifest
    .venv/bin/python scripts/make_sample_logs.py --check    # re-simulate the first second of each, compare

Each sample is 3-4 s of the closed loop (WBIC controller, MuJoCo plant). The joint/IMU topics are written at
the robot's 500 Hz where the format compresses enough to stay under 2 MB (MCAP: zstd chunks; ROS 1 bag: lz4
chunks); the bare ROS 2 .db3 (sqlite3, no compression without a bag folder's metadata.yaml) and the CSV (text)
are written at 250 Hz (every second control step) to fit. The check re-runs the first second of a sample and
compares it with the committed file read back through the importer: it fails when the controller, the plant
or the writers changed since the logs were made (then run this script again and commit the result).
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rina_logs.files import atomic_write_bytes, sha256_file
from rina_logs.importers.pipeline import import_log
from rina_logs.importers.presets import get_preset
from rina_logs.replay.twin.effects import parse_effect
from rina_logs.replay.twin.scenarios import Scenario, get_scenario
from rina_logs.replay.twin.sim import simulate

ROOT = Path(__file__).resolve().parents[1]
SAMPLE_DIR = ROOT / "sample_logs"
FULL_RATE_HZ = 500.0  # the control rate, as a Go1 logs
HALF_RATE_HZ = 250.0  # every second control step, for the formats without compression
MAX_BYTES = 2_000_000


@dataclass(frozen=True)
class Sample:
    """One sample log: file name, base scenario, overrides and effects given as CLI-style specs."""

    file: str
    scenario: str
    profile: str
    effects: tuple[str, ...] = ()
    undeclared: bool = False
    duration_s: float = 4.0
    rate_hz: float = FULL_RATE_HZ
    fmt: str | None = None  # writer format; None: from the extension
    # the first samples come from the legacy twin (ideal motors, true velocity): regenerating them on go1 would
    # move every figure measured on them, so a go1 sample is its own entry
    twin: str = "legacy"

    def build(self) -> Scenario:
        """Return the scenario this sample runs."""
        effects = tuple(parse_effect(e, declared=not self.undeclared) for e in self.effects)
        return get_scenario(self.scenario).with_overrides(profile=self.profile, effects=effects, twin=self.twin)

    def spec(self) -> dict[str, object]:
        """Return the generator inputs of this sample (recorded in the manifest)."""
        return {
            "scenario": self.scenario,
            "profile": self.profile,
            "effects": list(self.effects),
            "undeclared": self.undeclared,
            "duration_s": self.duration_s,
            "rate_hz": self.rate_hz,
            "format": self.fmt or Path(self.file).suffix[1:],
            "twin": self.twin,
        }


SAMPLES: tuple[Sample, ...] = (
    Sample("mount_forward.mcap", "mount", "forward"),
    Sample("10lb_centred_yaw.mcap", "10lb", "yaw"),
    Sample("7.5lb-F_lateral.bag", "7.5lb-F", "lateral", fmt="bag-lz4"),
    Sample(
        "mount_undeclared_friction.csv",
        "mount",
        "forward",
        ("joint_friction:joints=FR_*,coulomb=0.3,viscous=0.05",),
        undeclared=True,
        rate_hz=HALF_RATE_HZ,
    ),
    # a bare .db3 at 500 Hz is ~1.2 MB/s, so 3 s at 250 Hz; note: `rina-logs diagnose` reports a spurious
    # joint_friction[all joints] on 250 Hz twin logs (none at 500 Hz), so this extra centred log carries it
    Sample("5lb_centred_lateral.db3", "5lb", "lateral", duration_s=3.0, rate_hz=HALF_RATE_HZ),
    # an LCM event log in the MIT Cheetah-software channel layout, from the default (go1) twin with an
    # off-centre payload; LCM has no compression, so 250 Hz keeps it under the budget. It lies in a subfolder:
    # the demo imports sample_logs/ (not its subfolders), whose figures are measured on the legacy twin
    Sample("lcm/go1_7.5lb-FL_forward.lcm", "7.5lb-FL", "forward", rate_hz=HALF_RATE_HZ, twin="go1"),
)


def make(sample: Sample, folder: Path) -> dict[str, object]:
    """Simulate and write one sample; return its manifest entry."""
    log = simulate(sample.build(), duration=sample.duration_s)
    (folder / sample.file).parent.mkdir(parents=True, exist_ok=True)
    path = log.write(folder / sample.file, fmt=sample.fmt, overwrite=True, rate_hz=sample.rate_hz)
    size = path.stat().st_size
    if size > MAX_BYTES:
        raise SystemExit(f"{path}: {size} bytes is over the {MAX_BYTES} byte budget for a sample log")
    rmse = log.tracking_rmse()
    return {
        "file": sample.file,
        **sample.spec(),
        "sha256": sha256_file(path),
        "bytes": size,
        "fell": log.fell,
        "tracking_rmse": {"linear": round(rmse.linear, 4), "angular": round(rmse.angular, 4)},
    }


def compare_prefix(sample: Sample, folder: Path, seconds: float = 1.0) -> dict[str, float]:
    """Return the largest difference per signal between a fresh ``seconds`` of ``sample`` and the committed log."""
    preset = "cheetah-lcm" if sample.file.endswith(".lcm") else "ros2-standard"
    committed = import_log(folder / sample.file, get_preset(preset))
    if sample.twin != "legacy":
        # the go1 twin draws its velocity-estimate noise for the whole run at once (preset_models.EstimatedState),
        # so a shorter run is not a prefix of a longer one: re-simulate the sample's full length
        seconds = sample.duration_s
    fresh = simulate(sample.build(), duration=seconds).streams(sample.rate_hz)
    n = len(fresh.joint_t_ns)
    diffs = {}
    for prefix, values in (
        ("q", fresh.q),
        ("dq", fresh.dq),
        ("tau_cmd", fresh.tau_cmd),
        ("tau_meas", fresh.tau_meas),
        ("gt_pos", fresh.odom_pos),
    ):
        if preset == "cheetah-lcm" and prefix != "gt_pos":  # the Cheetah types hold float32
            values = np.asarray(values, dtype=np.float32).astype(float)
        diffs[prefix] = float(np.max(np.abs(committed.array(prefix)[:n] - values)))
    return diffs


def main(argv: list[str] | None = None) -> int:
    """Write (or with --check, verify) the sample logs; return the exit code."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--check", action="store_true", help="compare a fresh first second with each sample")
    parser.add_argument("--out", type=Path, default=SAMPLE_DIR, help="folder (default sample_logs/)")
    parser.add_argument(
        "--only", nargs="+", metavar="FILE", help="(re)write only these samples; the others keep their manifest entry"
    )
    args = parser.parse_args(argv)
    known = {s.file for s in SAMPLES}
    if args.only and not set(args.only) <= known:
        parser.error(f"--only: unknown sample(s) {sorted(set(args.only) - known)}; known: {sorted(known)}")
    if args.check:
        worst = 0.0
        for s in SAMPLES:
            diffs = compare_prefix(s, args.out)
            worst = max(worst, *diffs.values())
            print(f"{s.file}: " + ", ".join(f"{k} {v:.2e}" for k, v in diffs.items()))
        return 0 if worst < 1e-6 else 1
    args.out.mkdir(parents=True, exist_ok=True)
    old: dict[str, dict[str, object]] = {}
    if args.only and (args.out / "MANIFEST.json").is_file():
        old = {e["file"]: e for e in json.loads((args.out / "MANIFEST.json").read_text())["samples"]}
    entries = []
    for s in SAMPLES:
        if args.only and s.file not in args.only and s.file in old:
            entries.append({**old[s.file], **s.spec()})  # kept as committed (its spec may gain new keys)
            continue
        entries.append(make(s, args.out))
        print(f"wrote {args.out / s.file} ({entries[-1]['bytes']} bytes)", file=sys.stderr)
    manifest = {"generator": "scripts/make_sample_logs.py", "samples": entries}
    atomic_write_bytes(args.out / "MANIFEST.json", (json.dumps(manifest, indent=2) + "\n").encode()).chmod(0o644)
    return 0


if __name__ == "__main__":
    sys.exit(main())
