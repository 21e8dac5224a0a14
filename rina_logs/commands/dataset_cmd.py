"""``rina-logs dataset``: build a residual dataset from residual Runs, or describe one."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from rina_logs.catalog import add_where_args, select_runs
from rina_logs.commands import command_help
from rina_logs.commands.outputs import check_new_folder, runs_in
from rina_logs.datasets import DatasetOptions, build_dataset_from_paths, load_dataset
from rina_logs.errors import ConfigError
from rina_logs.features import FEATURES


def register(sub: Any) -> None:
    """Add the ``dataset`` subcommand (``build``, ``info``)."""
    parser = sub.add_parser(
        "dataset", help=command_help("dataset"),
        description="Residual datasets for training: x_t from a named feature set, y_t = res_* of residual Runs, "
                    "one condition per declared payload label, train/validation split by whole time blocks.",
    )  # fmt: skip
    actions = parser.add_subparsers(dest="action", metavar="ACTION", required=True)
    build = actions.add_parser(
        "build", help="build a dataset folder from residual Runs",
        description="Build DATASET/{train,val}.parquet + dataset.json from residual Runs (output of "
                    "`rina-logs estimate`). Runs with an undeclared payload are refused.",
    )  # fmt: skip
    build.add_argument("runs", nargs="*", metavar="RUN",
                       help="residual Run Parquet files, or folders of them (none with --catalog)")  # fmt: skip
    build.add_argument("--out", required=True, metavar="DATASET", help="output dataset folder")
    build.add_argument(
        "--features",
        default="paper",
        choices=sorted(FEATURES),
        help="feature set: " + "; ".join(f"{k}: {v.description}" for k, v in FEATURES.items()),
    )
    build.add_argument("--val-fraction", type=float, default=0.2, help="share of time blocks for validation (0.2)")
    build.add_argument("--block-s", type=float, default=2.0, help="split block length in seconds (2.0)")
    build.add_argument(
        "--gap-s",
        type=float,
        default=0.1,
        help="samples this close (s) to a train/validation boundary are dropped (0.1)",
    )
    build.add_argument("--seed", type=int, default=0, help="seed of the block assignment (0)")
    build.add_argument("--force", action="store_true", help="replace an existing dataset folder")
    add_where_args(build)
    build.set_defaults(func=run_build)
    info = actions.add_parser(
        "info",
        help="print a dataset's description (JSON)",
        description="Print conditions, sample counts, features and split of a dataset.",
    )
    info.add_argument("dataset", metavar="DATASET")
    info.set_defaults(func=run_info)


def run_build(args: argparse.Namespace) -> int:
    """Build the dataset and print one line per condition; return the exit code."""
    options = DatasetOptions(
        features=args.features, val_fraction=args.val_fraction, block_s=args.block_s, gap_s=args.gap_s, seed=args.seed
    )
    runs = select_runs(runs_in(args.runs), args.where, args.catalog)
    if not runs:
        raise ConfigError(f"--where {args.where!r}: no Run matches")
    check_new_folder(Path(args.out), force=args.force, inputs=runs)
    ds = build_dataset_from_paths(runs, args.out, options, overwrite=args.force)
    for label, info in ds.meta.condition_info.items():
        print(f"{label}: {info['runs']} run(s), {info['seconds']:.1f} s, train {info['train']}, val {info['val']}")
    print(f"wrote {ds.path} ({ds.meta.features}: d = {len(ds.meta.feature_names)}, hash {ds.meta.dataset_hash[:12]})")
    return 0


def run_info(args: argparse.Namespace) -> int:
    """Print the dataset description; return the exit code."""
    meta = load_dataset(args.dataset).meta
    print(
        json.dumps(
            {
                "features": meta.features,
                "d": len(meta.feature_names),
                "conditions": meta.condition_info,
                "split": meta.split,
                "robot": meta.robot,
                "dataset_hash": meta.dataset_hash,
            },
            indent=1,
        )
    )
    return 0
