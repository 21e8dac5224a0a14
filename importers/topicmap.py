"""Topic maps: which topic and field of a log feeds which Run column group (TOML, validated on load).

A topic map is what a preset is made of, and what a user writes for any other layout
(see README.md, section "Topic maps"). Parsed once into frozen dataclasses; every bad value is a
ConfigError naming the key and the value.
"""

from __future__ import annotations

import tomllib
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from rina_logs.errors import ConfigError
from rina_logs.importers.align import INTERP_KINDS
from rina_logs.run import COLUMN_GROUPS, JOINT, JOINT_NAMES, JSONValue

GROUPS: dict[str, int | None] = {
    g.prefix: (None if g.suffixes == JOINT else len(g.suffixes)) for g in COLUMN_GROUPS
}  # prefix -> column count (None: one per joint)
HOLD_GROUPS = frozenset({"tau_cmd", "tau_ff", "q_des", "dq_des", "kp", "kd", "f_cart", "cmd"})
SLERP_GROUPS = frozenset({"imu_quat", "gt_quat", "est_quat"})
TOPIC_KEYS = frozenset({"topic", "stamp", "names", "joints", "interp", "optional", "frame", "scale"})
STAMPS = ("header", "log")
MAX_MAP_BYTES = 1 << 20  # a hand-written map is a few KiB


def default_interp(group: str) -> str:
    """Return how a group is resampled unless the map says otherwise."""
    if group in HOLD_GROUPS:
        return "hold"
    return "slerp" if group in SLERP_GROUPS else "linear"


@dataclass(frozen=True)
class TopicSpec:
    """One topic of the log and the column groups its fields fill."""

    label: str
    topic: str
    fields: dict[str, str | list[str]]  # group prefix -> one array path, or one path per column
    stamp: str = "header"  # "header": header.stamp when the message has one, else log time; "log": log time
    names: str | None = None  # path of the joint-name list: joints are mapped by name
    joints: list[str] | None = None  # positional joint order when the message has no names
    interp: dict[str, str] = field(default_factory=dict)  # group -> linear | slerp | hold
    optional: bool = False
    frame: str = "world"  # "child": gt_linvel is in the base frame and is rotated to world by gt_quat
    scale: dict[str, float] = field(default_factory=dict)  # group -> factor (e.g. unit conversion)

    def kind(self, group: str) -> str:
        """Return the interpolation used for ``group``."""
        return self.interp.get(group, default_interp(group))


@dataclass(frozen=True)
class CsvSpec:
    """How to read a CSV: where time is and in which unit, header or not."""

    time: str | int = "t_ns"
    time_unit: str = "ns"
    header: bool = True
    delimiter: str = ","


@dataclass(frozen=True)
class TopicMap:
    """A complete mapping from a log layout to Run columns."""

    name: str
    clock: str  # label of the topic whose stamps become the Run's clock
    topics: list[TopicSpec]
    metadata_topic: str | None = None
    csv: CsvSpec | None = None
    msg_dirs: list[str] = field(default_factory=list)  # folders of bundled .msg files (presets)

    def to_json(self) -> dict[str, JSONValue]:
        """Return the map as plain JSON (stored in RunMeta.topic_map)."""
        out: dict[str, JSONValue] = asdict(self)
        return out

    def spec(self, label: str) -> TopicSpec:
        """Return the topic spec with this label."""
        for t in self.topics:
            if t.label == label:
                return t
        raise ConfigError(f"topic map {self.name!r} has no topic labelled {label!r}")


def load_topic_map(path: str | Path) -> TopicMap:
    """Read and validate a TOML topic map file."""
    p = Path(path)
    try:
        if not p.is_file():
            raise ConfigError("topic map is not a regular file" if p.exists() else "no such topic map", path=p)
        with open(p, "rb") as fh:
            data = fh.read(MAX_MAP_BYTES + 1)
        if len(data) > MAX_MAP_BYTES:
            raise ConfigError(f"topic map is larger than {MAX_MAP_BYTES} bytes", path=p)
        raw = tomllib.loads(data.decode("utf-8-sig"))
    except OSError as err:
        raise ConfigError(f"cannot read topic map: {err.strerror}", path=p) from err
    except (tomllib.TOMLDecodeError, UnicodeDecodeError, RecursionError) as err:
        first = (str(err).splitlines() or [type(err).__name__])[0]
        raise ConfigError(f"topic map is not valid TOML: {first}", path=p) from err
    tmap = parse_topic_map(raw, where=str(p))
    # type folders named in the map are relative to the map file, not to where the command runs
    dirs = [d if d == "<bundled>" or Path(d).is_absolute() else str(p.parent / d) for d in tmap.msg_dirs]
    return TopicMap(**{**tmap.__dict__, "msg_dirs": dirs}) if dirs != tmap.msg_dirs else tmap


def parse_topic_map(raw: dict[str, Any], *, where: str = "topic map") -> TopicMap:
    """Return the TopicMap a TOML-shaped dict describes; ConfigError names the bad key and value."""
    known = {"name", "clock", "topics", "metadata_topic", "csv", "msg_dirs"}
    unknown = sorted(set(raw) - known)
    if unknown:
        raise ConfigError(f"{where}: unknown key(s) {unknown}; known: {sorted(known)}")
    topics_raw = raw.get("topics")
    if not isinstance(topics_raw, dict) or not topics_raw:
        raise ConfigError(f"{where}: needs a [topics.<label>] table for at least one topic")
    is_csv = raw.get("csv") is not None
    topics = [_parse_topic(label, spec, where, is_csv) for label, spec in topics_raw.items()]
    clock = raw.get("clock", topics[0].label)
    if clock not in topics_raw:
        raise ConfigError(f"{where}: clock = {clock!r} is not one of the topic labels {list(topics_raw)}")
    if "q" not in topics_raw[clock]:
        raise ConfigError(f"{where}: the clock topic {clock!r} must map q (joint positions)")
    csv = raw.get("csv")
    csv_spec = None
    if csv is not None:
        if not isinstance(csv, dict):
            raise ConfigError(f"{where}: csv must be a table")
        bad = sorted(set(csv) - {"time", "time_unit", "header", "delimiter"})
        if bad:
            raise ConfigError(f"{where}: csv has unknown key(s) {bad}")
        unit = csv.get("time_unit", "ns")
        if unit not in ("s", "ms", "us", "ns"):
            raise ConfigError(f"{where}: csv.time_unit = {unit!r}; use s, ms, us or ns")
        csv_spec = CsvSpec(
            time=csv.get("time", "t_ns"),
            time_unit=unit,
            header=bool(csv.get("header", True)),
            delimiter=str(csv.get("delimiter", ",")),
        )
    return TopicMap(
        name=str(raw.get("name", where)),
        clock=clock,
        topics=topics,
        metadata_topic=raw.get("metadata_topic"),
        csv=csv_spec,
        msg_dirs=list(raw.get("msg_dirs", [])),
    )


def _parse_topic(label: str, spec: Any, where: str, is_csv: bool) -> TopicSpec:
    ctx = f"{where}: topics.{label}"
    if not isinstance(spec, dict):
        raise ConfigError(f"{ctx} must be a table")
    topic = spec.get("topic", "" if is_csv else None)  # a CSV file is one table: no topic names
    if not isinstance(topic, str):
        raise ConfigError(f"{ctx}.topic is missing (the topic name in the log)")
    fields: dict[str, str | list[str]] = {}
    interp: dict[str, str] = {}
    for key, value in spec.items():
        if key in TOPIC_KEYS:
            continue
        if key not in GROUPS:
            raise ConfigError(
                f"{ctx}: {key!r} is neither a column group nor a topic key; groups: "
                f"{', '.join(GROUPS)}; keys: {', '.join(sorted(TOPIC_KEYS))}"
            )
        if isinstance(value, str) or (isinstance(value, list) and all(isinstance(v, (str, int)) for v in value)):
            fields[key] = value if isinstance(value, str) else [str(v) for v in value]
        else:
            raise ConfigError(f"{ctx}.{key} = {value!r}: give a field path or a list of paths")
        width = GROUPS[key]
        if isinstance(value, list) and width is not None and len(value) != width:
            raise ConfigError(f"{ctx}.{key} lists {len(value)} fields; group {key!r} has {width} columns")
        if isinstance(value, list) and width is None and len(value) != len(JOINT_NAMES):
            raise ConfigError(f"{ctx}.{key} lists {len(value)} fields; a joint group needs {len(JOINT_NAMES)}")
    if not fields:
        raise ConfigError(f"{ctx} maps no column group")
    raw_interp = spec.get("interp", {})
    if isinstance(raw_interp, str):
        raw_interp = dict.fromkeys(fields, raw_interp)
    if not isinstance(raw_interp, dict):
        raise ConfigError(f"{ctx}.interp must be a string or a table group -> kind")
    for g, kind in raw_interp.items():
        if kind not in INTERP_KINDS:
            raise ConfigError(f"{ctx}.interp.{g} = {kind!r}; use one of {INTERP_KINDS}")
        interp[g] = kind
    stamp = spec.get("stamp", "header")
    if stamp not in STAMPS:
        raise ConfigError(f"{ctx}.stamp = {stamp!r}; use one of {STAMPS}")
    joints = spec.get("joints")
    if joints is not None:
        short = [str(j).removesuffix("_joint") for j in joints]
        if sorted(short) != sorted(JOINT_NAMES):
            raise ConfigError(f"{ctx}.joints = {joints!r} must name each of {list(JOINT_NAMES)} once")
        joints = short
    frame = spec.get("frame", "world")
    if frame not in ("world", "child"):
        raise ConfigError(f"{ctx}.frame = {frame!r}; use 'world' or 'child'")
    scale = spec.get("scale", {})
    if not isinstance(scale, dict) or not all(isinstance(v, (int, float)) for v in scale.values()):
        raise ConfigError(f"{ctx}.scale must be a table group -> number")
    return TopicSpec(
        label=label,
        topic=topic,
        fields=fields,
        stamp=stamp,
        names=spec.get("names"),
        joints=joints,
        interp=interp,
        optional=bool(spec.get("optional", False)),
        frame=frame,
        scale={k: float(v) for k, v in scale.items()},
    )
