"""The canonical Run: column names, metadata types and atomic Parquet read/write.

A Run is one Parquet file (zstd) whose columns are flat and named
``<group>_<field>[_<joint|leg|axis>]`` and whose metadata is JSON under the Parquet
key ``rina_logs``. Every stage reads a Run and writes a new one; nothing is modified
in place. This package is the only place that knows the layout:

- :mod:`~rina_logs.run.schema`: column groups, units, ``JSONValue``;
- :mod:`~rina_logs.run.metadata`: ``RunMeta`` and its parts, with their JSON type checks;
- :mod:`~rina_logs.run.core`: the ``Run`` and ``make_run``;
- :mod:`~rina_logs.run.validation`: ``validate``;
- :mod:`~rina_logs.run.io`: ``read_run``, ``write_run``, ``RunWriter``.

Every name stays importable from ``rina_logs.run``; those of ``core``, ``io`` and ``validation`` (pandas,
pyarrow) are imported on first use. The Go1 joint names live with the robot
(:mod:`rina_logs.robots.go1.joints`) and the file helpers in :mod:`rina_logs.files`; they are re-exported
here for code written against the single-module ``run.py``.
"""

from typing import TYPE_CHECKING, Any

from rina_logs.files import (
    atomic_write,
    atomic_write_bytes,
    clean_stale_temps,
    sha256_file,
    temp_prefix,
)
from rina_logs.run.metadata import (
    EffectInfo,
    GapInfo,
    PayloadInfo,
    RobotInfo,
    RunMeta,
    SourceInfo,
    StageInfo,
    TopicStats,
    check_json_fields,
)
from rina_logs.run.schema import (
    CMD_FIELDS,
    COLUMN_GROUPS,
    JOINT,
    JOINT_NAMES,
    LEGS,
    PARQUET_META_KEY,
    SCHEMA_VERSION,
    TIME_COLUMNS,
    WRENCH,
    WXYZ,
    XYZ,
    ColumnGroup,
    FloatArray,
    JSONValue,
    columns,
    group,
    model_joint_name,
    schema_unit,
    schema_units,
)

if TYPE_CHECKING:
    from rina_logs.run.core import Run, make_run
    from rina_logs.run.io import RunWriter, read_run, run_filename, write_run
    from rina_logs.run.validation import validate

# The names whose modules need pandas / pyarrow, resolved on first use (PEP 562): code that only needs the
# column names and metadata types (the twin, the robot models, the importers' schemas) starts without them.
_LAZY: dict[str, str] = {
    "Run": "rina_logs.run.core",
    "make_run": "rina_logs.run.core",
    "RunWriter": "rina_logs.run.io",
    "read_run": "rina_logs.run.io",
    "run_filename": "rina_logs.run.io",
    "write_run": "rina_logs.run.io",
    "validate": "rina_logs.run.validation",
}


def __getattr__(name: str) -> Any:
    """Return the lazily imported public name ``name`` (its module is imported on first access)."""
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


__all__ = [
    "CMD_FIELDS",
    "COLUMN_GROUPS",
    "JOINT",
    "JOINT_NAMES",
    "LEGS",
    "PARQUET_META_KEY",
    "SCHEMA_VERSION",
    "TIME_COLUMNS",
    "WRENCH",
    "WXYZ",
    "XYZ",
    "ColumnGroup",
    "EffectInfo",
    "FloatArray",
    "GapInfo",
    "JSONValue",
    "PayloadInfo",
    "RobotInfo",
    "Run",
    "RunMeta",
    "RunWriter",
    "SourceInfo",
    "StageInfo",
    "TopicStats",
    "atomic_write",
    "atomic_write_bytes",
    "check_json_fields",
    "clean_stale_temps",
    "columns",
    "group",
    "make_run",
    "model_joint_name",
    "read_run",
    "run_filename",
    "schema_unit",
    "schema_units",
    "sha256_file",
    "temp_prefix",
    "validate",
    "write_run",
]
