"""The per-Run part of ``dataset build`` as batch tasks: each Run's rows written to a part file by a worker.

A task reads one Run, makes its (train, val) rows and its ``dataset.json`` entry (``datasets.run_part``) and
writes them to one Parquet part file beside the dataset (``DATASET/.parts/``); only a short line comes back,
so the rows never pass through the scheduler. The dataset is then assembled here from the part files, in input
order, exactly as ``datasets.build_dataset`` assembles it in memory: the same bytes, however many workers made
the parts. The parts are removed once the dataset is written; an interrupted build keeps them, so a rerun
makes only the missing ones (the execution layer's resume records).
"""

from __future__ import annotations

import json
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from rina_logs import storage
from rina_logs.datasets import DatasetOptions, RunPart, run_part
from rina_logs.errors import SchemaError
from rina_logs.files import atomic_write
from rina_logs.run import read_run, run_filename
from rina_logs.storage import Location

PARTS_DIR = ".parts"  # inside the dataset folder, hidden: a dataset's listing stays train, val, dataset.json
PART_META_KEY = b"rina_logs_dataset_part"
SPLIT_COLUMN = "val"  # the part file's own column: False for train rows, True for validation rows


def part_path(dataset: Location, index: int, run_path: Location) -> Location:
    """Return where the part of the ``index``-th Run of ``dataset`` is kept (a path, or a URL for a dataset there)."""
    return storage.join(storage.join(dataset, PARTS_DIR), f"{index:05d}_{run_filename(storage.stem(run_path))}")


def write_part(path: Location, index: int, options: DatasetOptions, target: Location) -> str:
    """Return a one-line summary after writing the dataset part of the Run at ``path`` to ``target`` atomically.

    Either may be a URL: the worker copies the Run in and sends the part out whole; the dataset records the URL.
    """
    with storage.local_input(path) as local, storage.named_as(local, path):
        part = run_part(read_run(local), index, options)
    if local != path:
        part.record["path"] = str(path)  # the Run's name in dataset.json, not the worker's temporary copy
    train, val = part.rows["train"], part.rows["val"]
    frame = pd.concat([train, val], ignore_index=True)
    frame[SPLIT_COLUMN] = np.r_[np.zeros(len(train), bool), np.ones(len(val), bool)]
    table = pa.Table.from_pandas(frame, preserve_index=False)
    doc = {"record": part.record, "mass_kg": part.mass_kg, "offset_m": part.offset_m, "joints": part.joints,
           "robot": part.robot}  # fmt: skip
    table = table.replace_schema_metadata({**(table.schema.metadata or {}), PART_META_KEY: json.dumps(doc).encode()})
    with storage.staged_output(target) as staged:
        atomic_write(staged, lambda tmp: pq.write_table(table, tmp, compression="zstd"), overwrite=True)
    return f"{path}: {len(train)} train, {len(val)} val samples"


def read_part(target: Location) -> RunPart:
    """Return the part a ``write_part`` left at ``target`` (a path or a URL)."""
    try:
        with storage.opened(target) as fh:
            table = pq.read_table(fh)
        doc: dict[str, Any] = json.loads((table.schema.metadata or {})[PART_META_KEY])
    except (pa.ArrowException, OSError, KeyError, ValueError) as err:
        raise SchemaError(f"not a dataset part file: {err}", path=target) from None
    frame = table.replace_schema_metadata({k: v for k, v in (table.schema.metadata or {}).items()
                                           if k != PART_META_KEY}).to_pandas()  # fmt: skip
    is_val = frame.pop(SPLIT_COLUMN).to_numpy(bool)
    rows = {"train": frame[~is_val].reset_index(drop=True), "val": frame[is_val].reset_index(drop=True)}
    return RunPart(rows, doc["record"], doc["mass_kg"], doc["offset_m"], list(doc["joints"]), dict(doc["robot"]))


__all__ = ["PARTS_DIR", "part_path", "read_part", "write_part"]
