"""Training time on a quiet machine vs with competing CPU-bound processes, per torch thread count; prints JSON.

The same training (RINA and the MLP, ``--steps`` steps on a small synthetic dataset) runs with each thread
setting, first quiet, then while ``--load`` busy-looping processes (spawned here, each bounded by a deadline and
killed at the end) compete for the cores; the rounds are interleaved so that slow drift of the machine's own load
hits both sides alike. Reported per setting: median seconds quiet and loaded, and loaded / quiet (goal <= 2 for
the default). ``torch_default`` is torch's own count (one per core); ``auto`` is what ``rina-logs train``
uses without ``--threads`` (rina_logs.models.threads).

    .venv/bin/python benchmarks/train_under_load.py [--steps 300] [--rounds 3] [--load 2] [--threads 1 2]
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import torch

from rina_logs.datasets import DatasetOptions, build_dataset
from rina_logs.models.threads import resolve_threads, usable_cpus
from rina_logs.models.train import TrainConfig, train

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the repository root, for tests.fixtures
from tests.fixtures.model_synthetic import SyntheticOptions, synthetic_residual_run

BUSY = "import sys, time\nend = time.monotonic() + float(sys.argv[1])\nwhile time.monotonic() < end:\n    pass\n"


def _spawn_load(n: int, seconds: float) -> list[subprocess.Popen[bytes]]:
    """Return ``n`` busy-looping Python processes that stop on their own after ``seconds``."""
    return [subprocess.Popen([sys.executable, "-c", BUSY, str(seconds)]) for _ in range(n)]


def _stop(procs: list[subprocess.Popen[bytes]]) -> None:
    for p in procs:
        p.kill()
    for p in procs:
        p.wait()


def main() -> int:
    """Run the benchmark and print its JSON figures."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=300, help="training steps per model (300)")
    p.add_argument("--rounds", type=int, default=3, help="interleaved quiet/loaded rounds (3)")
    p.add_argument("--load", type=int, default=2, help="competing CPU-bound processes (2)")
    p.add_argument("--seconds", type=float, default=10.0, help="seconds of synthetic data per condition (10)")
    p.add_argument("--threads", type=int, nargs="*", default=None,
                   help="explicit thread counts to try besides torch's default and auto (default: none)")  # fmt: skip
    args = p.parse_args()
    torch_default = torch.get_num_threads()
    settings: dict[str, int] = {"torch_default": torch_default, "auto": resolve_threads(None) or torch_default}
    for n in args.threads or []:
        settings[f"threads_{n}"] = n
    with tempfile.TemporaryDirectory(prefix="rina-train-load-") as tmp:
        runs = [synthetic_residual_run(label, SyntheticOptions(duration_s=args.seconds, seed=i))
                for i, label in enumerate(("0lb_C", "5lb_C", "10lb_C"))]  # fmt: skip
        ds = build_dataset(runs, Path(tmp) / "ds", DatasetOptions(), overwrite=True)
        times: dict[str, dict[str, list[float]]] = {
            f"{kind}/{name}": {"quiet": [], "loaded": []} for kind in ("rina", "mlp") for name in settings
        }

        def one_pass(mode: str) -> None:
            for name, n in settings.items():
                torch.set_num_threads(n)
                for kind in ("rina", "mlp"):
                    cfg = TrainConfig(kind=kind, steps=args.steps, eval_every=args.steps, batch=2048)
                    seconds = float(train(ds, cfg, progress=False).summary["seconds"])
                    times[f"{kind}/{name}"][mode].append(seconds)
                    print(f"{mode:>6} {kind}/{name} ({n} threads): {seconds:.2f} s", file=sys.stderr, flush=True)

        for kind in ("rina", "mlp"):  # warm-up: first-call costs out of the timings
            train(ds, TrainConfig(kind=kind, steps=10, eval_every=10), progress=False)
        start = time.perf_counter()
        for _ in range(args.rounds):
            one_pass("quiet")
            procs = _spawn_load(args.load, seconds=600.0)
            try:
                time.sleep(0.5)  # let the competitors start spinning
                one_pass("loaded")
            finally:
                _stop(procs)
    figures: dict[str, object] = {
        "steps": args.steps,
        "rounds": args.rounds,
        "competing_processes": args.load,
        "usable_cpus": usable_cpus(),
        "settings_threads": settings,
        "train_samples": len(ds.tables["train"]),
        "wall_s": round(time.perf_counter() - start, 1),
    }
    for key, t in times.items():
        q, ld = statistics.median(t["quiet"]), statistics.median(t["loaded"])
        figures[key] = {"quiet_s": round(q, 3), "loaded_s": round(ld, 3), "loaded_over_quiet": round(ld / q, 2),
                        "quiet_all_s": [round(v, 3) for v in t["quiet"]],
                        "loaded_all_s": [round(v, 3) for v in t["loaded"]]}  # fmt: skip
    for kind in ("rina", "mlp"):
        base = figures[f"{kind}/torch_default"]["quiet_s"]  # type: ignore[index]
        figures[f"{kind}/auto"]["quiet_vs_torch_default_quiet"] = round(  # type: ignore[index]
            figures[f"{kind}/auto"]["quiet_s"] / base,
            2,  # type: ignore[index]
        )
    print(json.dumps(figures, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
