"""Turn a stream of decoded messages into per-topic arrays, as a topic map asks (one pass, bounded buffers).

Field paths are compiled once per topic: ``a.b.c`` is an attribute (or dict key) chain and
``motorState[].q`` maps the rest of the path over a sequence. Each message costs one C-level
getter call (all mapped fields at once) and one list append; every CHUNK messages the tuples are
packed into float64 blocks (joints in Unitree order, scaled), so memory holds at most CHUNK messages as
Python objects per topic. With a spill folder the blocks go to one raw file per group instead of memory
(what ``rina-logs import`` does): then only the stamps, 8 bytes per message, grow with the log.
"""

from __future__ import annotations

import json
import operator
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np

from rina_logs.errors import CorruptLog, MissingField
from rina_logs.importers.base import GroupData, IntArray, Series, SpilledGroup
from rina_logs.importers.topicmap import GROUPS, TopicMap, TopicSpec
from rina_logs.run import JOINT_NAMES, JSONValue

Getter = Callable[[Any], Any]
CHUNK = 1024  # messages kept as Python tuples before they are packed into numpy blocks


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


def field_names(msg: Any) -> list[str]:
    """Return the top-level field names of a decoded message (for error messages)."""
    if isinstance(msg, dict):
        return sorted(msg)
    fields = getattr(msg, "__dataclass_fields__", None) or getattr(msg, "FIELDS", None)
    if fields is not None:
        return [f for f in fields if f != "__msgtype__"]
    descriptor = getattr(msg, "DESCRIPTOR", None)
    if descriptor is not None:
        return [f.name for f in descriptor.fields]
    return sorted(n for n in dir(msg) if not n.startswith("_"))


def _block(values: list[Any], topic: str, path: str | list[str]) -> np.ndarray:
    """Return the (n, k) float64 block of one group's values; MissingField when they do not stack."""
    try:
        block = np.array(values, dtype=np.float64)
    except (ValueError, TypeError) as err:
        sizes = sorted({np.size(v) for v in values})
        raise MissingField(f"topic {topic!r}: field {path!r} does not give one number per column "
                           f"(sizes {sizes[:5]}): {err}") from err  # fmt: skip
    return block[:, None] if block.ndim == 1 else block


def _short(name: str) -> str:
    return str(name).removesuffix("_joint")


class TopicExtractor:
    """Collects one topic spec's stamps and group rows from its messages (compiled at the first message).

    Every field the map names (and the joint names and header stamp) is read by ONE getter call per
    message into a tuple; the tuples are split into per-group float64 blocks every CHUNK messages.
    """

    def __init__(self, spec: TopicSpec, spill: Path | None = None) -> None:
        self.spec = spec
        self.spill = spill  # a file prefix: each group's rows go to <spill>.<group>.f64 instead of memory
        self.rows: list[tuple[Any, ...]] = []
        self.log_t: list[int] = []
        self.stamp_blocks: list[np.ndarray] = []
        self.blocks: dict[str, list[np.ndarray]] = {g: [] for g in spec.fields}
        self.widths: dict[str, set[int]] = {g: set() for g in spec.fields}  # raw widths seen, per group
        self.files: dict[str, BinaryIO] = {}
        self.counts: dict[str, tuple[int, int]] = {}  # group -> (rows, columns) written to its spill file
        self.perm_ids: list[int] = []
        self.perms: list[np.ndarray] = []
        self.perm_cache: dict[tuple[str, ...], int] = {}
        self.getter: Getter | None = None
        self.slots: dict[str, tuple[int, int, bool]] = {}  # group -> (start, stop, one path per column)
        self.name_slot: int | None = None
        self.stamp_slot: int | None = None  # header.stamp.sec, .nanosec at [slot, slot + 1]
        self.stamp_fn: Getter | None = None  # dict messages: header stamp read by _header_stamp
        self.chunk = chunk_rows()

    def _compile(self, msg: Any) -> None:
        dicts = isinstance(msg, dict)
        paths: list[str] = []
        for g, path in self.spec.fields.items():
            start = len(paths)
            paths += path if isinstance(path, list) else [path]
            self.slots[g] = (start, len(paths), isinstance(path, list))
        if self.spec.names:
            self.name_slot = len(paths)
            paths.append(self.spec.names)
        if self.spec.stamp == "header" and _header_stamp(msg) is not None:
            if not dicts and hasattr(getattr(msg.header, "stamp", None), "nanosec"):
                self.stamp_slot = len(paths)
                paths += ["header.stamp.sec", "header.stamp.nanosec"]
            else:
                self.stamp_fn = _header_stamp
        if not dicts and not any("[]" in p for p in paths) and len(paths) > 1:
            self.getter = operator.attrgetter(*paths)  # one C call per message
        elif dicts and not any("[]" in p or "." in p for p in paths) and len(paths) > 1:
            self.getter = operator.itemgetter(*paths)  # flat dict messages (LCM, JSON): one C call too
        else:
            getters = [compile_path(p, dicts=dicts) for p in paths]
            self.getter = lambda m: tuple(g(m) for g in getters)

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
        """Append one message (the hot loop: one getter call and two appends)."""
        getter = self.getter
        if getter is None:
            self._compile(msg)
            getter = self.getter
            assert getter is not None
        try:
            self.rows.append(getter(msg))
        except (AttributeError, KeyError, TypeError, IndexError) as err:
            raise MissingField(f"topic {self.spec.topic!r}: cannot read the fields the map names ({err}); "
                               f"the message has fields {field_names(msg)}") from err  # fmt: skip
        self.log_t.append(log_t if self.stamp_fn is None else self.stamp_fn(msg) or log_t)
        if len(self.rows) >= self.chunk:
            self._pack()

    def _pack(self) -> None:
        rows = self.rows
        if not rows:
            return
        t = np.array(self.log_t, dtype=np.int64)
        if self.stamp_slot is not None:
            k = self.stamp_slot
            header = np.array([r[k] for r in rows], dtype=np.int64) * 1_000_000_000
            header += np.array([r[k + 1] for r in rows], dtype=np.int64)
            t = np.where(header != 0, header, t)  # an unset (zero) stamp falls back to the log time
        self.stamp_blocks.append(t)
        if self.name_slot is not None:
            k = self.name_slot
            self.perm_ids = [self._perm_id(r[k]) for r in rows]
        for g, (a, b, per_column) in self.slots.items():
            values = [r[a:b] for r in rows] if per_column else [r[a] for r in rows]
            self._store(g, _block(values, self.spec.topic, self.spec.fields[g]))
        rows.clear()
        self.log_t.clear()

    def _store(self, g: str, raw: np.ndarray) -> None:
        """Keep one chunk of a group in Unitree joint order and scaled (in memory, or appended to its spill file)."""
        widths = self.widths[g]
        widths.add(raw.shape[1])
        if len(widths) > 1:
            return  # reported by series(), which names every width seen
        width = GROUPS[g]
        if width is None:
            arr = self._joint_block(g, raw)
        elif raw.shape[1] != width:
            raise MissingField(f"topic {self.spec.topic!r}: field {self.spec.fields[g]!r} has {raw.shape[1]} "
                               f"values; group {g!r} needs {width}")  # fmt: skip
        else:
            arr = raw
        arr = arr * self.spec.scale[g] if g in self.spec.scale else arr
        if self.spill is None:
            self.blocks[g].append(arr)
            return
        fh = self.files.get(g)
        if fh is None:
            fh = self.files[g] = open(f"{self.spill}.{g}.f64", "ab")  # noqa: SIM115 (closed by series/close)
        np.ascontiguousarray(arr, dtype=np.float64).tofile(fh)
        n, _ = self.counts.get(g, (0, arr.shape[1]))
        self.counts[g] = (n + len(arr), arr.shape[1])

    def close(self) -> None:
        """Close the spill files (series() does; readers call it when extraction stops on an error)."""
        for fh in self.files.values():
            fh.close()
        self.files.clear()  # a later chunk reopens its file to append

    def _joint_block(self, g: str, arr: np.ndarray) -> np.ndarray:
        """Return one chunk of a joint group in Unitree order: by its messages' names, else by the map's order."""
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
        self.close()
        groups: dict[str, GroupData] = {}
        for g, blocks in self.blocks.items():
            widths = self.widths[g]
            if len(widths) > 1:
                raise MissingField(f"topic {self.spec.topic!r}: field {self.spec.fields[g]!r} changes length "
                                   f"({sorted(widths)})")  # fmt: skip
            if self.spill is not None and g in self.counts:
                n, k = self.counts[g]
                groups[g] = SpilledGroup(path=Path(f"{self.spill}.{g}.f64"), n=n, k=k)
            elif not blocks:
                groups[g] = np.zeros((0, GROUPS[g] or len(JOINT_NAMES)))
            else:
                groups[g] = np.concatenate(blocks) if len(blocks) > 1 else blocks[0]
            blocks.clear()
        blocks_t = self.stamp_blocks
        t: IntArray = np.concatenate(blocks_t) if blocks_t else np.zeros(0, dtype=np.int64)
        blocks_t.clear()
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

    def __init__(self, tmap: TopicMap, path: Any, spill: Path | None = None) -> None:
        self.tmap = tmap
        self.path = path
        self.by_topic: dict[str, list[TopicExtractor]] = {}
        for i, spec in enumerate(tmap.topics):  # spill files are named by position: labels are the user's text
            target = None if spill is None else spill / f"topic{i}"
            self.by_topic.setdefault(spec.topic, []).append(TopicExtractor(spec, target))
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

    def handlers(self, topic: str) -> list[Callable[[int, Any], None]]:
        """Return the callables one message of ``topic`` goes to (readers call them directly in their loop)."""
        if topic == self.tmap.metadata_topic:
            return [lambda _t, msg: self._add_metadata(msg)]
        return [ex.add for ex in self.by_topic.get(topic, ())]

    def series(self) -> dict[str, Series]:
        """Return label -> Series for every topic spec."""
        try:
            return {ex.spec.label: ex.series() for exs in self.by_topic.values() for ex in exs}
        except MissingField as err:
            raise MissingField(err.detail, path=self.path) from err
        finally:
            self.close()

    def close(self) -> None:
        """Close every spill file (readers call it when they stop early)."""
        for exs in self.by_topic.values():
            for ex in exs:
                ex.close()
