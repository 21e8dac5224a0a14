"""``rina-logs demo``: the main job — every stage on the shipped sample logs, one report, one .rrd.

import -> inspect -> estimate -> dataset -> short training (RINA + MLP) -> evaluate -> open-loop replay
and compare -> diagnose -> rerun recording -> report.md. Each step runs the same subcommand a user would
type (the exact command lines are in the report), so the demo is also an end-to-end check of the CLI.
"""

from __future__ import annotations

import argparse
import shlex
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from rina_logs.commands import command_help
from rina_logs.commands.demo_report import write_report
from rina_logs.commands.outputs import check_out_folder
from rina_logs.errors import ConfigError
from rina_logs.run import read_run

CENTRED_TOLERANCE_M = 0.005  # a declared payload closer than this to the trunk origin (x, y) counts as centred


@dataclass
class Step:
    """One demo step: its title, the command it ran, how long it took and where its output is."""

    title: str
    argv: list[str]
    seconds: float = 0.0
    code: int = 0
    outputs: list[str] = field(default_factory=list)


def _samples_dir() -> Path:
    here = Path(__file__).resolve()
    for parent in here.parents:
        candidate = parent / "sample_logs"
        if candidate.is_dir():
            return candidate
    return Path("sample_logs")


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add the ``demo`` subcommand."""
    p = sub.add_parser(
        "demo",
        help=command_help("demo"),
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--samples", type=Path, default=None, help="folder of logs (default: the shipped sample_logs/)")
    p.add_argument("--out", type=Path, default=Path("outputs/demo"), help="output folder (default outputs/demo)")
    p.add_argument("--steps", type=int, default=400, help="training steps for RINA and the MLP (default 400)")
    p.set_defaults(func=run)


def _call(step: Step, steps: list[Step], main: Callable[[Sequence[str]], int]) -> int:
    print(f"\n[demo] {step.title}\n       $ rina-logs {shlex.join(step.argv)}", flush=True)
    start = time.perf_counter()
    step.code = main(step.argv)
    step.seconds = time.perf_counter() - start
    steps.append(step)
    if step.code == 2:
        raise ConfigError(f"demo step '{step.title}' failed (exit 2); see the message above")
    return step.code


def _classify(runs: list[Path]) -> tuple[list[Path], list[Path], list[Path]]:
    """Split estimated Runs into centred-declared (training), off-centre-declared (OOD) and undeclared."""
    train, ood, undeclared = [], [], []
    for path in runs:
        payload = read_run(path).meta.payload
        if not payload.declared:
            undeclared.append(path)
        elif payload.offset_m is None or max(abs(payload.offset_m[0]), abs(payload.offset_m[1])) < CENTRED_TOLERANCE_M:
            train.append(path)
        else:
            ood.append(path)
    return train, ood, undeclared


def run(args: argparse.Namespace) -> int:
    """Run the demo and return 0 when every step succeeded."""
    from rina_logs.cli import main

    samples = args.samples or _samples_dir()
    if not samples.is_dir():
        raise ConfigError(f"sample folder {samples} not found; pass --samples DIR")
    out: Path = args.out
    check_out_folder(out, force=True, inputs=[samples])  # the demo always regenerates its own outputs
    out.mkdir(parents=True, exist_ok=True)
    steps: list[Step] = []
    total = time.perf_counter()

    _call(Step("import every sample log", ["import", str(samples), "--out", str(out / "runs"), "--force"]), steps, main)
    raw = sorted((out / "runs").glob("*.parquet"))
    for path in raw:
        _call(Step(f"inspect {path.name}", ["inspect", str(path)]), steps, main)
    _call(
        Step(
            "estimate state, a_act and residuals",
            ["estimate", *map(str, raw), "--out", str(out / "estimated"), "--force"],
        ),
        steps,
        main,
    )
    est = sorted((out / "estimated").glob("*.parquet"))
    train, ood, _undeclared = _classify(est)
    if len(train) < 2:
        raise ConfigError(f"the demo needs at least two centred, declared payload logs to train on; found {len(train)}")
    ds_train, ds_eval = out / "dataset", out / "dataset_eval"
    _call(
        Step(
            "build the training dataset (centred payloads)",
            ["dataset", "build", *map(str, train), "--out", str(ds_train), "--force"],
        ),
        steps,
        main,
    )
    _call(
        Step(
            "build the evaluation dataset (training + off-centre payloads)",
            ["dataset", "build", *map(str, train + ood), "--out", str(ds_eval), "--force"],
        ),
        steps,
        main,
    )
    models = {kind: out / "models" / kind for kind in ("rina", "mlp")}
    for kind, folder in models.items():
        _call(
            Step(
                f"train {kind} (short)",
                ["train", kind, str(ds_train), "--out", str(folder), "--steps", str(args.steps), "--force"],
            ),
            steps,
            main,
        )
    _call(
        Step(
            "evaluate residual prediction",
            ["evaluate", *map(str, models.values()), str(ds_eval), "--out", str(out / "evaluate"), "--force"],
        ),
        steps,
        main,
    )
    replay_inputs = ood or train
    _call(
        Step(
            "replay Algorithm 2 open loop",
            [
                "replay",
                *map(str, replay_inputs),
                "--model",
                *map(str, models.values()),
                "--law",
                "ls",
                "kalman",
                "--out",
                str(out / "replay"),
                "--force",
            ],
        ),
        steps,
        main,
    )
    _call(
        Step(
            "compare compensators open loop",
            [
                "compare",
                "--open-loop",
                *map(str, train + ood),
                "--model",
                *map(str, models.values()),
                "--law",
                "ls",
                "kalman",
                "--out",
                str(out / "compare"),
                "--force",
            ],
        ),
        steps,
        main,
    )
    # Field logs rarely say what is wrong with them: diagnose every log, declared or not.
    diag_inputs = est
    _call(
        Step(
            "diagnose the residual of every log",
            ["diagnose", *map(str, diag_inputs), "--out", str(out / "diagnose"), "--force"],
        ),
        steps,
        main,
    )
    replayed = sorted((out / "replay").rglob("*.parquet"))
    view_runs = [*replay_inputs[:1], *replayed[:3]]  # a log, and what each compensator would have done on it
    diagnosis = out / "diagnose" / "results.json"
    view_argv = ["view", *map(str, view_runs), "--save", str(out / "demo.rrd"), "--force"]
    if diagnosis.exists():
        view_argv += ["--diagnosis", str(diagnosis)]
    _call(Step("rerun recording", view_argv), steps, main)
    elapsed = time.perf_counter() - total
    report = write_report(out, steps, elapsed, samples)
    failed = [s for s in steps if s.code != 0]
    print(f"\n[demo] done in {elapsed:.0f} s; {len(failed)} step(s) reported partial failures")
    print(f"[demo] report:          {report}")
    print(f"[demo] rerun recording: {out / 'demo.rrd'}   (open with: rerun {out / 'demo.rrd'})")
    for name in ("evaluate/evaluation.md", "compare/report.md", "diagnose/report.md"):
        if (out / name).exists():
            print(f"[demo] {name:<23} {out / name}")
    return 1 if failed else 0
