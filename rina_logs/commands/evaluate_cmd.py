"""``rina-logs evaluate MODEL... DATASET``: residual-prediction RMSE per condition, method and joint."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from rina_logs.commands import command_help
from rina_logs.commands.outputs import check_out_folder


def register(sub: Any) -> None:
    """Add the ``evaluate`` subcommand."""
    p = sub.add_parser(
        "evaluate", usage="rina-logs evaluate MODEL [MODEL ...] DATASET --out DIR [--adapt-s S] [--force]",
        help=command_help("evaluate"),
        description="Score models on a dataset. Per Run, the first --adapt-s seconds adapt RINA's M (ridge, "
                    "clip gamma); all methods are scored on later samples only. The oracle fits M on the scored "
                    "samples (hindsight floor). Writes OUT/evaluation.md, evaluation.csv (per joint) and "
                    "summary.csv.",
    )  # fmt: skip
    p.add_argument("paths", nargs="+", metavar="PATH", help="model folders (rina or mlp), then the dataset folder")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder for the tables")
    p.add_argument("--adapt-s", type=float, default=1.0, help="adaptation window per Run in seconds (1.0)")
    p.add_argument("--force", action="store_true", help="replace existing tables in DIR")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Evaluate, print the Markdown table and write the tables; return the exit code."""
    from rina_logs.datasets import load_dataset
    from rina_logs.errors import ConfigError
    from rina_logs.files import atomic_write_bytes
    from rina_logs.models.checkpoint import load_model
    from rina_logs.models.evaluate import evaluate, summary_table, to_markdown

    if len(args.paths) < 2:
        raise ConfigError("give at least one MODEL folder and then the DATASET folder")
    out = Path(args.out)
    names = ("evaluation.md", "evaluation.csv", "summary.csv")
    check_out_folder(out, force=args.force, inputs=args.paths, targets=[out / n for n in names])
    models = [load_model(p) for p in args.paths[:-1]]
    ds = load_dataset(args.paths[-1])
    result = evaluate(models, ds, adapt_s=args.adapt_s)
    table = summary_table(result)
    note = (
        f"Residual prediction RMSE (N·m, all joints) on `{ds.path}`; RINA M adapted on the first "
        f"{args.adapt_s:g} s of each Run, every method scored on later samples only; oracle = M fitted on "
        "the scored samples (floor). Per-joint figures: evaluation.csv."
    )
    md = to_markdown(table, title="Residual prediction", note=note)
    atomic_write_bytes(out / "evaluation.md", md.encode())
    atomic_write_bytes(out / "evaluation.csv", result.to_csv(index=False).encode())
    atomic_write_bytes(out / "summary.csv", table.to_csv().encode())
    print(md, end="")
    return 0
