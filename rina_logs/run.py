"""The canonical Run: column names, metadata types and atomic Parquet read/write.

A Run is one Parquet file (zstd) whose columns are flat and named
``<group>_<field>[_<joint|leg|axis>]`` and whose metadata is JSON under the Parquet
key ``rina_logs``. Every stage reads a Run and writes a new one; nothing is modified
in place. This module is the only place that knows the layout.
"""

from __future__ import annotations

import base64
import contextlib
import dataclasses
import glob
import hashlib
import json
import os
import re
import shutil
import tempfile
import types
import typing
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, TypeVar, Union

import numpy as np
import numpy.typing as npt
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from rina_logs import __version__
from rina_logs.errors import OutputExists, SchemaError

SCHEMA_VERSION = 1
PARQUET_META_KEY = b"rina_logs"

JOINT_NAMES: tuple[str, ...] = (
    "FR_hip", "FR_thigh", "FR_calf",
    "FL_hip", "FL_thigh", "FL_calf",
    "RR_hip", "RR_thigh", "RR_calf",
    "RL_hip", "RL_thigh", "RL_calf",
)  # fmt: skip
LEGS: tuple[str, ...] = ("FR", "FL", "RR", "RL")
XYZ: tuple[str, ...] = ("x", "y", "z")
WXYZ: tuple[str, ...] = ("w", "x", "y", "z")
CMD_FIELDS: tuple[str, ...] = ("vx", "vy", "vz", "wx", "wy", "wz")
WRENCH: tuple[str, ...] = ("fx", "fy", "fz", "mx", "my", "mz")

FloatArray = npt.NDArray[np.float64]
JSONValue = Union[str, int, float, bool, None, list["JSONValue"], dict[str, "JSONValue"]]  # noqa: UP007


def model_joint_name(joint: str) -> str:
    """Return the model's joint name (``FR_hip`` -> ``FR_hip_joint``)."""
    return f"{joint}_joint"


# --- column groups -------------------------------------------------------------------
# (group prefix, unit, suffixes, description). A column is `<prefix>_<suffix>`.
# Joint groups take the Run's joint names as suffixes.
JOINT = "<joint>"


@dataclass(frozen=True)
class ColumnGroup:
    """A family of columns sharing a prefix and a unit."""

    prefix: str
    unit: str
    suffixes: tuple[str, ...] | str
    description: str

    def columns(self, joints: Sequence[str] = JOINT_NAMES) -> list[str]:
        """Return the column names of this group for the given joints."""
        suffixes = tuple(joints) if self.suffixes == JOINT else self.suffixes
        return [f"{self.prefix}_{s}" for s in suffixes]


COLUMN_GROUPS: tuple[ColumnGroup, ...] = (
    # joints, raw
    ColumnGroup("q", "rad", JOINT, "joint position"),
    ColumnGroup("dq", "rad/s", JOINT, "joint velocity"),
    ColumnGroup("ddq", "rad/s^2", JOINT, "joint acceleration"),
    ColumnGroup("tau_meas", "N*m", JOINT, "measured joint torque (motor estimate)"),
    ColumnGroup("tau_cmd", "N*m", JOINT, "a_ex: commanded torque as the motor applied it"),
    ColumnGroup("tau_ff", "N*m", JOINT, "feed-forward torque part of the command"),
    ColumnGroup("q_des", "rad", JOINT, "commanded joint position (PD part)"),
    ColumnGroup("dq_des", "rad/s", JOINT, "commanded joint velocity (PD part)"),
    ColumnGroup("kp", "N*m/rad", JOINT, "commanded position gain"),
    ColumnGroup("kd", "N*m*s/rad", JOINT, "commanded velocity gain"),
    ColumnGroup(
        "f_cart",
        "N",
        tuple(f"{leg}_{a}" for leg in LEGS for a in XYZ),
        "commanded foot force f_ff + Kp_cart (p_des - p) + Kd_cart (v_des - v), leg frame (Cheetah LCM)",
    ),
    ColumnGroup("tau_cart", "N*m", JOINT, "joint torque of the commanded foot force, J^T f_cart (part of a_ex)"),
    # IMU (body frame; acc is specific force, +9.81 on z at rest)
    ColumnGroup("imu_quat", "1", WXYZ, "IMU orientation, world from base, (w, x, y, z)"),
    ColumnGroup("imu_gyro", "rad/s", XYZ, "IMU angular velocity, base frame"),
    ColumnGroup("imu_acc", "m/s^2", XYZ, "IMU specific force, base frame"),
    # expected behaviour b_ex (commanded body-frame twist)
    ColumnGroup("cmd", "m/s|rad/s", CMD_FIELDS, "b_ex: commanded base twist, base frame"),
    # foot sensors
    ColumnGroup("foot_force", "N", LEGS, "measured foot contact force (normal)"),
    # ground truth (twin or motion capture)
    ColumnGroup("gt_pos", "m", XYZ, "ground-truth base position, world"),
    ColumnGroup("gt_quat", "1", WXYZ, "ground-truth base orientation (w, x, y, z)"),
    ColumnGroup("gt_linvel", "m/s", XYZ, "ground-truth base linear velocity, world"),
    ColumnGroup("gt_angvel", "rad/s", XYZ, "ground-truth base angular velocity, base frame"),
    ColumnGroup("gt_contact", "1", LEGS, "ground-truth contact flag (0/1)"),
    ColumnGroup("gt_force", "N", LEGS, "ground-truth normal contact force"),
    # estimation stage
    ColumnGroup("est_pos", "m", XYZ, "estimated base position, world (smoothed)"),
    ColumnGroup("est_linvel", "m/s", XYZ, "estimated base linear velocity, world (smoothed)"),
    ColumnGroup("est_linvel_causal", "m/s", XYZ, "causal Kalman filter base velocity, world"),
    ColumnGroup("est_quat", "1", WXYZ, "estimated base orientation (w, x, y, z)"),
    ColumnGroup("est_angvel", "rad/s", XYZ, "estimated base angular velocity, base frame"),
    ColumnGroup("est_linacc", "m/s^2", XYZ, "estimated base linear acceleration, world"),
    ColumnGroup("est_angacc", "rad/s^2", XYZ, "estimated base angular acceleration, base frame"),
    ColumnGroup("contact", "1", LEGS, "estimated contact flag (0/1)"),
    # dynamics stage
    ColumnGroup("a_act", "N*m", JOINT, "a_act: joint torque the measured motion needed"),
    ColumnGroup("res", "N*m", JOINT, "y = a_act - a_ex"),
    ColumnGroup("rfree", "N*m", JOINT, "contact-free residual r, joint rows"),
    ColumnGroup("rfree_base", "N|N*m", WRENCH, "contact-free residual r, base rows"),
    ColumnGroup("fhat_FR", "N", XYZ, "estimated stance force, FR foot, world"),
    ColumnGroup("fhat_FL", "N", XYZ, "estimated stance force, FL foot, world"),
    ColumnGroup("fhat_RR", "N", XYZ, "estimated stance force, RR foot, world"),
    ColumnGroup("fhat_RL", "N", XYZ, "estimated stance force, RL foot, world"),
    # replay stage
    ColumnGroup("yhat", "N*m", JOINT, "predicted residual (compensation)"),
    ColumnGroup("a_rina", "N*m", JOINT, "compensated command a_ex - yhat"),
)
TIME_COLUMNS: dict[str, str] = {"t_ns": "ns", "t": "s"}


def group(prefix: str) -> ColumnGroup:
    """Return the column group with this prefix."""
    for g in COLUMN_GROUPS:
        if g.prefix == prefix:
            return g
    known = ", ".join(g.prefix for g in COLUMN_GROUPS)
    raise SchemaError(f"unknown column group {prefix!r}; known: {known}")


def columns(prefix: str, joints: Sequence[str] = JOINT_NAMES) -> list[str]:
    """Return the column names of group ``prefix`` (``columns('q')`` -> ``q_FR_hip``…)."""
    return group(prefix).columns(joints)


def schema_unit(column: str, joints: Sequence[str] = JOINT_NAMES) -> str | None:
    """Return the schema's unit for a column name, or None for a column it does not know."""
    return schema_units(joints).get(column)


def schema_units(joints: Sequence[str] = JOINT_NAMES) -> dict[str, str]:
    """Return the schema's unit of every column it knows for these joints (the longest matching prefix wins)."""
    units: dict[str, str] = {}
    for g in sorted(COLUMN_GROUPS, key=lambda g: len(g.prefix)):  # (prefixes of one length never share a column)
        units.update(dict.fromkeys(g.columns(joints), g.unit))
    units.update(TIME_COLUMNS)
    return units


# --- metadata ------------------------------------------------------------------------


@dataclass
class RobotInfo:
    """Which robot model the Run refers to."""

    name: str = "go1"
    model_path: str = ""
    model_sha256: str = ""
    joint_names: list[str] = field(default_factory=lambda: list(JOINT_NAMES))


@dataclass
class SourceInfo:
    """One input file that went into the Run."""

    path: str
    sha256: str
    format: str
    topics: list[str] = field(default_factory=list)
    message_counts: dict[str, int] = field(default_factory=dict)


@dataclass
class PayloadInfo:
    """The payload the log declares; ``label == 'undeclared'`` when it declares none."""

    label: str = "undeclared"
    mass_kg: float | None = None
    offset_m: list[float] | None = None  # base frame, from the trunk origin

    @property
    def declared(self) -> bool:
        """Return whether the log declares its payload."""
        return self.label != "undeclared"


@dataclass
class GapInfo:
    """A stretch where a topic had no messages for longer than the gap threshold."""

    topic: str
    start_t_ns: int
    end_t_ns: int
    missing_samples: int


@dataclass
class TopicStats:
    """Counts for one topic: what arrived and what was wrong with it."""

    topic: str
    count: int
    rate_hz: float = 0.0
    dropped: int = 0
    duplicates: int = 0
    out_of_order: int = 0


@dataclass
class StageInfo:
    """A processing stage that produced this Run, with every parameter it used."""

    name: str
    params: dict[str, JSONValue] = field(default_factory=dict)
    version: str = __version__
    created_utc: str = field(default_factory=lambda: datetime.now(UTC).isoformat(timespec="seconds"))


@dataclass
class EffectInfo:
    """An effect applied to the plant (twin ground truth), e.g. friction on one leg."""

    name: str
    params: dict[str, JSONValue] = field(default_factory=dict)


@dataclass
class RunMeta:
    """Everything a Run says about itself besides its columns."""

    schema_version: int = SCHEMA_VERSION
    robot: RobotInfo = field(default_factory=RobotInfo)
    sources: list[SourceInfo] = field(default_factory=list)
    topic_map: dict[str, JSONValue] = field(default_factory=dict)
    payload: PayloadInfo = field(default_factory=PayloadInfo)
    terrain: str | None = None
    sample_rate_hz: float = 0.0
    gaps: list[GapInfo] = field(default_factory=list)
    topic_stats: list[TopicStats] = field(default_factory=list)
    stages: list[StageInfo] = field(default_factory=list)
    units: dict[str, str] = field(default_factory=dict)
    nonfinite: dict[str, int] = field(default_factory=dict)  # flagged columns -> count
    effects: list[EffectInfo] = field(default_factory=list)  # ground truth, twin only
    notes: list[str] = field(default_factory=list)

    def to_json(self) -> str:
        """Return the metadata as a JSON string."""
        return json.dumps(dataclasses.asdict(self), sort_keys=True)

    @classmethod
    def from_json(cls, text: str | bytes, *, path: str | Path | None = None) -> RunMeta:
        """Parse metadata JSON; unknown keys are an error naming the key."""
        try:
            raw = json.loads(text)
        except (ValueError, RecursionError) as err:  # JSONDecodeError, bytes that are not UTF-8, absurd nesting
            raise SchemaError(f"metadata under key 'rina_logs' is not JSON: {err}", path=path) from err
        return _from_dict(cls, raw, "metadata", path)

    def stage(self, name: str) -> StageInfo | None:
        """Return the last stage with this name, or None."""
        for s in reversed(self.stages):
            if s.name == name:
                return s
        return None


T = TypeVar("T")


def _from_dict(cls: type[T], raw: Any, where: str, path: str | Path | None) -> T:
    if not isinstance(raw, dict):
        raise SchemaError(f"{where}: expected an object, got {type(raw).__name__}", path=path)
    fields = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    unknown = sorted(set(raw) - set(fields))
    if unknown:
        raise SchemaError(f"{where}: unknown key(s) {unknown}", path=path)
    nested: dict[str, type[Any]] = {
        "robot": RobotInfo, "payload": PayloadInfo,
    }  # fmt: skip
    nested_lists: dict[str, type[Any]] = {
        "sources": SourceInfo, "gaps": GapInfo, "topic_stats": TopicStats,
        "stages": StageInfo, "effects": EffectInfo,
    }  # fmt: skip
    kwargs: dict[str, Any] = {}
    hints = _field_hints(cls)
    for key, value in raw.items():
        if not (cls is RunMeta and (key in nested or key in nested_lists)):
            _check_json_type(value, hints[key], f"{where}.{key}", path)
        if cls is RunMeta and key in nested:
            kwargs[key] = _from_dict(nested[key], value, f"{where}.{key}", path)
        elif cls is RunMeta and key in nested_lists:
            if not isinstance(value, list):
                raise SchemaError(f"{where}.{key}: expected a list", path=path)
            kwargs[key] = [_from_dict(nested_lists[key], v, f"{where}.{key}[{i}]", path) for i, v in enumerate(value)]
        else:
            kwargs[key] = value
    try:
        return cls(**kwargs)
    except TypeError as err:
        raise SchemaError(f"{where}: {err}", path=path) from err


_HINTS: dict[type[Any], dict[str, Any]] = {}
_MAX_JSON_DEPTH = 32


def _field_hints(cls: type[Any]) -> dict[str, Any]:
    """Return the resolved type of each field of a metadata dataclass (cached)."""
    found = _HINTS.get(cls)
    if found is None:
        found = _HINTS[cls] = typing.get_type_hints(cls)
    return found


def _type_name(hint: Any) -> str:
    if hint is JSONValue:
        return "a JSON value"
    return str(hint).replace("typing.", "") if typing.get_origin(hint) else getattr(hint, "__name__", str(hint))


def _check_json_type(value: Any, hint: Any, where: str, path: str | Path | None, depth: int = 0) -> None:
    """Raise SchemaError naming the key and the value when ``value`` does not have the declared type ``hint``.

    Checked once at read time so that every stage can trust ``meta.sample_rate_hz`` is a finite float and
    so on, instead of each command failing on its own with a TypeError far from the cause.
    """
    if depth > _MAX_JSON_DEPTH:
        raise SchemaError(f"{where}: nested deeper than {_MAX_JSON_DEPTH} levels", path=path)
    ok: bool
    if hint is JSONValue or hint is Any:
        ok = True
        if isinstance(value, dict):
            for k, v in value.items():
                _check_json_type(v, JSONValue, f"{where}.{k}", path, depth + 1)
        elif isinstance(value, list):
            for i, v in enumerate(value):
                _check_json_type(v, JSONValue, f"{where}[{i}]", path, depth + 1)
    elif hint is float:
        ok = isinstance(value, (int, float)) and not isinstance(value, bool)  # NaN allowed: a rate may be unknown
    elif hint is int:
        ok = isinstance(value, int) and not isinstance(value, bool)
    elif hint is str or hint is bool:
        ok = isinstance(value, hint)
    elif typing.get_origin(hint) in (Union, types.UnionType):
        options = typing.get_args(hint)
        if value is None:
            ok = type(None) in options
        else:
            inner = [o for o in options if o is not type(None)]
            if len(inner) == 1:
                _check_json_type(value, inner[0], where, path, depth)
                return
            ok = True
    elif typing.get_origin(hint) is list:
        ok = isinstance(value, list)
        if ok:
            (item,) = typing.get_args(hint)
            for i, v in enumerate(value):
                _check_json_type(v, item, f"{where}[{i}]", path, depth + 1)
    elif typing.get_origin(hint) is dict:
        ok = isinstance(value, dict)
        if ok:
            _, item = typing.get_args(hint)
            for k, v in value.items():
                _check_json_type(v, item, f"{where}.{k}", path, depth + 1)
    else:
        ok = True
    if not ok:
        shown = repr(value)
        shown = shown if len(shown) <= 60 else shown[:57] + "..."
        raise SchemaError(f"{where} = {shown} is not {_type_name(hint)}", path=path)


def check_json_fields(cls: type[Any], raw: Any, where: str, path: str | Path | None = None) -> None:
    """Raise SchemaError naming the key and value where ``raw`` does not match dataclass ``cls``'s field types."""
    if not isinstance(raw, dict):
        raise SchemaError(f"{where}: expected an object, got {type(raw).__name__}", path=path)
    hints = _field_hints(cls)
    for key, value in raw.items():
        if key in hints:
            _check_json_type(value, hints[key], f"{where}.{key}", path)


# --- the Run -------------------------------------------------------------------------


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


# --- validation ----------------------------------------------------------------------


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


# --- I/O -----------------------------------------------------------------------------


def sha256_file(path: str | Path, chunk: int = 1 << 20) -> str:
    """Return the hex sha256 of a file, read in chunks."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        while block := fh.read(chunk):
            h.update(block)
    return h.hexdigest()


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


_LEGACY_TEMP_AGE_S = 3600.0  # temp names without a writer pid (older versions): removed once this old


def temp_prefix(target: Path, kind: str = "") -> str:
    """Return the name prefix of this process's temp files for ``target``: hidden, beside it, with our pid.

    The pid lets the next writer of the same target tell a dead writer's leftovers (SIGKILL, power loss)
    from a live one's and remove them (``clean_stale_temps``).
    """
    return f".{target.name}.{kind}{os.getpid()}-"


def _pid_alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError, OSError):
        return True  # someone else's live process (or an odd pid): leave its files alone
    return True


def clean_stale_temps(target: Path) -> list[Path]:
    """Return the temp files and spill folders of dead writers of ``target`` that were removed beside it."""
    folder = target.parent
    if not folder.is_dir():
        return []
    name = re.escape(target.name)
    with_pid = re.compile(rf"\.{name}\.(?:spill-)?(\d+)-[^/]*")
    legacy = re.compile(rf"\.{name}\.(?:spill-[A-Za-z0-9_]+|[A-Za-z0-9_]+\.tmp)")
    removed: list[Path] = []
    now = datetime.now(UTC).timestamp()
    for entry in folder.glob(f".{glob.escape(target.name)}.*"):
        m = with_pid.fullmatch(entry.name)
        try:
            stale = (
                (not _pid_alive(int(m.group(1))))
                if m
                else bool(legacy.fullmatch(entry.name) and now - entry.lstat().st_mtime > _LEGACY_TEMP_AGE_S)
            )
            if not stale:
                continue
            if entry.is_dir() and not entry.is_symlink():
                shutil.rmtree(entry)
            else:
                entry.unlink()
        except OSError:
            continue  # gone meanwhile, or not ours to remove: never fail a write over a leftover
        removed.append(entry)
    return removed


def atomic_write(
    path: str | Path, write: Callable[[Path], object], *, inputs: Iterable[str | Path] = (), overwrite: bool = True
) -> Path:
    """Return ``path`` after ``write(tmp)`` filled a temp file beside it that was then renamed onto it."""
    target = Path(path)
    _check_target(target, inputs, overwrite)
    target.parent.mkdir(parents=True, exist_ok=True)
    clean_stale_temps(target)
    fd, name = tempfile.mkstemp(prefix=temp_prefix(target), suffix=".tmp", dir=target.parent)
    os.close(fd)
    tmp = Path(name)
    try:
        write(tmp)
        os.chmod(tmp, _umask_mode())
        os.replace(tmp, target)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return target


def atomic_write_bytes(
    path: str | Path, data: bytes, *, inputs: Iterable[str | Path] = (), overwrite: bool = True
) -> Path:
    """Write bytes to ``path`` atomically (temp file in the same folder, then rename)."""
    return atomic_write(path, lambda tmp: tmp.write_bytes(data), inputs=inputs, overwrite=overwrite)


def _umask_mode() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


def _check_target(target: Path, inputs: Iterable[str | Path], overwrite: bool) -> None:
    resolved = target.resolve()
    for inp in inputs:
        if Path(inp).resolve() == resolved:
            raise OutputExists("refusing to overwrite an input file", path=target, replaceable=False)
    if target.exists() and not overwrite:
        raise OutputExists(path=target)


def write_run(run: Run, path: str | Path, *, inputs: Iterable[str | Path] = (), overwrite: bool = False) -> Path:
    """Validate and write a Run atomically; never overwrites an input, nor an output unless asked."""
    target = Path(path)
    inputs = list(inputs) + ([run.path] if run.path is not None else [])
    _check_target(target, inputs, overwrite)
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
        _check_target(self.target, list(inputs), overwrite)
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
            os.chmod(self._tmp, _umask_mode())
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
