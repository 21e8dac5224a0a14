"""Closed-loop acceptance of issue 6, end to end in the twin; prints JSON and leaves the compare report.

1. Record training data in the twin with no compensation (0, 5, 10 lb centred, indoor operator mix): the
   features and the residual y exactly as the closed loop sees them (``RecordingCompensator``).
2. Build the dataset and train RINA (Algorithm 1) and the MLP baseline (``rina_logs.models``).
3. Open loop: record two held-out runs (5 lb centred seed 7, 7.5 lb front seed 8, 15 s) and replay every
   method over them (``rina-logs replay``).
4. Physics: for every table condition, a 15 s twin log with the payload undeclared (other seed) goes through
   ``import``, ``estimate`` and ``diagnose``; the identified model drives that condition's ``physics:`` compensator.
5. ``rina-logs compare`` on the indoor table (WBIC, MLP, RINA, RINA-Kalman, Physics, and the Oracle: the controller
   given the true payload: what knowing it exactly does for this controller) with a payload drop.

    .venv/bin/python benchmarks/replay_acceptance.py --work outputs/replay_acceptance [--train-s 60] [--steps N]
        [--duration 63] [--seeds 0 1 2] [--jobs 2] [--realism ideal|realistic] [--conditions 5lb-F ...] [--no-oracle]
        [--no-physics] [--eq5] [--drop-duration S] [--adapt "COMPARE ADAPTATION OPTIONS"]

Training data, held-out runs and the comparison all run on one twin preset: ``--twin`` (default ``go1``).
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

TRAIN_CONDITIONS = ("0lb", "5lb", "10lb")


def record(args: tuple[str, float, int, str, str, str]) -> str:
    """Simulate one training condition without compensation and write its residual Run; return the path."""
    from rina_logs.replay.closed_loop import RecordingCompensator, run_meta_from_twin
    from rina_logs.replay.twin.scenarios import Scenario
    from rina_logs.replay.twin.sim import simulate
    from rina_logs.run import write_run

    cond, duration, seed, folder, realism, twin = args
    rec = RecordingCompensator(twin=twin)
    log = simulate(
        Scenario(f"train-{cond}", payload=cond, seed=seed, realism=realism, twin=twin),
        duration=duration,
        compensator=rec,
        seed=seed,
    )
    run = rec.to_run(run_meta_from_twin(log.metadata))
    keep = run.t >= 1.0  # drop the settle phase
    run.table = run.table[keep].reset_index(drop=True)
    run.table["t"] = run.table["t"] - run.table["t"].iloc[0]
    return str(write_run(run, Path(folder) / f"train_{cond}.parquet", overwrite=True))


def _identified(params: Path) -> list[object]:
    """Return what a diagnosis found: each effect's label and parameters."""
    doc = json.loads(params.read_text())
    effects = doc.get("effects", [])
    return [{"effect": f"{e.get('effect')}[{e.get('target')}]", "params": e.get("params")} for e in effects]


def identify(args: tuple[str, float, int, str, str, str]) -> str:
    """Log ``cond`` in the twin with its payload undeclared, import, estimate and diagnose it; return params.json."""
    from rina_logs.cli import main as cli

    cond, seconds, seed, folder, realism, twin = args
    root = Path(folder)
    log = root / "logs" / f"{cond}.mcap"
    steps = [
        ["twin", "run", "--scenario", cond, "--realism", realism, "--twin", twin, "--undeclared-payload",
         "--duration", str(seconds), "--seed", str(seed), "--no-progress", "--out", str(log), "--force"],
        ["import", str(log), "--out", str(root / "runs"), "--force"],
        ["estimate", str(root / "runs" / f"{cond}.parquet"), "--out", str(root / "est"), "--force"],
        ["diagnose", str(root / "est" / f"{cond}.parquet"), "--out", str(root / "diag" / cond), "--force"],
    ]  # fmt: skip
    for argv in steps:
        if cli(argv) != 0:
            raise RuntimeError(f"identify {cond}: `rina-logs {' '.join(argv)}` failed")
    return str(root / "diag" / cond / cond / "params.json")


def _each(func: Callable[[Any], str], items: list[Any], jobs: int, desc: str) -> list[str]:
    """Return ``func(item)`` for every item, in order, through the execution layer (``jobs`` local dask workers).

    The seeds are in the items, so the values do not depend on the number of workers; a failure stops the script
    with one line per failed item, as an exception in the pool used to.
    """
    from rina_logs.execution import TasksFailed, map_values

    try:
        return map_values(func, [(item,) for item in items], jobs=jobs, desc=desc)
    except TasksFailed as err:
        raise SystemExit(str(err)) from None


def main() -> int:
    """Run the three steps and print the figures as JSON."""
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--work", type=Path, default=Path("outputs/replay_acceptance"))
    p.add_argument("--train-s", type=float, default=60.0, help="simulated seconds per training condition")
    p.add_argument("--steps", type=int, default=None, help="training steps per model (default: train's)")
    p.add_argument(
        "--duration",
        type=float,
        default=63.0,
        help="seconds per comparison run (default 63: the whole indoor profile, the paper's run length)",
    )
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--drop-at", type=float, default=8.0)
    p.add_argument("--skip-train", action="store_true", help="reuse the models already in --work")
    p.add_argument("--realism", default="ideal", help="twin realism preset for training data and comparison")
    p.add_argument("--twin", default="go1", help="twin preset for training data, held-out runs and comparison")
    p.add_argument("--conditions", nargs="+", default=None, help="compare only these payload conditions")
    p.add_argument("--no-oracle", action="store_true", help="leave out the payload-aware controller (Oracle)")
    p.add_argument("--no-physics", action="store_true", help="leave out the diagnosed physics compensator")
    p.add_argument(
        "--eq5",
        action="store_true",
        help="also run RINA with the paper's literal residual (Eq. 5, compensator rina-eq5)",
    )
    p.add_argument("--drop-duration", type=float, default=None, help="length of the payload-drop run (compare's)")
    p.add_argument(
        "--adapt",
        default="",
        help="adaptation options for compare, one string (e.g. '--ridge 1e4 --kalman-forget 0.01'; default: compare's)",
    )
    a = p.parse_args()
    os.environ.setdefault("MPLBACKEND", "Agg")
    work: Path = a.work
    work.mkdir(parents=True, exist_ok=True)
    figures: dict[str, object] = {}
    if not a.skip_train:
        t0 = time.perf_counter()
        jobs = [(c, a.train_s, 100 + i, str(work), a.realism, a.twin) for i, c in enumerate(TRAIN_CONDITIONS)]
        paths = _each(record, jobs, a.jobs, "record")
        figures["record_s"] = time.perf_counter() - t0
        from rina_logs.datasets import DatasetOptions, build_dataset_from_paths
        from rina_logs.models.checkpoint import save_model
        from rina_logs.models.train import TrainConfig, train

        ds = build_dataset_from_paths(paths, work / "dataset", DatasetOptions(features="paper"), overwrite=True)
        for kind in ("rina", "mlp"):
            t1 = time.perf_counter()
            steps = TrainConfig().steps if a.steps is None else a.steps
            res = train(ds, TrainConfig(kind=kind, steps=steps, device="cpu"), progress=False)
            save_model(res, ds, work / f"model_{kind}", overwrite=True)
            figures[f"train_{kind}_s"] = time.perf_counter() - t1
    from rina_logs.cli import main as cli

    val = work / "val"
    val.mkdir(exist_ok=True)
    held_out = [record((c, 15.0, s, str(val), a.realism, a.twin)) for c, s in (("5lb", 7), ("7.5lb-F", 8))]
    cli(["replay", *held_out, "--model", str(work / "model_rina"), str(work / "model_mlp"), "--law", "ls", "kalman",
         "--out", str(work / "open_loop"), "--force"])  # fmt: skip
    figures["open_loop"] = json.loads((work / "open_loop" / "metrics.json").read_text())["runs"]
    argv = ["compare", "--table", "indoor", "--model", str(work / "model_rina"), str(work / "model_mlp"),
            "--seeds", *map(str, a.seeds), "--duration", str(a.duration), "--jobs", str(a.jobs),
            "--drop-at", str(a.drop_at), "--realism", a.realism, "--twin", a.twin, "--out", str(work / "compare"),
            "--force"]  # fmt: skip
    if a.conditions:
        argv += ["--conditions", *a.conditions]
    argv += shlex.split(a.adapt)
    figures["compare_adaptation"] = a.adapt or "compare's defaults"
    if not a.no_oracle:
        argv.append("--oracle")
    if a.drop_duration is not None:
        argv += ["--drop-duration", str(a.drop_duration)]
    methods = [f"rina-eq5:{work / 'model_rina'}"] if a.eq5 else []
    if not a.no_physics:
        from rina_logs.replay.compare import TABLES

        t3 = time.perf_counter()
        ident = work / "physics"
        conds = a.conditions or TABLES["indoor"][0]
        found = _each(
            identify,
            [(c, 15.0, 300 + i, str(ident), a.realism, a.twin) for i, c in enumerate(conds)],
            a.jobs,
            "identify",
        )
        figures["identify_s"] = time.perf_counter() - t3
        figures["identified"] = {c: _identified(Path(f)) for c, f in zip(conds, found, strict=True)}
        methods.append(f"physics:{ident}/diag/{{condition}}/{{condition}}/params.json")
    if methods:
        argv += ["--methods", *methods]
    t2 = time.perf_counter()
    rc = cli(argv)
    figures["compare_s"] = time.perf_counter() - t2
    figures["compare_rc"] = rc
    results = json.loads((work / "compare" / "results.json").read_text())
    figures["averages"] = results["table"]["averages"]
    figures["payload_drop"] = results["payload_drop"]
    print(json.dumps(figures, indent=2))
    return rc


if __name__ == "__main__":
    sys.exit(main())
