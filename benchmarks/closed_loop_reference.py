"""Closed-loop RINA with the two residual references of ``RinaCompensator``; prints one JSON line per run.

``nominal`` (Algorithm 2 as written, the default) adapts to y = a_act − a_ex, which once ŷ is applied is
p − ŷ; ``command`` adapts to a_act − (a_ex − ŷ) ≈ p. Reports tracking RMSE and rms(p − ŷ) after 2 s.
    .venv/bin/python benchmarks/closed_loop_reference.py MODEL_DIR [--payload 7.5lb-F] [--duration 12] [--law ls]
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from rina_logs.models import load_model
from rina_logs.models.adaptation import AdaptationConfig
from rina_logs.replay.closed_loop import RecordingCompensator, RinaCompensator
from rina_logs.replay.twin.scenarios import Scenario
from rina_logs.replay.twin.sim import simulate


def main() -> None:
    """Run none / nominal / command once each and print their figures."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("model", help="a rina model folder from `rina-logs train rina`")
    parser.add_argument("--payload", default="7.5lb-F")
    parser.add_argument("--duration", type=float, default=12.0)
    parser.add_argument("--law", default="ls", choices=("ls", "kalman"))
    args = parser.parse_args()
    model = load_model(args.model)
    for mode in ("none", "nominal", "command"):
        config = AdaptationConfig(law=args.law)
        inner = None if mode == "none" else RinaCompensator(model, "rina", config, residual=mode)
        rec = RecordingCompensator(inner=inner)
        log = simulate(
            Scenario("reference", payload=args.payload, profile="indoor"),
            duration=args.duration,
            compensator=rec,
            seed=0,
        )
        rmse = log.tracking_rmse(skip_s=1.0)
        t = np.array([row[0] for row in rec.rows[1:]])
        y = np.array([row[1][-12:] for row in rec.rows[1:]])  # a_act − a_ex = p − ŷ (ŷ applied)
        keep = t > 2.0
        print(
            json.dumps(
                {
                    "payload": args.payload,
                    "reference": mode,
                    "law": args.law,
                    "fell": bool(log.fell),
                    "linear_rmse": round(rmse.linear, 4),
                    "angular_rmse": round(rmse.angular, 4),
                    "rms_p_minus_yhat": round(float(np.sqrt(np.nanmean(y[keep] ** 2))), 3),
                }
            ),
            flush=True,
        )


if __name__ == "__main__":
    main()
