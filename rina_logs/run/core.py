"""The Run: a table of signals on one clock plus its metadata, and ``make_run`` that builds one."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pandas as pd

from rina_logs.errors import SchemaError
from rina_logs.run.metadata import RunMeta, StageInfo
from rina_logs.run.schema import TIME_COLUMNS, FloatArray, columns, schema_unit, schema_units


@dataclass
class Run:
    """A canonical log: a table of signals on one clock plus its metadata."""

    table: pd.DataFrame
    meta: RunMeta = field(default_factory=RunMeta)
    path: Path | None = None  # where it was read from, if anywhere

    @property
    def joints(self) -> list[str]:
        """Return the Run's joint names in column order."""
        return list(self.meta.robot.joint_names)

    def __len__(self) -> int:
        return len(self.table)

    @property
    def t(self) -> FloatArray:
        """Return time in seconds from the first sample."""
        return np.asarray(self.table["t"].to_numpy(dtype=np.float64), dtype=np.float64)

    @property
    def t_ns(self) -> npt.NDArray[np.int64]:
        """Return source-clock time stamps in ns."""
        return np.asarray(self.table["t_ns"].to_numpy(dtype=np.int64), dtype=np.int64)

    def has(self, prefix: str) -> bool:
        """Return whether every column of group ``prefix`` is present."""
        return all(c in self.table.columns for c in columns(prefix, self.joints))

    def array(self, prefix: str) -> FloatArray:
        """Return the group's columns as an (N, k) float array (``array('q')`` -> (N, 12))."""
        cols = columns(prefix, self.joints)
        missing = [c for c in cols if c not in self.table.columns]
        if missing:
            raise SchemaError(f"Run has no column(s) {missing[:3]}{'…' if len(missing) > 3 else ''}", path=self.path)
        return np.asarray(self.table[cols].to_numpy(dtype=np.float64, copy=True), dtype=np.float64)  # writable copy

    def with_columns(
        self,
        values: Mapping[str, npt.ArrayLike],
        *,
        units: Mapping[str, str] | None = None,
        stage: StageInfo | None = None,
    ) -> Run:
        """Return a new Run with columns added or replaced (this one is left as it is)."""
        # one frame of the new columns joined to the old (copy-on-write: the old ones are not copied); a column
        # inserted at a time costs ~0.3 ms and leaves one block per column for pandas to merge later
        new = pd.DataFrame({name: np.asarray(col) for name, col in values.items()}, index=self.table.index)
        replaced = [c for c in self.table.columns if c in new.columns]
        table = pd.concat([self.table.drop(columns=replaced), new], axis=1)
        if replaced:  # replaced columns keep their place
            table = table[[*self.table.columns, *(c for c in new.columns if c not in self.table.columns)]]
        meta = dataclasses.replace(self.meta)
        meta.units = dict(self.meta.units)
        meta.stages = list(self.meta.stages)
        meta.nonfinite = dict(self.meta.nonfinite)
        meta.notes = list(self.meta.notes)
        known = schema_units(self.joints)
        for name in values:
            unit = (units or {}).get(name) or known.get(name)
            if unit is None:
                raise SchemaError(f"column {name!r} is not in the schema; give its unit")
            meta.units[name] = unit
        if stage is not None:
            meta.stages.append(stage)
        return Run(table=table, meta=meta, path=None)

    def with_group(self, prefix: str, values: npt.ArrayLike, **kw: Any) -> Run:
        """Return a new Run with the (N, k) array ``values`` as group ``prefix``."""
        arr = np.asarray(values, dtype=np.float64)
        cols = columns(prefix, self.joints)
        if arr.ndim != 2 or arr.shape[1] != len(cols):
            raise SchemaError(f"group {prefix!r} needs shape (N, {len(cols)}), got {arr.shape}")
        return self.with_columns({c: arr[:, i] for i, c in enumerate(cols)}, **kw)

    def flag_nonfinite(self) -> Run:
        """Return this Run with metadata listing every column that holds NaN/inf."""
        counts: dict[str, int] = {}
        for name in self.table.columns:
            if name in TIME_COLUMNS:
                continue
            values = self.table[name].to_numpy()
            if values.dtype.kind == "f":
                bad = int(np.count_nonzero(~np.isfinite(values)))
                if bad:
                    counts[name] = bad
        meta = dataclasses.replace(self.meta, nonfinite=counts)
        return Run(table=self.table, meta=meta, path=self.path)


def make_run(
    t_ns: npt.ArrayLike,
    values: Mapping[str, npt.ArrayLike],
    meta: RunMeta | None = None,
    *,
    units: Mapping[str, str] | None = None,
) -> Run:
    """Build a Run from time stamps and named columns; ``t`` is derived from ``t_ns``."""
    t_ns_arr = np.asarray(t_ns, dtype=np.int64)
    data: dict[str, npt.ArrayLike] = {"t_ns": t_ns_arr}
    data["t"] = (t_ns_arr - t_ns_arr[0]).astype(np.float64) * 1e-9 if len(t_ns_arr) else np.zeros(0)
    data.update({k: np.asarray(v) for k, v in values.items()})
    meta = meta or RunMeta()
    joints = meta.robot.joint_names
    for name in data:
        unit = (units or {}).get(name) or meta.units.get(name) or schema_unit(name, joints)
        if unit is None:
            raise SchemaError(f"column {name!r} is not in the schema; give its unit")
        meta.units[name] = unit
    return Run(table=pd.DataFrame(data), meta=meta)
