"""Reading and writing Runs: one Parquet file (zstd, page checksums) with RunMeta JSON under key ``rina_logs``."""

from __future__ import annotations

import base64
import contextlib
import os
import re
import tempfile
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from rina_logs.errors import SchemaError
from rina_logs.files import atomic_write, check_target, clean_stale_temps, temp_prefix, umask_mode
from rina_logs.run.core import Run
from rina_logs.run.metadata import RunMeta
from rina_logs.run.schema import PARQUET_META_KEY, SCHEMA_VERSION, schema_unit
from rina_logs.run.validation import _check_increasing, _check_joints, _check_unit, validate


def read_run(path: str | Path) -> Run:
    """Read and validate a Run from Parquet."""
    p = Path(path)
    if not p.is_file():
        raise SchemaError("no such Run file", path=p)
    try:
        # page checksums (written since Runs carry them) turn a flipped byte into an error, not a wrong number
        pf = pq.ParquetFile(p, page_checksum_verification=True)
        raw_meta = (pf.schema_arrow.metadata or {}).get(PARQUET_META_KEY)
        table = pf.read().to_pandas()
    except (pa.ArrowException, OSError, ValueError, TypeError, MemoryError, KeyError, IndexError,
            AttributeError, RecursionError) as err:  # damaged pages, footer or pandas metadata  # fmt: skip
        first = (str(err).splitlines() or [""])[0]
        raise SchemaError(f"not a readable Parquet file: {type(err).__name__}: {first}", path=p) from err
    if raw_meta is None:
        raise SchemaError("Parquet file has no 'rina_logs' metadata: not a Run", path=p)
    meta = RunMeta.from_json(raw_meta, path=p)
    if meta.schema_version > SCHEMA_VERSION:
        raise SchemaError(
            f"schema_version {meta.schema_version} is newer than this rina-logs ({SCHEMA_VERSION})", path=p
        )
    if not (np.isfinite(meta.sample_rate_hz) and meta.sample_rate_hz >= 0):
        raise SchemaError(f"metadata.sample_rate_hz = {meta.sample_rate_hz!r} is negative or not finite", path=p)
    run = Run(table=table, meta=meta, path=p)
    validate(run, p)
    return run


def write_run(run: Run, path: str | Path, *, inputs: Iterable[str | Path] = (), overwrite: bool = False) -> Path:
    """Validate and write a Run atomically; never overwrites an input, nor an output unless asked."""
    target = Path(path)
    inputs = list(inputs) + ([run.path] if run.path is not None else [])
    check_target(target, inputs, overwrite)
    validate(run, target)
    table = pa.Table.from_pandas(run.table, preserve_index=False)
    meta = dict(table.schema.metadata or {})
    meta[PARQUET_META_KEY] = run.meta.to_json().encode()
    table = table.replace_schema_metadata(meta)
    return atomic_write(
        target, lambda tmp: pq.write_table(table, tmp, compression="zstd", write_page_checksum=True), overwrite=True
    )


_SAFE = re.compile(r"[^A-Za-z0-9._-]+")


def run_filename(stem: str) -> str:
    """Return a safe Parquet file name for a Run derived from ``stem``."""
    return _SAFE.sub("_", stem).strip("_") + ".parquet"


class RunWriter:
    """Writes a Run a block of rows at a time, one Parquet row group each, into a temp file beside ``path``.

    For the same rows and metadata the file reads back (``read_run``) exactly as ``write_run``'s does:
    the same columns, the same checks (time strictly increasing across blocks too, all joints present,
    declared units that match the schema, numeric columns), and the same Parquet metadata (pandas schema,
    RunMeta JSON under ``rina_logs``, ``ARROW:schema``), written by ``close()``, which then renames the
    temp file onto ``path``. Non-finite values are flagged in ``meta.nonfinite`` as ``Run.flag_nonfinite``
    does. Memory holds one block, never the Run.
    """

    def __init__(
        self,
        path: str | Path,
        meta: RunMeta,
        *,
        inputs: Iterable[str | Path] = (),
        overwrite: bool = False,
        units: Mapping[str, str] | None = None,
    ) -> None:
        self.target = Path(path)
        check_target(self.target, list(inputs), overwrite)
        self.meta = meta
        self._units = dict(units or {})
        self._tmp: Path | None = None
        self._writer: pq.ParquetWriter | None = None
        self._schema: pa.Schema | None = None
        self._names: list[str] = []
        self._t0 = 0
        self._last: int | None = None
        self.rows = 0
        self._nonfinite: dict[str, int] = {}

    def __enter__(self) -> RunWriter:
        return self

    def __exit__(self, exc_type: object, exc: object, tb: object) -> None:
        if exc_type is not None:
            self.abort()

    def write(self, t_ns: npt.ArrayLike, values: Mapping[str, npt.ArrayLike]) -> None:
        """Append rows: ``t`` is derived from ``t_ns`` and the first block's first stamp, as make_run does."""
        t = np.asarray(t_ns)
        if t.dtype != np.int64:
            raise SchemaError(f"column 't_ns' must be int64, got {t.dtype}", path=self.target)
        if not len(t):
            return
        if self._schema is None:
            self._t0 = int(t[0])
        data: dict[str, npt.NDArray[Any]] = {"t_ns": t, "t": (t - self._t0).astype(np.float64) * 1e-9}
        data.update({k: np.asarray(v) for k, v in values.items()})
        _check_increasing(t, self.target, first_row=self.rows, previous=self._last)
        if self._schema is None:
            self._open(data)
        elif list(data) != self._names:
            raise SchemaError(f"block columns {list(data)[:4]}… differ from the first block's", path=self.target)
        for name in self._names[2:]:
            col = data[name]
            if len(col) != len(t):
                raise SchemaError(f"column {name!r} has {len(col)} rows in a block of {len(t)}", path=self.target)
            if col.dtype.kind == "f":
                bad = int(np.count_nonzero(~np.isfinite(col)))
                if bad:
                    self._nonfinite[name] = self._nonfinite.get(name, 0) + bad
        assert self._writer is not None and self._schema is not None
        arrays = [pa.array(np.ascontiguousarray(data[n])) for n in self._names]
        try:
            self._writer.write_table(pa.Table.from_arrays(arrays, schema=self._schema))
        except (pa.ArrowException, ValueError, TypeError) as err:
            raise SchemaError(f"block does not fit the first block's column types: {err}", path=self.target) from err
        self.rows += len(t)
        self._last = int(t[-1])

    def _open(self, data: dict[str, npt.NDArray[Any]]) -> None:
        joints = self.meta.robot.joint_names
        for name, col in data.items():
            unit = self._units.get(name) or self.meta.units.get(name) or schema_unit(name, joints)
            if unit is None:
                raise SchemaError(f"column {name!r} is not in the schema; give its unit", path=self.target)
            _check_unit(name, unit, joints, self.target)
            if col.dtype.kind not in "fiub":
                raise SchemaError(f"column {name!r} is not numeric ({col.dtype})", path=self.target)
            self.meta.units[name] = unit
        _check_joints(list(data), joints, self.target)
        self._names = list(data)
        self._schema = pa.Schema.from_pandas(pd.DataFrame(data), preserve_index=False)  # write_run's pandas metadata
        self.target.parent.mkdir(parents=True, exist_ok=True)
        clean_stale_temps(self.target)
        fd, name = tempfile.mkstemp(prefix=temp_prefix(self.target), suffix=".tmp", dir=self.target.parent)
        os.close(fd)
        self._tmp = Path(name)
        # the Arrow schema (which carries the metadata readers see) is stored by close(), once the metadata is known;
        # no dictionary pages: sensor floats rarely repeat, and without them the file is smaller and written faster
        self._writer = pq.ParquetWriter(self._tmp, self._schema, compression="zstd", store_schema=False,
                                        use_dictionary=False, write_page_checksum=True)  # fmt: skip

    def close(self) -> Path:
        """Finish the file (metadata with the non-finite counts), rename it onto the target and return that."""
        if self._writer is None or self._schema is None or self._tmp is None:
            self.abort()
            raise SchemaError("the Run has no samples", path=self.target)
        self.meta.nonfinite = {n: self._nonfinite[n] for n in self._names if n in self._nonfinite}
        base = dict(self._schema.metadata or {})
        base[PARQUET_META_KEY] = self.meta.to_json().encode()
        arrow_schema = base64.b64encode(self._schema.with_metadata(base).serialize().to_pybytes())
        kv = {k.decode(): v.decode() for k, v in base.items()}
        try:
            self._writer.add_key_value_metadata({"ARROW:schema": arrow_schema.decode(), **kv})
            self._writer.close()
            self._writer = None
            os.chmod(self._tmp, umask_mode())
            os.replace(self._tmp, self.target)
        except BaseException:
            self.abort()
            raise
        self._tmp = None
        return self.target

    def abort(self) -> None:
        """Drop the temp file (the target is left as it was)."""
        if self._writer is not None:
            with contextlib.suppress(pa.ArrowException, OSError):
                self._writer.close()
            self._writer = None
        if self._tmp is not None:
            self._tmp.unlink(missing_ok=True)
            self._tmp = None
