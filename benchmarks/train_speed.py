"""Training speed and the paper-protocol acceptance on residual Runs; prints one JSON object.

Train on 0/5/10 lb centred (``--train-min`` minutes in all, split evenly), test on 5 and 7.5 lb at F/L/FL.
Runs come from the synthetic generator (tests.fixtures.model_synthetic), or with ``--twin`` from the MuJoCo twin:
`rina-logs twin run` (realistic sensors, indoor operator mix + forward/lateral/yaw profiles, several seeds),
`rina-logs import` and `rina-logs estimate`, cached under OUT/twin/{train,ood}/.

    .venv/bin/python benchmarks/train_speed.py --out outputs/bench_train [--steps N] [--threads 2] [--twin] [--seed 0]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import torch

from rina_logs.datasets import DatasetOptions, build_dataset
from rina_logs.models.checkpoint import load_model, save_model
from rina_logs.models.evaluate import evaluate, summary_table, to_markdown
from rina_logs.models.train import TrainConfig, train
from rina_logs.run import Run, read_run, write_run

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the repository root, for tests.fixtures
from tests.fixtures.model_synthetic import SyntheticOptions, synthetic_residual_run

TRAIN = ("0lb_C", "5lb_C", "10lb_C")
TEST = ("5lb_F", "5lb_L", "5lb_FL", "7.5lb_F", "7.5lb_L", "7.5lb_FL")
# twin: (scenario, profile, seed) per log; training ~11 min in all, OOD 63 s per condition
TWIN_TRAIN = [
    (p, prof, seed)
    for p in ("0lb", "5lb", "10lb")
    for prof, seed in (("indoor", 1), ("indoor", 2), ("indoor", 3), ("forward", 4), ("lateral", 5), ("yaw", 6))
]
TWIN_OOD = [(p, "indoor", 11) for p in ("5lb-F", "5lb-L", "5lb-FL", "7.5lb-F", "7.5lb-L", "7.5lb-FL")]


def _twin_runs(specs: list[tuple[str, str, int]], root: Path) -> list[Run]:
    """Return residual Runs of twin logs, simulating/importing/estimating those not cached under ``root``."""
    cli = [sys.executable, "-m", "rina_logs"]
    runs = []
    for scenario, profile, seed in specs:
        stem = f"{scenario}_{profile}_s{seed}"
        est = root / "est" / f"{stem}.parquet"
        if not est.exists():
            log = root / "logs" / f"{stem}.mcap"
            subprocess.run(
                [
                    *cli,
                    "twin",
                    "run",
                    "--scenario",
                    scenario,
                    "--profile",
                    profile,
                    "--realism",
                    "realistic",
                    "--seed",
                    str(seed),
                    "--no-progress",
                    "--force",
                    "--out",
                    str(log),
                ],
                check=True,
            )
            subprocess.run([*cli, "import", str(log), "--force", "--out", str(root / "imp")], check=True)
            subprocess.run(
                [*cli, "estimate", str(root / "imp" / f"{stem}.parquet"), "--force", "--out", str(root / "est")],
                check=True,
            )
        runs.append(read_run(est))
    return runs


def _runs(labels: tuple[str, ...], seconds: float, rate: float, seed: int, out: Path) -> list[Run]:
    runs = []
    for i, label in enumerate(labels):
        path = out / "runs" / f"{label}.parquet"
        run = synthetic_residual_run(label, SyntheticOptions(duration_s=seconds, rate_hz=rate, seed=seed + i))
        write_run(run, path, overwrite=True)
        runs.append(read_run(path))
    return runs


def main() -> int:
    """Run the benchmark and print its JSON figures."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=Path("outputs/bench_train"))
    p.add_argument("--twin", action="store_true", help="use MuJoCo twin logs (simulated once, cached in OUT/twin)")
    p.add_argument("--train-min", type=float, default=12.0, help="minutes of training data in all (12)")
    p.add_argument("--test-s", type=float, default=60.0, help="seconds per OOD condition (60)")
    p.add_argument("--rate", type=float, default=200.0, help="synthetic sample rate in Hz (200)")
    p.add_argument("--steps", type=int, default=TrainConfig().steps)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--seed", type=int, default=0, help="training seed of both models (0)")
    p.add_argument("--features", default="paper")
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    args.out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    if args.twin:
        train_runs = _twin_runs(TWIN_TRAIN, args.out / "twin" / "train")
        test_runs = _twin_runs(TWIN_OOD, args.out / "twin" / "ood")
    else:
        train_runs = _runs(TRAIN, args.train_min * 60 / len(TRAIN), args.rate, 0, args.out)
        test_runs = _runs(TEST, args.test_s, args.rate, 100, args.out)
    gen_s = time.perf_counter() - t0
    opts = DatasetOptions(features=args.features)
    ds_train = build_dataset(train_runs, args.out / "ds_train", opts, overwrite=True)
    ds_test = build_dataset(
        test_runs, args.out / "ds_ood", DatasetOptions(features=args.features, val_fraction=0.0), overwrite=True
    )
    figures: dict[str, object] = {
        "data_generation_s": gen_s,
        "train_samples": len(ds_train.tables["train"]),
        "threads": args.threads,
        "source": "twin" if args.twin else "synthetic",
        "train_seconds": sum(float(r.t[-1]) for r in train_runs),
    }
    models = []
    for kind in ("rina", "mlp"):
        result = train(ds_train, TrainConfig(kind=kind, steps=args.steps, seed=args.seed), progress=False)
        save_model(result, ds_train, args.out / f"model_{kind}", overwrite=True)
        models.append(load_model(args.out / f"model_{kind}"))
        keys = ("seconds", "cpu_seconds", "samples_per_s", "steps", "device", "clipped_fraction")
        figures[kind] = {k: result.summary[k] for k in keys if kind == "rina" or k != "clipped_fraction"}
    x = ds_test.arrays("train")[0][:2000]
    for model in models:
        one = model.basis_one if model.kind == "rina" else model.predict_one
        start = time.perf_counter()
        for row in x:
            one(row)
        figures[model.kind]["single_sample_us"] = (time.perf_counter() - start) / len(x) * 1e6  # type: ignore[index]
    for name, ds in (("id", ds_train), ("ood", ds_test)):
        table = summary_table(evaluate(models, ds))
        md = to_markdown(table, title=f"Residual prediction ({name.upper()})", note=f"dataset {ds.path}")
        (args.out / f"evaluation_{name}.md").write_text(md)
        mean = table.xs(f"{name.upper()} mean", level="condition").iloc[0]
        figures[f"{name}_mean_rmse"] = {k: round(float(v), 4) for k, v in mean.items() if k != "n_scored"}
    print(json.dumps(figures, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
