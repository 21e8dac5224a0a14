"""Print JSON: real-time factor of a whole ``rina-logs twin run`` command (start-up included) on one core, per preset.

    .venv/bin/python benchmarks/twin_command_speed.py [--duration 60] [--presets legacy go1] [--repeat 1]
        [--against GIT_REV] [--bytecode warm|cold|both]

Runs ``rina-logs twin run --scenario mount --twin PRESET --duration D --out RUN.mcap`` as a child process pinned to
one CPU with one BLAS thread, for each preset, and reports its wall time and its CPU time (user + system of the
child, from ``wait4``). On a shared machine the wall clock includes waiting for the core; the CPU time is what the
wall clock would read on an idle one, so ``real_time_factor_cpu`` (simulated s / child CPU s) is the figure to
compare with the goal (>= 3) and ``ratio_cpu_vs_legacy`` the ratio against the ``legacy`` preset run in the same
process. ``--against REV`` also runs each preset's command with the code of git revision REV (exported with
``git archive`` into a temporary folder laid out as the installed package, first on ``PYTHONPATH``), alternating
with the current code's runs so that both see the same load, and reports ``ratio_cpu_vs_against`` (current CPU
time / REV's). ``--cprofile N`` adds, per preset, the N functions with the most own time of an in-process run of
``--cprofile-s`` simulated seconds (Pinocchio's Boost.Python calls are counted in their callers' own time).

Start-up depends on Python's bytecode cache, so the child's is set explicitly (``PYTHONPYCACHEPREFIX``, a folder per
condition and code): ``warm``, the headline, is a user's condition (pip compiles site-packages at install and Python
writes the project's ``__pycache__`` on first use; one short run fills the cache, numba's kernel cache included,
before timing); ``cold`` compiles every module from source at every start (a venv installed without bytecode, run
with ``PYTHONDONTWRITEBYTECODE=1``), reported as ``cold_bytecode`` beside it.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"  # one core means one thread (the child inherits it)

import argparse  # noqa: E402
import cProfile  # noqa: E402
import io  # noqa: E402
import json  # noqa: E402
import pstats  # noqa: E402
import shutil  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tarfile  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402


def export_revision(rev: str, folder: Path) -> Path:
    """Return a folder that imports as the package ``rina_logs`` at git revision ``rev`` (pyproject's package-dir)."""
    repo = Path(__file__).resolve().parents[1]
    archive = subprocess.run(["git", "-C", str(repo), "archive", rev], capture_output=True, check=False)
    if archive.returncode != 0:
        raise SystemExit(f"error: --against {rev}: {archive.stderr.decode(errors='replace').strip()}")
    src, pkg = folder / "src", folder / "pkg"
    with tarfile.open(fileobj=io.BytesIO(archive.stdout)) as tar:
        tar.extractall(src, filter="data")
    shutil.copytree(src / "rina_logs", pkg / "rina_logs")
    for sub in ("replay", "importers"):  # installed as rina_logs.replay / rina_logs.importers
        shutil.copytree(src / sub, pkg / "rina_logs" / sub)
    return pkg


def bytecode_env(condition: str, folder: Path, code: str = "current") -> dict[str, str | None]:
    """Return the child's environment changes for a bytecode ``condition``: ``warm`` or ``cold`` (None = unset).

    Both keep Python's bytecode in a folder of their own (``PYTHONPYCACHEPREFIX``), so that the result does not
    depend on what the install or earlier runs left in ``__pycache__``: ``cold`` reads from an empty folder and
    writes nothing (every start compiles every module from source, as in a venv installed without bytecode and run
    with ``PYTHONDONTWRITEBYTECODE=1``); ``warm`` may write, and :func:`main` fills it with one short run first
    (as a user has it: pip compiles site-packages at install, Python writes the project's bytecode on first use).

    The folder is one per condition and ``code`` (the current code or ``--against``'s), so that neither reads the
    other's bytecode. (Until 2026-12-17 the condition check saw the folder's name, ``cold-current``, so a cold
    child wrote its bytecode and only the first cold run of each code was cold: right with ``--repeat 1``,
    warm for the later runs of a ``--repeat``.)
    """
    prefix = folder / f"pycache-{condition}-{code}"
    prefix.mkdir(parents=True, exist_ok=True)
    return {"PYTHONPYCACHEPREFIX": str(prefix), "PYTHONDONTWRITEBYTECODE": "1" if condition == "cold" else None}


def run_command(
    preset: str,
    duration: float,
    out_dir: Path,
    cpu: int,
    pythonpath: Path | None = None,
    env_changes: dict[str, str | None] | None = None,
) -> dict[str, float]:
    """Return wall and CPU seconds of one ``twin run`` child process pinned to ``cpu`` (code from ``pythonpath``)."""
    out = out_dir / f"{preset}.mcap"
    cmd = [sys.executable, "-m", "rina_logs", "twin", "run", "--scenario", "mount", "--twin", preset,
           "--duration", str(duration), "--out", str(out), "--no-progress", "--force"]  # fmt: skip
    env = dict(os.environ)
    if pythonpath is not None:
        env["PYTHONPATH"] = os.pathsep.join([str(pythonpath), *filter(None, [env.get("PYTHONPATH")])])
    for key, value in (env_changes or {}).items():
        if value is None:
            env.pop(key, None)
        else:
            env[key] = value
    start = time.perf_counter()
    proc = subprocess.Popen(
        cmd,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        env=env,
        cwd=out_dir,  # not the repository: its replay/ and importers/ folders would shadow the exported ones
        preexec_fn=lambda: os.sched_setaffinity(0, {cpu}),
    )
    assert proc.stderr is not None
    err = proc.stderr.read()
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - start
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode != 0:
        raise SystemExit(f"error: {' '.join(cmd)} exited {proc.returncode}: {err.decode(errors='replace')[-400:]}")
    return {"wall_s": wall, "cpu_s": usage.ru_utime + usage.ru_stime}


def hot_spots(preset: str, seconds: float, top: int) -> list[dict[str, object]]:
    """Return the ``top`` functions by own time of an in-process closed-loop run of ``seconds`` under cProfile."""
    from rina_logs.replay.twin.scenarios import get_scenario
    from rina_logs.replay.twin.sim import simulate

    scenario = get_scenario("mount").with_overrides(twin=preset)
    simulate(scenario, duration=0.2)  # imports and first compilations out of the profile
    prof = cProfile.Profile()
    prof.enable()
    simulate(scenario, duration=seconds)
    prof.disable()
    stats = pstats.Stats(prof, stream=io.StringIO())
    total = sum(v[2] for v in stats.stats.values())  # type: ignore[attr-defined]
    rows = sorted(stats.stats.items(), key=lambda kv: -kv[1][2])[:top]  # type: ignore[attr-defined]
    return [
        {
            "function": f"{Path(file).name}:{line}({name})",
            "calls": int(v[1]),
            "own_s": round(v[2], 3),
            "share": round(v[2] / total, 3),
        }
        for (file, line, name), v in rows
    ]


def main() -> None:
    """Run the benchmark and print its JSON."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--duration", type=float, default=60.0, help="simulated seconds per command (default 60)")
    parser.add_argument("--presets", nargs="+", default=["legacy", "go1"])
    parser.add_argument("--repeat", type=int, default=1, help="runs per preset; the least CPU time is kept")
    parser.add_argument("--against", metavar="GIT_REV", help="also time the code of this git revision")
    parser.add_argument("--cprofile", type=int, default=0, metavar="N", help="also list N hot spots per preset")
    parser.add_argument("--cprofile-s", type=float, default=5.0, help="simulated seconds of the profiled run")
    parser.add_argument(
        "--bytecode",
        choices=["warm", "cold", "both"],
        default="both",
        help="Python bytecode cache of the child: warm (the headline: a user's install), cold, or both (default)",
    )
    args = parser.parse_args()
    cpu = sorted(os.sched_getaffinity(0))[-1]
    conditions = ["warm", "cold"] if args.bytecode == "both" else [args.bytecode]
    results: dict[str, dict[str, object]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        old_code = export_revision(args.against, Path(tmp) / "against") if args.against else None
        codes = {"current": None} | ({"against": old_code} if old_code is not None else {})
        for condition in conditions:
            for name, code in codes.items():  # the caches of each code apart: both see the same condition
                env = bytecode_env(condition, Path(tmp), name)
                if condition == "warm":  # fill Python's bytecode and numba's kernel caches once
                    for preset in args.presets:
                        run_command(preset, 0.2, Path(tmp), cpu, code, env)
        for preset in args.presets:
            entry: dict[str, object] = {}
            for condition in conditions:
                runs: dict[str, list[dict[str, float]]] = {name: [] for name in codes}
                for _ in range(args.repeat):  # alternate: both codes see the same load
                    for name, code in codes.items():
                        env = bytecode_env(condition, Path(tmp), name)
                        runs[name].append(run_command(preset, args.duration, Path(tmp), cpu, code, env))
                best = min(runs["current"], key=lambda r: r["cpu_s"])
                figures: dict[str, object] = {
                    "wall_s": round(best["wall_s"], 2),
                    "cpu_s": round(best["cpu_s"], 2),
                    "real_time_factor": round(args.duration / best["wall_s"], 2),
                    "real_time_factor_cpu": round(args.duration / best["cpu_s"], 2),
                }
                if "against" in runs:
                    old = min(runs["against"], key=lambda r: r["cpu_s"])
                    figures["against"] = {
                        "revision": args.against,
                        "wall_s": round(old["wall_s"], 2),
                        "cpu_s": round(old["cpu_s"], 2),
                        "real_time_factor_cpu": round(args.duration / old["cpu_s"], 2),
                    }
                    figures["ratio_cpu_vs_against"] = round(best["cpu_s"] / old["cpu_s"], 3)
                if condition == conditions[0]:
                    entry.update(figures, bytecode=condition)  # the headline: warm whenever it was run
                else:
                    entry[f"{condition}_bytecode"] = figures
            results[preset] = entry
    if "legacy" in results:
        base = float(results["legacy"]["cpu_s"])  # type: ignore[arg-type]
        for r in results.values():
            r["ratio_cpu_vs_legacy"] = round(float(r["cpu_s"]) / base, 3)  # type: ignore[arg-type]
    if args.cprofile:
        for preset in args.presets:
            results[preset]["hot_spots"] = hot_spots(preset, args.cprofile_s, args.cprofile)
    print(json.dumps({
        "benchmark": "twin_command_speed",
        "command": "rina-logs twin run --scenario mount --twin PRESET --duration D --out RUN.mcap",
        "simulated_s": args.duration, "cpus": 1, "goal_real_time_factor": 3.0,
        "load_average_1min": round(os.getloadavg()[0], 2),
        "presets": results,
    }, indent=2))  # fmt: skip


if __name__ == "__main__":
    main()
