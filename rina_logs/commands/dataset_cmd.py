"""``rina-logs dataset``: build a residual dataset from residual Runs, or describe one."""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import sys
from pathlib import Path
from typing import Any, cast

from rina_logs import execution, storage
from rina_logs._version import __version__
from rina_logs.commands import command_help, error_line
from rina_logs.commands.outputs import check_new_folder, removed_if_empty
from rina_logs.commands.selection import add_run_selection_args, select_runs_from_args
from rina_logs.dataset_batch import PARTS_DIR, part_path, read_part, write_part
from rina_logs.datasets import DatasetOptions, assemble_dataset, load_dataset
from rina_logs.errors import ConfigError, OutputExists, RinaLogsError
from rina_logs.features import FEATURES
from rina_logs.run import JSONValue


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
    add_run_selection_args(build, runs_help="residual Run Parquet files, or folders of them (none with --catalog)")
    build.add_argument("--out", required=True, metavar="DATASET",
                       help="output dataset folder: a path or an fsspec URL (file://, s3://... with s3fs)")  # fmt: skip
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
    build.set_defaults(func=run_build)
    info = actions.add_parser(
        "info",
        help="print a dataset's description (JSON)",
        description="Print conditions, sample counts, features and split of a dataset.",
    )
    info.add_argument("dataset", metavar="DATASET")
    info.set_defaults(func=run_info)


def run_build(args: argparse.Namespace) -> int:
    """Build the dataset (each Run's part a task of the execution layer) and print one line per condition.

    Return 0; 1 when some Runs failed (the dataset is not written; their parts are kept for the rerun); 2 when all
    did, or on bad usage.
    """
    options = DatasetOptions(
        features=args.features, val_fraction=args.val_fraction, block_s=args.block_s, gap_s=args.gap_s, seed=args.seed
    )
    runs = select_runs_from_args(args)
    if not runs:
        raise ConfigError(f"--where {args.where!r}: no Run matches")
    out = storage.location(args.out)
    if isinstance(out, Path):
        local = [p for p in runs if isinstance(p, Path)]
        check_new_folder(out, force=args.force, inputs=local, ignore=(PARTS_DIR,))  # an interrupted build resumes
    elif not args.force and any(storage.name_of(c) != PARTS_DIR for c, _ in storage.entries(out)):
        raise OutputExists("output folder exists", path=out)
    params: dict[str, JSONValue] = {"stage": "dataset-part", "version": __version__,
                                    "options": cast("JSONValue", dataclasses.asdict(options))}  # fmt: skip
    tasks = [execution.Task(str(p), write_part, (p, i, options, part_path(out, i, p)), output=part_path(out, i, p),
                            inputs=(p,), params={**params, "index": i}, force=args.force, describe=error_line)
             for i, p in enumerate(runs)]  # fmt: skip
    with removed_if_empty(out) if isinstance(out, Path) else contextlib.nullcontext():
        batch = execution.run_tasks(tasks, jobs=args.jobs, scheduler=args.scheduler, desc="dataset build",
                                    on_outcome=lambda o: execution.echo(o) if o.error else None)  # fmt: skip
        execution.report(batch, verb="dataset build")
        if batch.failed:
            with contextlib.suppress(OSError, RinaLogsError):  # nothing kept when no part was made
                folder = storage.join(out, PARTS_DIR)
                if storage.is_dir(folder) and not storage.entries(folder):
                    storage.remove(folder)
            if batch.exit_code() == 1:
                print(f"dataset build: {len(batch.failed)} of {len(tasks)} Run(s) failed; {out} was not written "
                      "(a rerun makes only the missing parts)", file=sys.stderr)  # fmt: skip
            return batch.exit_code()
        parts = [read_part(part_path(out, i, p)) for i, p in enumerate(runs)]
        if isinstance(out, Path):
            ds = assemble_dataset(parts, out, options)
        else:  # assembled here, then sent whole: the folder at the URL holds the old dataset or the new one
            with storage.staged_output(out) as staged:
                ds = assemble_dataset(parts, staged, options)
    storage.remove(storage.join(out, PARTS_DIR), recursive=True)
    for label, info in ds.meta.condition_info.items():
        print(f"{label}: {info['runs']} run(s), {info['seconds']:.1f} s, train {info['train']}, val {info['val']}")
    print(f"wrote {out} ({ds.meta.features}: d = {len(ds.meta.feature_names)}, hash {ds.meta.dataset_hash[:12]})")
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
