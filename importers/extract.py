"""Turn a stream of decoded messages into per-topic arrays, as a topic map asks (one pass, bounded buffers).

Field paths are compiled once per topic: ``a.b.c`` is an attribute (or dict key) chain and
``motorState[].q`` maps the rest of the path over a sequence. Each message costs one C-level
getter call per mapped group and one list append; every CHUNK rows the lists are packed into
float64 blocks, so memory holds at most CHUNK rows as Python objects per group.
"""

from __future__ import annotations

import json
import operator
from collections.abc import Callable, Iterable
from typing import Any

import numpy as np

from rina_logs.errors import CorruptLog, MissingField
from rina_logs.importers.base import IntArray, Series
from rina_logs.importers.topicmap import GROUPS, TopicMap, TopicSpec
from rina_logs.run import JOINT_NAMES, JSONValue

Getter = Callable[[Any], Any]
CHUNK = 4096  # rows collected as Python objects before they are packed into one numpy block


def chunk_rows() -> int:
    """Return the packing threshold (a function so that tests can shrink it)."""
    return CHUNK


def compile_path(path: str, *, dicts: bool = False) -> Getter:
    """Return a function reading ``path`` from a message: attribute chains (C-level attrgetter) or dict keys."""
    if "[]" in path:
        head, rest = path.split("[]", 1)
        get_head = compile_path(head, dicts=dicts)
        rest = rest.lstrip(".")
        if not rest:
            return get_head
        get_rest = compile_path(rest, dicts=dicts)
        return lambda m: [get_rest(e) for e in get_head(m)]
    if not dicts:
        return operator.attrgetter(path)
    parts = tuple(path.split("."))

    def get(m: Any) -> Any:
        for p in parts:
            m = m[p]
        return m

    return get


def compile_paths(paths: list[str], *, dicts: bool = False) -> Getter:
    """Return a function reading several paths at once as a tuple."""
    if not dicts and not any("[]" in p for p in paths):
        return operator.attrgetter(*paths)
    getters = [compile_path(p, dicts=dicts) for p in paths]
    return lambda m: tuple(g(m) for g in getters)


def field_names(msg: Any) -> list[str]:
    """Return the top-level field names of a decoded message (for error messages)."""
    if isinstance(msg, dict):
        return sorted(msg)
    fields = getattr(msg, "__dataclass_fields__", None)
    if fields is not None:
        return [f for f in fields if f != "__msgtype__"]
    descriptor = getattr(msg, "DESCRIPTOR", None)
    if descriptor is not None:
        return [f.name for f in descriptor.fields]
    return sorted(n for n in dir(msg) if not n.startswith("_"))


class _Column:
    """Rows of one group: appended as Python objects, packed into float64 blocks every CHUNK rows."""

    def __init__(self, topic: str, path: str | list[str], group: str) -> None:
        self.topic, self.path, self.group = topic, path, group
        self.rows: list[Any] = []
        self.blocks: list[np.ndarray] = []

    def pack(self) -> None:
        if not self.rows:
            return
        try:
            block = np.array(self.rows, dtype=np.float64)
        except (ValueError, TypeError) as err:
            sizes = sorted({np.size(r) for r in self.rows})
            raise MissingField(f"topic {self.topic!r}: field {self.path!r} does not give one number per column "
                               f"(sizes {sizes[:5]}): {err}") from err  # fmt: skip
        if block.ndim == 1:
            block = block[:, None]
        self.blocks.append(block)
        self.rows.clear()  # in place: the extractor's plan holds this very list

    def array(self, width: int) -> np.ndarray:
        self.pack()
        if not self.blocks:
            return np.zeros((0, width))
        widths = {b.shape[1] for b in self.blocks}
        if len(widths) > 1:
            raise MissingField(f"topic {self.topic!r}: field {self.path!r} changes length ({sorted(widths)})")
        return np.concatenate(self.blocks) if len(self.blocks) > 1 else self.blocks[0]


def _short(name: str) -> str:
    return str(name).removesuffix("_joint")


class TopicExtractor:
    """Collects one topic spec's stamps and group rows from its messages (compiled at the first message)."""

    def __init__(self, spec: TopicSpec) -> None:
        self.spec = spec
        self.stamps: list[int] = []
        self.stamp_blocks: list[np.ndarray] = []
        self.columns = {g: _Column(spec.topic, path, g) for g, path in spec.fields.items()}
        self.perm_ids: list[int] = []
        self.perms: list[np.ndarray] = []
        self.perm_cache: dict[tuple[str, ...], int] = {}
        self.plan: list[tuple[Getter, Callable[[Any], None]]] | None = None
        self.chunk = chunk_rows()
        self.names: Getter | None = None
        self.stamp_getter: Getter | None = None

    def _compile(self, msg: Any) -> None:
        dicts = isinstance(msg, dict)
        self.plan = []
        for g, path in self.spec.fields.items():
            get = compile_paths(path, dicts=dicts) if isinstance(path, list) else compile_path(path, dicts=dicts)
            self.plan.append((get, self.columns[g].rows.append))
        self.names = compile_path(self.spec.names, dicts=dicts) if self.spec.names else None
        if self.spec.stamp == "header" and _header_stamp(msg) is not None:
            self.stamp_getter = _header_stamp
            if not dicts and hasattr(getattr(msg.header, "stamp", None), "nanosec"):
                sec_nsec = operator.attrgetter("header.stamp.sec", "header.stamp.nanosec")

                def stamp(m: Any) -> int:
                    sec, nsec = sec_nsec(m)
                    return int(sec * 1_000_000_000 + nsec)

                self.stamp_getter = stamp

    def _perm_id(self, names: Iterable[str]) -> int:
        key = tuple(names)
        found = self.perm_cache.get(key)
        if found is not None:
            return found
        short = [_short(n) for n in key]
        missing = [j for j in JOINT_NAMES if j not in short]
        if missing:
            raise MissingField(f"topic {self.spec.topic!r}: joint(s) {missing} missing from field "
                               f"{self.spec.names!r}; the log names {list(key)}")  # fmt: skip
        self.perms.append(np.array([short.index(j) for j in JOINT_NAMES]))
        self.perm_cache[key] = len(self.perms) - 1
        return len(self.perms) - 1

    def add(self, log_t: int, msg: Any) -> None:
        """Append one message's stamp and rows (the hot loop: keep it lean)."""
        plan = self.plan
        if plan is None:
            self._compile(msg)
            plan = self.plan
            assert plan is not None
        try:
            if self.names is not None:
                self.perm_ids.append(self._perm_id(self.names(msg)))
            for get, append in plan:
                append(get(msg))
        except (AttributeError, KeyError, TypeError, IndexError) as err:
            raise MissingField(f"topic {self.spec.topic!r}: cannot read the fields the map names ({err}); "
                               f"the message has fields {field_names(msg)}") from err  # fmt: skip
        stamps = self.stamps
        stamps.append(log_t if self.stamp_getter is None else self.stamp_getter(msg) or log_t)
        if len(stamps) >= self.chunk:
            self._pack()

    def _pack(self) -> None:
        for col in self.columns.values():
            col.pack()
        if self.stamps:
            self.stamp_blocks.append(np.array(self.stamps, dtype=np.int64))
            self.stamps.clear()

    def _joint_block(self, g: str, arr: np.ndarray) -> np.ndarray:
        """Return a joint group in Unitree order: by the per-message names, else by the map's positional order."""
        n = len(JOINT_NAMES)
        if arr.shape[1] == 0:  # the message leaves this field empty (e.g. JointState.position of a command)
            return np.full((len(arr), n), np.nan)
        if self.spec.names is None:
            order = self.spec.joints or list(JOINT_NAMES)
            if arr.shape[1] < n:
                raise MissingField(f"topic {self.spec.topic!r}: field {self.spec.fields[g]!r} has {arr.shape[1]} "
                                   f"values; {n} joints need {n}")  # fmt: skip
            return arr[:, :n][:, [order.index(j) for j in JOINT_NAMES]]
        ids = np.asarray(self.perm_ids, dtype=np.int64)
        table = np.stack(self.perms)  # (distinct orders, 12)
        if int(table.max()) >= arr.shape[1]:
            raise MissingField(f"topic {self.spec.topic!r}: field {self.spec.fields[g]!r} has {arr.shape[1]} "
                               f"values for {n} joint names")  # fmt: skip
        if len(self.perms) == 1:
            return arr[:, table[0]]
        return np.take_along_axis(arr, table[ids], axis=1)

    def series(self) -> Series:
        """Return what was collected (joints in Unitree order, scaled as the map says)."""
        self._pack()
        groups: dict[str, np.ndarray] = {}
        for g, col in self.columns.items():
            width = GROUPS[g]
            arr = col.array(width or len(JOINT_NAMES))
            if width is None:
                arr = self._joint_block(g, arr) if len(arr) else np.zeros((0, len(JOINT_NAMES)))
            elif arr.shape[1] != width and len(arr):
                raise MissingField(f"topic {self.spec.topic!r}: field {self.spec.fields[g]!r} has {arr.shape[1]} "
                                   f"values; group {g!r} needs {width}")  # fmt: skip
            groups[g] = arr * self.spec.scale[g] if g in self.spec.scale else arr
        blocks = self.stamp_blocks
        t: IntArray = np.concatenate(blocks) if blocks else np.zeros(0, dtype=np.int64)
        return Series(label=self.spec.label, topic=self.spec.topic, t_ns=t, groups=groups)


def _header_stamp(msg: Any) -> int | None:
    """Return header.stamp in ns, or None when the message has no header."""
    try:
        hdr = msg["header"] if isinstance(msg, dict) else msg.header
        stamp = hdr["stamp"] if isinstance(hdr, dict) else hdr.stamp
    except (AttributeError, KeyError, TypeError):
        return None
    if not isinstance(stamp, dict):
        try:
            return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)
        except AttributeError:
            pass
    sec = _first_attr(stamp, ("sec", "secs", "seconds"))
    nsec = _first_attr(stamp, ("nanosec", "nsec", "nsecs", "nanos"))
    if sec is None or nsec is None:
        return None
    return int(sec) * 1_000_000_000 + int(nsec)


def _first_attr(obj: Any, names: tuple[str, ...]) -> Any:
    for n in names:
        if isinstance(obj, dict):
            if n in obj:
                return obj[n]
        elif hasattr(obj, n):
            return getattr(obj, n)
    return None


class MapExtractor:
    """Dispatches a message stream to the topic map's extractors and reads the metadata topic."""

    def __init__(self, tmap: TopicMap, path: Any) -> None:
        self.tmap = tmap
        self.path = path
        self.by_topic: dict[str, list[TopicExtractor]] = {}
        for spec in tmap.topics:
            self.by_topic.setdefault(spec.topic, []).append(TopicExtractor(spec))
        self.metadata: dict[str, JSONValue] | None = None

    @property
    def topics(self) -> set[str]:
        """Return the topics to read."""
        wanted = set(self.by_topic)
        if self.tmap.metadata_topic:
            wanted.add(self.tmap.metadata_topic)
        return wanted

    def add(self, topic: str, log_t: int, msg: Any) -> None:
        """Route one decoded message."""
        if topic == self.tmap.metadata_topic:
            self._add_metadata(msg)
            return
        try:
            for ex in self.by_topic.get(topic, ()):
                ex.add(log_t, msg)
        except MissingField as err:
            raise MissingField(err.detail, path=self.path) from err

    def _add_metadata(self, msg: Any) -> None:
        if self.metadata is not None:
            return
        text = msg["data"] if isinstance(msg, dict) else getattr(msg, "data", None)
        try:
            value = json.loads(text) if isinstance(text, str) else None
        except json.JSONDecodeError as err:
            raise CorruptLog(f"topic {self.tmap.metadata_topic!r} is not JSON: {err}", path=self.path) from err
        if not isinstance(value, dict):
            raise CorruptLog(f"topic {self.tmap.metadata_topic!r} must hold one JSON object", path=self.path)
        self.metadata = value

    def series(self) -> dict[str, Series]:
        """Return label -> Series for every topic spec."""
        return {ex.spec.label: ex.series() for exs in self.by_topic.values() for ex in exs}
