"""Run metadata: the dataclasses stored as JSON under the Parquet key ``rina_logs``, and their type checks."""

from __future__ import annotations

import dataclasses
import json
import types
import typing
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, TypeVar, Union

from rina_logs._version import __version__
from rina_logs.errors import SchemaError
from rina_logs.run.schema import JOINT_NAMES, SCHEMA_VERSION, JSONValue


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
