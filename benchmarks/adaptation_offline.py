"""Algorithm 2 replayed offline over recorded closed-loop residual Runs: share of the residual each law removes.

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/adaptation_offline.py outputs/ra_go1/model_rina \
        outputs/ra_go1/val/train_7.5lb-F.parquet outputs/ra_go1/train_10lb.parquet -- ridge=1e3 ridge=1e4 \
        law=kalman law=kalman,kalman_forget=0.002

The Runs are what ``RecordingCompensator`` wrote in an uncompensated loop (``benchmarks/replay_acceptance.py``
leaves them in its work folder), so y is the whole residual p and the replay is what the ``command`` reference
learns in the loop, without the loop's feedback. Each config is ``KEY=VALUE,...`` over ``AdaptationConfig()``;
per Run and config the JSON gives the share of the residual's rms removed after the first second (``removed``), the
same against its 0.1 s moving average (``removed_smooth``: the part a compensator can act on), the largest |ŷ| and
how many M updates the Frobenius bound clipped.
"""

from __future__ import annotations

import json
import os
import sys

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

INT_OPTIONS = ("K", "window")


def config_of(text: str) -> dict[str, object]:
    """Return the AdaptationConfig overrides of ``KEY=VALUE,...``."""
    out: dict[str, object] = {}
    for item in filter(None, text.split(",")):
        key, _, value = item.partition("=")
        out[key] = value if key == "law" else (int(value) if key in INT_OPTIONS else float(value))
    return out


def main(argv: list[str]) -> int:
    """Replay every config over every Run and print the figures."""
    if "--" not in argv or len(argv) < 3:
        raise SystemExit(__doc__)
    split = argv.index("--")
    model_path, runs, configs = argv[0], argv[1:split], argv[split + 1 :] or [""]

    from rina_logs.features import build_features
    from rina_logs.models import load_model
    from rina_logs.models.adaptation import AdaptationConfig
    from rina_logs.models.adaptation_batch import adapt_batch
    from rina_logs.run import columns, read_run

    model = load_model(model_path)
    data = []
    for path in runs:
        run = read_run(path)
        x, y = build_features(run, model.features), run.table[columns("res")].to_numpy()
        ok = np.isfinite(y).all(axis=1)
        data.append((path, model.basis(x[ok]), y[ok], float(run.meta.sample_rate_hz or 500.0)))
    print(json.dumps({"basis_norm_median": float(np.median(np.linalg.norm(data[0][1], axis=1)))}))
    for text in configs:
        cfg = AdaptationConfig(**config_of(text))  # type: ignore[arg-type]
        for path, z, y, rate in data:
            res = adapt_batch(z, y, cfg)
            keep = slice(int(rate), None)
            k = max(1, int(0.1 * rate))
            smooth = np.stack([np.convolve(y[:, j], np.ones(k) / k, mode="same") for j in range(y.shape[1])], 1)
            rms = lambda a: float(np.sqrt(np.mean(a**2)))  # noqa: E731
            row = {
                "config": text or "defaults", "run": path,
                "removed": 1 - rms(y[keep] - res.yhat[keep]) / rms(y[keep]),
                "removed_smooth": 1 - rms(smooth[keep] - res.yhat[keep]) / rms(smooth[keep]),
                "max_abs_yhat": float(np.abs(res.yhat).max()), "clipped": res.n_clipped, "updates": res.n_updates,
            }  # fmt: skip
            print(json.dumps(row), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
