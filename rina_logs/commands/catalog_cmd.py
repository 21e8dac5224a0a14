"""``rina-logs catalog``: one row per Run (from Parquet footers) into a catalog Parquet file for ``--where``."""

from __future__ import annotations

import argparse
import sys

import pyarrow.parquet as pq

from rina_logs import execution, storage
from rina_logs.catalog import SCHEMA, catalog_row, catalog_table, diagnosis_summaries, find_runs, query
from rina_logs.commands.selection import add_execution_args
from rina_logs.errors import ConfigError, OutputExists
from rina_logs.files import atomic_write


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``catalog`` subcommand."""
    p = sub.add_parser(
        "catalog",
        help="catalog Runs (source, robot, duration, payload, terrain, stages, gaps, diagnosis) into one Parquet file",
        description="Find every Run (*.parquet) under the folders and write one row per Run, read from its Parquet "
        f"footer only (not the data), with the columns: {', '.join(SCHEMA.names)}. Batch verbs select Runs from "
        'it with --catalog FILE --where "SQL" (DuckDB), e.g. --where "payload_label = \'5lb-F\' AND terrain = '
        "'grass'\". Exit code 0: all catalogued; 1: some files were not Runs; 2: none was.",
    )
    p.add_argument("dirs", nargs="+", metavar="DIR",
                   help="folders of Runs (searched recursively) or Runs: paths or fsspec URLs")  # fmt: skip
    p.add_argument("--out", required=True, metavar="CATALOG",
                   help="catalog file to write (.parquet): a path or an fsspec URL")  # fmt: skip
    p.add_argument("--where", metavar="SQL", default=None, help="also print the Runs where this predicate holds")
    p.add_argument("--force", action="store_true", help="replace an existing catalog")
    add_execution_args(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Write the catalog; return 0, 1 when some files were not Runs, 2 when none was."""
    out = storage.location(args.out)
    if not storage.name_of(out).endswith(".parquet"):
        raise ConfigError(f"--out {args.out}: the catalog is a .parquet file")
    if storage.exists(out) and not args.force:
        raise OutputExists("output exists", path=out)  # the CLI adds the flag that replaces it
    if args.where is not None:
        query(catalog_table([]), args.where)  # a bad predicate fails before any work
    dirs = [storage.location(d) for d in args.dirs]
    paths = [p for p in find_runs(dirs) if storage.key(p) != storage.key(out)]
    if not paths:
        raise ConfigError(f"no Run (*.parquet) under {', '.join(map(str, args.dirs))}")
    # each worker reads one footer where the Run lies (a few kB at a URL); only the row comes back
    tasks = [execution.Task(str(p), catalog_row, (p,)) for p in paths]
    batch = execution.run_tasks(tasks, jobs=args.jobs, scheduler=args.scheduler, desc="catalog",
                                on_outcome=lambda o: execution.echo(o) if o.error else None)  # fmt: skip
    diagnoses = diagnosis_summaries(dirs)
    rows = [o.value for o in batch.outcomes if o.error is None]
    for row in rows:
        row["diagnosis"] = diagnoses.get(row["path"])
    table = catalog_table(rows)
    with storage.staged_output(out) as staged:  # a path: atomic_write's rename; a URL: put whole, then rename
        atomic_write(staged, lambda tmp: pq.write_table(table, tmp, compression="zstd"), overwrite=True)
    print(f"{out}: {len(rows)} Run(s), {len(batch.failed)} file(s) not catalogued")
    if args.where is not None:
        for path in query(table, args.where):
            print(path)
    if not batch.failed:
        return 0
    print(f"catalog: {len(batch.failed)} file(s) failed", file=sys.stderr)
    return batch.exit_code()
