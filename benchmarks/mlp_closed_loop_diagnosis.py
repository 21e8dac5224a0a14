"""Why the MLP falls in the twin's closed loop: time series of WBIC vs MLP (vs RINA) on one payload; prints JSON.

For each method the run is recorded as the loop saw it; the figure shows pitch, the largest |z-score| of the
MLP's input features against its training normalisation (how far out of distribution the state is), |ŷ| and the
compensation error |a_act − a_ex| (what is left after compensating), and the yaw-rate error.

    .venv/bin/python benchmarks/mlp_closed_loop_diagnosis.py --models outputs/replay_acceptance \
        --payload 5lb-F --duration 15 --out outputs/replay_acceptance/mlp_diagnosis.png
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np


def record(payload: str, spec: str, seed: int, duration: float) -> dict[str, object]:
    """Return the time series of one closed-loop run of ``spec`` on ``payload``."""
    from rina_logs.models import build_features, load_model
    from rina_logs.plugins import compensator_factories
    from rina_logs.replay.closed_loop import RecordingCompensator, run_meta_from_twin
    from rina_logs.replay.twin.compensator import make_compensator
    from rina_logs.replay.twin.scenarios import Scenario
    from rina_logs.replay.twin.sim import simulate

    rec = RecordingCompensator(inner=make_compensator(spec, compensator_factories()))
    log = simulate(Scenario("diag", payload=payload, seed=seed), duration=duration, compensator=rec, seed=seed)
    run = rec.to_run(run_meta_from_twin(log.metadata))
    n = len(run)
    mlp = load_model(spec.partition(":")[2]) if spec.startswith("mlp:") else None
    X = build_features(run, "paper")
    w, x, y, z = log.gt_quat[:n].T
    pitch = np.degrees(np.arcsin(np.clip(2 * (w * y - z * x), -1, 1)))
    out: dict[str, object] = {"t": log.t[:n], "pitch_deg": pitch, "yhat": np.linalg.norm(log.yhat[:n], axis=1),
                              "err": np.linalg.norm(run.array("res"), axis=1),
                              "yaw_err": log.gt_angvel[:n, 2] - log.b_ex[:n, 5], "fell_at": log.fell_at,
                              "rmse": log.tracking_rmse()._asdict(), "X": X}  # fmt: skip
    if mlp is not None:
        out["model"] = mlp
    return out


def main() -> int:
    """Simulate WBIC, MLP and RINA on one payload, plot the mechanism, print the figures as JSON."""
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--models", type=Path, default=Path("outputs/replay_acceptance"))
    p.add_argument("--payload", default="5lb-F")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--duration", type=float, default=15.0)
    p.add_argument("--out", type=Path, required=True)
    a = p.parse_args()
    os.environ.setdefault("MPLBACKEND", "Agg")
    import matplotlib.pyplot as plt

    from rina_logs.models import load_model

    mlp = load_model(a.models / "model_mlp")
    specs = {"WBIC": "none", "MLP": f"mlp:{a.models / 'model_mlp'}", "RINA": f"rina:{a.models / 'model_rina'}"}
    runs = {k: record(a.payload, s, a.seed, a.duration) for k, s in specs.items()}
    fig, ax = plt.subplots(5, 1, figsize=(9, 11), sharex=True)
    figures: dict[str, object] = {"payload": a.payload, "seed": a.seed}
    for label, r in runs.items():
        t = np.asarray(r["t"])
        zs = np.abs((np.asarray(r["X"]) - mlp.x_mean) / mlp.x_std)
        g = list(mlp.feature_names).index("gravity_b_x")
        ax[0].plot(t, np.asarray(r["pitch_deg"]), label=label)
        ax[1].plot(t, zs[:, g], label=label)
        ax[2].plot(t, zs.max(axis=1), label=label)
        ax[3].plot(t, np.asarray(r["err"]), label=f"{label} |a_act − a_ex|", lw=0.6)
        if label != "WBIC":
            ax[3].plot(t, np.asarray(r["yhat"]), "--", label=f"{label} |ŷ|", lw=0.6)
        ax[4].plot(t, np.asarray(r["yaw_err"]), label=label, lw=0.6)
        keep = t >= 1.0
        figures[label] = {"fell_at": r["fell_at"], "rmse": r["rmse"],
                          "pitch_deg_mean": float(np.mean(np.asarray(r["pitch_deg"])[keep])),
                          "gravity_b_x_z_max": float(zs[keep, g].max()), "feature_z_max": float(zs[keep].max()),
                          "feature_z_max_name": mlp.feature_names[int(np.argmax(zs[keep].max(axis=0)))],
                          "yhat_rms": float(np.sqrt(np.mean(np.asarray(r["yhat"])[keep] ** 2))),
                          "comp_error_rms": float(np.sqrt(np.mean(np.asarray(r["err"])[keep] ** 2)))}  # fmt: skip
        if r["fell_at"] is not None:
            for axis in ax:
                axis.axvline(float(r["fell_at"]), color="k", ls=":", lw=0.8)
    ax[0].set_ylabel("pitch (deg)")
    ax[1].set_ylabel("|z| gravity_b_x")
    ax[2].set_ylabel("max |z| over features")
    ax[3].set_ylabel("N·m")
    ax[4].set_ylabel("yaw-rate error (rad/s)")
    ax[4].set_xlabel("t (s)")
    for axis in ax:
        axis.legend(fontsize=7, loc="upper left")
    fig.suptitle(f"MLP vs WBIC vs RINA in the twin, payload {a.payload}, seed {a.seed}")
    fig.tight_layout()
    a.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(a.out, dpi=110)
    print(json.dumps(figures, indent=1, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
