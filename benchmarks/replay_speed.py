"""Throughput of the open-loop replay on one core (CPU time, so a shared machine does not skew it); prints JSON.

Adaptation steps/s of the vectorised Algorithm 2 (``adapt_batch``) against the plain step-by-step
reference (``adapt_reference``) in the same process, the Kalman law's loop, and the batch evaluation of
a paper-sized Ψ (45 → 96-128-96 → 15 + constant, numpy as ``TrainedModel.basis`` runs it). Both the
batch and the reference see the same Z, Y; their outputs are compared on the reference's subset.

    .venv/bin/python benchmarks/replay_speed.py [--steps 1000000] [--ref-steps 20000] [--repeat 3]
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"  # one core, before numpy loads BLAS

import argparse  # noqa: E402
import itertools  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from rina_logs.models.adaptation import AdaptationConfig, adapt_kalman, adapt_reference  # noqa: E402
from rina_logs.models.adaptation_batch import adapt_batch  # noqa: E402


def _best(fn, repeat: int) -> float:  # type: ignore[no-untyped-def]
    """Return the least CPU time of ``repeat`` calls after a warm-up (CPU time: fair on a shared machine)."""
    fn()  # warm-up: first touch of the output pages, caches
    best = float("inf")
    for _ in range(repeat):
        t0 = time.process_time()
        fn()
        best = min(best, time.process_time() - t0)
    return best


def _psi(d: int, rng: np.random.Generator) -> list[tuple[np.ndarray, np.ndarray]]:
    sizes = [d, 96, 128, 96, 15]
    return [
        (rng.standard_normal((a, b)) / np.sqrt(a), 0.1 * rng.standard_normal(b)) for a, b in itertools.pairwise(sizes)
    ]


def _basis(x: np.ndarray, layers: list[tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
    h = x
    for i, (w, b) in enumerate(layers):
        h = h @ w + b
        if i < len(layers) - 1:
            np.maximum(h, 0.0, out=h)
    return np.hstack([h, np.ones((len(h), 1))])


def main() -> None:
    """Measure and print."""
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--steps", type=int, default=1_000_000)
    p.add_argument("--ref-steps", type=int, default=20_000)
    p.add_argument("--repeat", type=int, default=3)
    a = p.parse_args()
    rng = np.random.default_rng(0)
    n = a.steps
    t = np.arange(n) * 0.002
    x = np.sin(2 * np.pi * np.outer(t, rng.uniform(0.2, 3.0, 45)) + rng.uniform(0, 6, 45))  # smooth 500 Hz inputs
    layers = _psi(45, rng)
    Y = np.sin(2 * np.pi * np.outer(t, rng.uniform(0.2, 3.0, 12))) * 3 + 0.3 * rng.standard_normal((n, 12))
    t_psi = _best(lambda: _basis(x, layers), a.repeat)
    Z = _basis(x, layers)
    cfg = AdaptationConfig()
    t_batch = _best(lambda: adapt_batch(Z, Y, cfg), a.repeat)
    m = min(a.ref_steps, n)
    t0 = time.process_time()
    ref = adapt_reference(Z[:m], Y[:m], cfg)
    t_ref = time.process_time() - t0
    diff = float(np.abs(adapt_batch(Z[:m], Y[:m], cfg).yhat - ref).max())
    kcfg = AdaptationConfig(law="kalman")
    t0 = time.process_time()
    adapt_kalman(Z[:m], Y[:m], kcfg)
    t_kalman = time.process_time() - t0
    batch_rate = n / t_batch
    ref_rate = m / t_ref
    out = {
        "steps": n,
        "config": cfg.describe(16),
        "adaptation_steps_per_s": batch_rate,
        "reference_steps_per_s": ref_rate,
        "speedup_vs_reference": batch_rate / ref_rate,
        "max_abs_diff_vs_reference": diff,
        "kalman_loop_steps_per_s": m / t_kalman,
        "psi_batch_samples_per_s": n / t_psi,
        "end_to_end_steps_per_s": n / (t_psi + t_batch),
        "goal_adaptation_steps_per_s": 2_000_000,
        "timing": "CPU seconds of this single-threaded process (time.process_time), best of --repeat",
        "machine": {
            "python": platform.python_version(),
            "numpy": np.__version__,
            "cpu_count": os.cpu_count(),
            "loadavg_1min": os.getloadavg()[0],
            "threads": 1,
        },
    }
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
