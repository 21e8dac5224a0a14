"""Print JSON: issue 7 §5 figures of `rina-logs diagnose` on twin logs with undeclared effects.

For each case of tests.fixtures.diagnose_cases (default: the five §5 cases; --all adds two-effect combinations and
other magnitudes/joints): the effects found, each parameter next to the truth with its relative error, and the
held-out joint RMSE of r before and after (through the written augmented MJCF).
Run: .venv/bin/python benchmarks/diagnose_acceptance.py [--all]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from rina_logs.diagnose.output import write_and_recompute
from rina_logs.diagnose.pipeline import diagnose_run
from rina_logs.robots.model import load_robot

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the repository root, for tests.fixtures
from tests.fixtures.diagnose_cases import ACCEPTANCE, CASES, case_run


def closed_loop(folder: Path, payload: tuple[float, tuple[float, float, float]], params: Path) -> dict[str, object]:
    """Return tracking RMSE and trunk height of 12 s indoor driving, uncompensated vs physics compensator."""
    from rina_logs.plugins import compensator_factories
    from rina_logs.replay.twin.compensator import make_compensator
    from rina_logs.replay.twin.scenarios import get_scenario
    from rina_logs.replay.twin.sim import simulate
    from tests.fixtures.diagnose_cases import payload_plant

    plant = payload_plant(folder, *payload)
    scenario = get_scenario("mount").with_overrides(profile="indoor")
    rows: dict[str, object] = {"closed_loop_payload": payload}
    for label, spec in (("none", None), ("physics", f"physics:{params}")):
        log = simulate(
            scenario, duration=12.0, plant=plant, compensator=make_compensator(spec, compensator_factories())
        )
        rmse = log.tracking_rmse()
        rows[label] = {
            "linear_rmse": round(rmse.linear, 4),
            "angular_rmse": round(rmse.angular, 4),
            "trunk_height_mean": round(float(log.gt_pos[log.t > 1.0, 2].mean()), 4),
            "fell": log.fell,
        }
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--all", action="store_true", help="also the combinations and other magnitudes")
    parser.add_argument(
        "--closed-loop",
        action="store_true",
        help="also run the payload case's plant in the twin without and with the physics compensator",
    )
    args = parser.parse_args()
    robot = load_robot()
    names = list(CASES) if args.all else list(ACCEPTANCE)
    out = []
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        for name in names:
            case = CASES[name]
            run = case_run(case, folder)
            t0 = time.perf_counter()
            rd = diagnose_run(run, robot)
            seconds = time.perf_counter() - t0
            v = rd.robot.v_index
            before_rmse = float(np.sqrt(np.mean(rd.terms.residual[rd.heldout][:, v] ** 2)))
            after_rmse = write_and_recompute(rd, run, folder / name).heldout_rmse(rd)
            found = {
                f.label: {
                    "params": {k: round(x, 5) for k, x in f.params.items()},
                    "stderr": {k: round(x, 5) for k, x in f.stderr.items()},
                    "heldout_share": round(f.heldout_share, 4),
                }
                for f in rd.diagnosis.found
            }
            errors = {
                label: {
                    k: round(abs(found[label]["params"][k] - t) / abs(t), 4) if label in found else None
                    for k, t in truth.items()
                }
                for label, truth in case.truth.items()
            }
            if args.closed_loop and case.payload:
                out.append(closed_loop(folder, case.payload, folder / name / "params.json"))
            out.append({
                "case": name,
                "effects_injected": list(case.effects) + ([f"payload {case.payload}"] if case.payload else []),
                "found": found or "no significant effect", "named_correctly": sorted(found) == sorted(case.truth),
                "relative_errors": errors, "heldout_joint_rmse_before": round(before_rmse, 5),
                "heldout_joint_rmse_after": round(after_rmse, 5), "rmse_cut": round(1 - after_rmse / before_rmse, 4),
                "diagnose_seconds": round(seconds, 2),
            })  # fmt: skip
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
