"""Print JSON: diagnose and compare wall time with inputs and outputs at a URL, against a local folder.

    .venv/bin/python benchmarks/url_outputs.py [--repeat 3]

The URL is fsspec's ``dir://SUB::file:///ROOT`` over a temporary folder: not the 'file' protocol, so it takes
the object-store path of ``rina_logs.storage`` (inputs copied in, each Run's folder or trial sent whole, the
report files put one by one) while the bytes stay on this disk, so the ratio is the cost of that path and not
of a network. Work: ``diagnose`` of 2 synthetic weak-motor Runs (1.5 s each, 10 bootstrap resamples) and a
closed-loop ``compare`` of 2 twin trials (5lb-F, WBIC and Oracle, 1.2 s), in-process (``--jobs 1``), local and
URL alternated in each round, every round into fresh folders (a rerun would resume). Figures: the fastest of
``--repeat`` rounds, and URL / local; the machine's load average is printed beside them.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"  # before numpy is imported: the in-process runs of the test suite

import argparse  # noqa: E402
import contextlib  # noqa: E402
import io  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tests.fixtures: the synthetic diagnosis Runs


def _runs(folder: Path) -> list[Path]:
    """Return 2 Runs of a Go1 whose RL thigh motor gives 80 % of its command, written into ``folder``."""
    import numpy as np

    from rina_logs.robots.model import load_robot
    from rina_logs.run import write_run
    from tests.fixtures.diagnose_synthetic import TruePlant, synthetic_run

    robot = load_robot()
    plant = TruePlant(scale=np.where(np.arange(12) == 10, 0.8, 1.0))
    folder.mkdir(parents=True)
    return [write_run(synthetic_run(plant, duration=1.5, seed=i, robot=robot), folder / f"s{i}.parquet")
            for i in range(2)]  # fmt: skip


def _timed(argv: list[str]) -> float:
    """Return the seconds ``rina-logs ARGV`` took (its output swallowed); it must exit 0."""
    from rina_logs.cli import main

    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        t0 = time.perf_counter()
        code = main(argv)
        seconds = time.perf_counter() - t0
    if code != 0:
        raise SystemExit(f"rina-logs {' '.join(argv)}: exit {code}")
    return seconds


def main() -> None:
    """Print the JSON figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    root = Path(tempfile.mkdtemp(prefix="rina-logs-url-bench-"))
    runs = _runs(root / "runs")
    diag = ["--bootstrap", "10", "--effects", "motor_scale", "--jobs", "1"]
    cmp = ["compare", "--conditions", "5lb-F", "--seeds", "0", "--duration", "1.2", "--oracle", "--jobs", "1"]
    times: dict[str, list[float]] = {"diagnose_local_s": [], "diagnose_url_s": [], "compare_local_s": [],
                                     "compare_url_s": []}  # fmt: skip
    load_before = os.getloadavg()[0]
    for r in range(args.repeat):
        for kind in ("local", "url"):

            def at(sub: str, kind: str = kind) -> str:
                return str(root / sub) if kind == "local" else f"dir://{sub}::{root.as_uri()}"

            inputs = [at(f"runs/{p.name}") for p in runs]
            times[f"diagnose_{kind}_s"].append(_timed(["diagnose", *inputs, "--out", at(f"diag_{kind}{r}"), *diag]))
            times[f"compare_{kind}_s"].append(_timed([*cmp, "--out", at(f"cmp_{kind}{r}")]))
    best = {k: round(min(v), 3) for k, v in times.items()}
    out: dict[str, object] = {**best, "repeat": args.repeat}
    for verb in ("diagnose", "compare"):
        out[f"{verb}_url_over_local"] = round(best[f"{verb}_url_s"] / best[f"{verb}_local_s"], 3)
    out["loadavg_before"], out["loadavg_after"] = round(load_before, 2), round(os.getloadavg()[0], 2)
    import shutil

    shutil.rmtree(root, ignore_errors=True)
    print(json.dumps(out))


if __name__ == "__main__":
    main()
