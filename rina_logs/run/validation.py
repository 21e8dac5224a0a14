"""Schema checks of a Run (and of RunWriter's blocks): time order, joints, units, finite numbers."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import numpy.typing as npt

from rina_logs.errors import SchemaError
from rina_logs.run.core import Run
from rina_logs.run.schema import TIME_COLUMNS, schema_unit


def _check_increasing(
    t_ns: npt.NDArray[np.int64], where: str | Path | None, *, first_row: int = 0, previous: int | None = None
) -> None:
    """Raise SchemaError at the first stamp not after the one before (``previous``: the stamp before the block)."""
    full = t_ns if previous is None else np.concatenate([[previous], t_ns])
    steps = np.diff(full)
    bad = np.flatnonzero(steps <= 0)
    if bad.size:
        i = int(bad[0]) + 1
        row = first_row + i - (0 if previous is None else 1)
        what = "duplicate timestamp" if steps[i - 1] == 0 else "time goes backwards"
        raise SchemaError(f"column 't_ns': {what} at row {row}: {int(full[i])} after {int(full[i - 1])}", path=where)


def _check_joints(names: Sequence[str], joints: Sequence[str], where: str | Path | None) -> None:
    """Raise SchemaError naming the joints whose position column is missing, and the joints there are."""
    present = set(names)
    missing = [f"q_{j}" for j in joints if f"q_{j}" not in present]
    if missing:
        have = sorted(c[2:] for c in names if c.startswith("q_") and not c.startswith("q_des"))
        raise SchemaError(f"joint position column(s) {missing} missing; the Run has joints {have}", path=where)


def _check_unit(name: str, declared: str, joints: Sequence[str], where: str | Path | None) -> None:
    """Raise SchemaError if a column declares a unit other than the schema's."""
    expected = schema_unit(name, joints)
    if expected is not None and declared != expected:
        raise SchemaError(f"column {name!r} declares unit {declared!r}, the schema says {expected!r}", path=where)


def validate(run: Run, path: str | Path | None = None) -> None:
    """Raise SchemaError naming the column and first bad value if the Run breaks the schema."""
    where = path if path is not None else run.path
    table = run.table
    for col in ("t_ns", "t"):
        if col not in table.columns:
            raise SchemaError(f"column {col!r} is missing", path=where)
    t_ns = table["t_ns"].to_numpy()
    if t_ns.dtype != np.int64:
        raise SchemaError(f"column 't_ns' must be int64, got {t_ns.dtype}", path=where)
    if len(t_ns) == 0:
        raise SchemaError("the Run has no samples", path=where)
    _check_increasing(t_ns, where)
    joints = run.joints
    _check_joints(list(table.columns), joints, where)
    for name in table.columns:
        declared = run.meta.units.get(name)
        if declared is None:
            raise SchemaError(f"column {name!r} has no declared unit", path=where)
        _check_unit(name, declared, joints, where)
        if name in TIME_COLUMNS or name in run.meta.nonfinite:
            continue
        values = table[name].to_numpy()
        if values.dtype.kind not in "fiub":
            raise SchemaError(f"column {name!r} is not numeric ({values.dtype})", path=where)
        if values.dtype.kind == "f":
            nonfinite = np.flatnonzero(~np.isfinite(values))
            if nonfinite.size:
                i = int(nonfinite[0])
                raise SchemaError(
                    f"column {name!r}: non-finite value {values[i]} at row {i} (t={table['t'].iloc[i]:.4f} s) "
                    "and the column is not flagged in metadata 'nonfinite'",
                    path=where,
                )
