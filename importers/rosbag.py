"""ROS 1 bags (uncompressed, bz2, lz4) and ROS 2 bags (sqlite3 or MCAP storage, split bags) through rosbags.

Message types come from the definitions the log embeds; a log without any falls back to the
ROS standard types plus the bundled unitree_legged_msgs definitions. sensor_msgs/JointState in
ROS 2 CDR goes through the direct decoder of cdr_fast.py (rosbags decodes what it declines).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path, PurePath
from typing import Any

import pandas as pd
from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.interfaces import Connection
from rosbags.rosbag1 import ReaderError as Reader1Error
from rosbags.rosbag2 import ReaderError as Reader2Error
from rosbags.serde import SerdeError
from rosbags.typesys import Stores, get_types_from_idl, get_types_from_msg, get_typestore
from rosbags.typesys.base import TypesysError
from rosbags.typesys.store import Typestore
from ruamel.yaml.error import YAMLError
from zstandard import ZstdError

from rina_logs.errors import CorruptLog, MissingField, RinaLogsError, UnsupportedFormat
from rina_logs.importers.base import Extracted, LogSummary, TopicSummary, check_magic
from rina_logs.importers.cdr_fast import JOINT_STATE, JointStateDecoder
from rina_logs.importers.extract import MapExtractor
from rina_logs.importers.presets import default_typestore
from rina_logs.importers.recover import Recovered, recover_mcap, recover_ros1, recover_sqlite
from rina_logs.importers.safe_yaml import load_yaml_file
from rina_logs.importers.topicmap import TopicMap

_READ_ERRORS: tuple[type[BaseException], ...] = (
    AnyReaderError, Reader1Error, Reader2Error, SerdeError, TypesysError, KeyError, ValueError, AssertionError,
    IndexError, EOFError, OSError, UnicodeDecodeError, TypeError, YAMLError, RuntimeError, ZstdError,
    MemoryError, OverflowError, AttributeError, RecursionError, Exception,
)  # fmt: skip
# the named ones document what the decoders raise; Exception catches the rest (apsw.CorruptError, the
# stdlib's compression.zstd.ZstdError, a MemoryError from a zeroed length field): a damaged file is bad input


def format_name(path: Path) -> str:
    """Return a human name of the bag format at ``path``."""
    if path.is_dir():
        return "ros2-bag"
    return {".bag": "ros1-bag", ".db3": "ros2-sqlite3", ".mcap": "mcap"}.get(path.suffix.lower(), path.suffix)


def _open(path: Path) -> AnyReader:
    check_magic(path)
    ros1 = path.suffix.lower() == ".bag"
    try:
        files = _bag_folder_files(path) if path.is_dir() else [path]
        reader = AnyReader(files, default_typestore=default_typestore(ros1=ros1))
        reader.open()
    except RinaLogsError:
        raise
    except _READ_ERRORS as err:
        raise _Unreadable(f"cannot open {format_name(path)}: {_why(err)}", path=path) from err
    return _check_serialization(path, reader)


class _Unreadable(CorruptLog):
    """The storage itself failed (not metadata.yaml, not a missing field): what is left may be recovered."""


def _check_serialization(path: Path, reader: AnyReader) -> AnyReader:
    bad = [c for c in reader.connections if _serialization(c) not in ("cdr", "ros1")]
    if bad:
        reader.close()
        fmts = sorted({_serialization(c) for c in bad})
        raise UnsupportedFormat(f"topic(s) {sorted({c.topic for c in bad})} use serialization format(s) {fmts}; "
                                "rina-logs reads 'cdr' (ROS 2) and ROS 1", path=path)  # fmt: skip
    return reader


def _bag_folder_files(folder: Path) -> list[Path]:
    """Return what to open for a ROS 2 bag folder: its storage files, or the folder when it is compressed.

    The storage files are read directly: rosbags pairs metadata.yaml topics with storage topics by QoS
    too, and bags whose metadata.yaml QoS differs from the storage's (rosbag2's own test bags) would
    otherwise yield no messages at all. metadata.yaml is checked here (size, alias expansion, every key's
    type) before rosbags parses it for a compressed bag.
    """
    info = _bag_info(folder)
    names = info["relative_file_paths"]
    files = [folder / PurePath(n).name for n in names]
    missing = [f.name for f in files if not f.exists()]
    if missing:
        raise CorruptLog(f"storage file(s) {missing} listed in metadata.yaml are missing", path=folder)
    mode = str(info.get("compression_mode") or "").lower()
    if mode in ("", "none"):
        return files
    if mode == "file":  # each storage file is one zstd frame; a plain one means metadata.yaml lies
        for f in files:
            with open(f, "rb") as fh:
                head = fh.read(4)
            if head != _ZSTD_MAGIC:
                raise CorruptLog(f"metadata.yaml: compression_mode 'FILE', but {f.name} is not zstd-compressed "
                                 f"(first bytes {head!r})", path=folder)  # fmt: skip
    return [folder]  # compressed bags need rosbags' folder reader to decompress


_ZSTD_MAGIC = b"\x28\xb5\x2f\xfd"


def _bag_info(folder: Path) -> dict[str, Any]:
    """Return metadata.yaml's ``rosbag2_bagfile_information`` after checking every key rosbags reads."""
    doc = load_yaml_file(folder / "metadata.yaml")
    info = doc.get("rosbag2_bagfile_information") if isinstance(doc, dict) else None
    if not isinstance(info, dict):
        raise CorruptLog("metadata.yaml has no mapping 'rosbag2_bagfile_information'", path=folder)

    def need(key: str, kind: type | tuple[type, ...], value: Any = None, *, where: str = "") -> Any:
        got = info.get(key) if value is None else value
        if not isinstance(got, kind) or isinstance(got, bool):
            want = kind.__name__ if isinstance(kind, type) else " or ".join(k.__name__ for k in kind)
            raise CorruptLog(f"metadata.yaml: {where or key} = {_short(got)} is not {want}", path=folder)
        return got

    version = need("version", int)
    if not 1 <= version <= 9:
        raise UnsupportedFormat(f"metadata.yaml: rosbag2 version {version} is not one rina-logs reads (1 to 9)",
                                path=folder)  # fmt: skip
    storage = need("storage_identifier", str)
    if storage not in ("sqlite3", "mcap"):
        raise UnsupportedFormat(f"metadata.yaml: storage_identifier {storage!r}; rina-logs reads sqlite3 and mcap",
                                path=folder)  # fmt: skip
    names = need("relative_file_paths", list)
    for i, n in enumerate(names):
        need("", str, n, where=f"relative_file_paths[{i}]")
    if not names:
        raise CorruptLog("metadata.yaml: relative_file_paths is empty", path=folder)
    for key in ("compression_mode", "compression_format"):
        if info.get(key) is not None:
            need(key, str)
    mode = str(info.get("compression_mode") or "").lower()
    if mode not in ("", "none", "file", "message"):
        raise CorruptLog(f"metadata.yaml: compression_mode {info['compression_mode']!r} is not none, file or "
                         "message", path=folder)  # fmt: skip
    if mode not in ("", "none") and info.get("compression_format") != "zstd":
        raise UnsupportedFormat(f"metadata.yaml: compression_format {info.get('compression_format')!r}; "
                                "rina-logs reads zstd", path=folder)  # fmt: skip
    for key, sub in (("duration", "nanoseconds"), ("starting_time", "nanoseconds_since_epoch")):
        if key in info:
            need("", int, need(key, dict).get(sub), where=f"{key}.{sub}")
    if "message_count" in info:
        need("message_count", int)
    topics = info.get("topics_with_message_count") or []
    need("", list, topics, where="topics_with_message_count")
    wrong: list[str] = []
    formats: set[str] = set()
    for i, entry in enumerate(topics):
        where = f"topics_with_message_count[{i}]"
        need("", dict, entry, where=where)
        meta = need("", dict, entry.get("topic_metadata"), where=f"{where}.topic_metadata")
        for key in ("name", "type", "serialization_format"):
            need("", str, meta.get(key), where=f"{where}.topic_metadata.{key}")
        if "offered_qos_profiles" in meta:
            need("", (str, list), meta["offered_qos_profiles"], where=f"{where}.topic_metadata.offered_qos_profiles")
        if "message_count" in entry:
            need("", int, entry["message_count"], where=f"{where}.message_count")
        if meta["serialization_format"] != "cdr":
            wrong.append(meta["name"])
            formats.add(meta["serialization_format"])
    if wrong:
        raise UnsupportedFormat(f"topic(s) {sorted(wrong)} use serialization format(s) {sorted(formats)}; "
                                "rina-logs reads 'cdr' (ROS 2) and ROS 1", path=folder)  # fmt: skip
    return info


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _storage_files(folder: Path) -> list[Path]:
    """Return the storage files metadata.yaml lists, in its order."""
    return _bag_folder_files(folder)


def _fast_decoder(msgtype: str, ros2: bool) -> Callable[[bytes], Any] | None:
    """Return the direct decoder for ``msgtype`` (JointState in ROS 2 CDR), or None to use rosbags."""
    return JointStateDecoder() if ros2 and msgtype == JOINT_STATE else None


class _Deserializer:
    """Deserialises with the log's own definitions, falling back to the standard ones when those are wrong.

    Some recorders embed stub definitions (rosbag2's test bags carry ``uint8 level`` for rcl_interfaces/Log);
    a message that does not fit them is retried with the ROS standard (or bundled) type of the same name.
    Calls the typestore directly: AnyReader.deserialize only adds two wrapper calls per message.
    """

    def __init__(self, reader: Any, ros1: bool) -> None:
        self.ros1 = ros1
        store = reader.typestore
        self.decode = store.deserialize_ros1 if ros1 else store.deserialize_cdr
        self.fallback: Typestore | None = None
        self.used_fallback: set[str] = set()

    def __call__(self, raw: bytes, msgtype: str) -> Any:
        try:
            return self.decode(raw, msgtype)
        except SerdeError:
            return self.retry(raw, msgtype)

    def retry(self, raw: bytes, msgtype: str) -> Any:
        """Decode with the standard definition of ``msgtype`` (the log's own failed); re-raise if there is none."""
        if self.fallback is None:
            self.fallback = default_typestore(ros1=self.ros1)
        if msgtype not in self.fallback.fielddefs:
            return self.decode(raw, msgtype)  # raises the original error again
        store = self.fallback
        msg = store.deserialize_ros1(raw, msgtype) if self.ros1 else store.deserialize_cdr(raw, msgtype)
        self.used_fallback.add(msgtype)
        return msg


def _why(err: BaseException) -> str:
    """Return the first line of an error, prefixed by its type when the text alone says little."""
    text = " ".join(str(a) for a in err.args).strip()
    first = text.splitlines()[0] if text else ""
    if isinstance(err, (AnyReaderError, Reader1Error, Reader2Error, SerdeError)) and first:
        return first
    return f"{type(err).__name__}: {first}" if first else type(err).__name__


def _serialization(conn: Connection) -> str:
    fmt = getattr(conn.ext, "serialization_format", None)
    return "ros1" if fmt is None else str(fmt)


def _summary(path: Path, reader: Any) -> LogSummary:
    """Return topics with the messages actually stored (not the index's claim), types, connections and spans."""
    types: dict[str, set[str]] = {}
    conns: dict[str, int] = {}
    for c in reader.connections:
        types.setdefault(c.topic, set()).add(c.msgtype)
        conns[c.topic] = conns.get(c.topic, 0) + 1
    spans: dict[str, list[int]] = {}  # topic -> [count, first, last]; raw records only, nothing is deserialised
    for conn, t_ns, _ in reader.messages() if reader.connections else ():
        span = spans.get(conn.topic)
        if span is None:
            spans[conn.topic] = [1, t_ns, t_ns]
        else:
            span[0] += 1
            span[1] = min(span[1], t_ns)
            span[2] = max(span[2], t_ns)
    topics = []
    for t in sorted(types):
        count, first, last = spans.get(t, [0, None, None])
        topics.append(TopicSummary(topic=t, msgtype=", ".join(sorted(types[t])), count=count or 0,
                                   encoding="ros1" if path.suffix == ".bag" else "cdr", first_ns=first,
                                   last_ns=last, connections=conns[t]))  # fmt: skip
    firsts = [s[1] for s in spans.values()]
    lasts = [s[2] for s in spans.values()]
    return LogSummary(path=path, format=format_name(path), topics=topics, start_ns=min(firsts) if firsts else None,
                      end_ns=max(lasts) if lasts else None)  # fmt: skip


class RosbagReader:
    """Reader for ROS 1 bags, ROS 2 bag folders and bare ROS 2 storage files."""

    name = "rosbag"

    def summarize(self, path: Path) -> LogSummary:
        """Return the bag's topics, types, counts, rates and duration (a damaged bag: what is left, with a note)."""
        try:
            reader = _open(path)
            try:
                return _summary(path, reader)
            except _READ_ERRORS as err:
                raise _Unreadable(f"cannot read {format_name(path)}: {_why(err)}", path=path) from err
            finally:
                reader.close()
        except _Unreadable as err:
            rec = _recover(path, err)
            summary = _summary(path, rec)
            summary.notes.append(rec.recovered.note(path))
            return summary

    def extract(self, path: Path, tmap: TopicMap, *, spill: Path | None = None) -> Extracted:
        """Return the arrays ``tmap`` asks for, streaming the bag once (into folder ``spill`` when given).

        A bag whose storage cannot be read to the end (cut off, damaged pages or chunks) gives every message
        before the damage, with a note naming where the damage starts and how many messages were recovered.
        """
        try:
            return _extract(path, _open(path), tmap, spill)
        except _Unreadable as err:
            rec = _recover(path, err)
            ex = _extract(path, rec, tmap, spill)
            note = rec.recovered.note(path)
            ex.notes.insert(0, note)
            if ex.summary.notes is not ex.notes:
                ex.summary.notes.insert(0, note)
            damage = rec.recovered.damage
            ex.damage = {**(damage.to_json() if damage is not None else {}), "messages_recovered":
                         len(rec.recovered.messages)}  # fmt: skip
            return ex


def _extract(path: Path, reader: Any, tmap: TopicMap, spill: Path | None) -> Extracted:
    ex = MapExtractor(tmap, path, spill)
    try:
        per_topic: dict[str, TopicSummary] = {}
        for c in reader.connections:
            ts = per_topic.setdefault(c.topic, TopicSummary(topic=c.topic, msgtype=c.msgtype, count=0))
            ts.count += c.msgcount
        summary = LogSummary(path=path, format=format_name(path), topics=list(per_topic.values()))
        conns = [c for c in reader.connections if c.topic in ex.topics]
        deserialize = _Deserializer(reader, path.suffix.lower() == ".bag")
        decode = deserialize.decode
        ros2 = path.suffix.lower() != ".bag"
        handlers = {id(c): (c.msgtype, _fast_decoder(c.msgtype, ros2), ex.handlers(c.topic)) for c in conns}
        for conn, t_ns, raw in reader.messages(connections=conns) if conns else ():
            msgtype, fast, targets = handlers[id(conn)]
            msg = fast(raw) if fast is not None else None
            if msg is None:
                try:
                    msg = decode(raw, msgtype)
                except SerdeError:
                    msg = deserialize.retry(raw, msgtype)
            for target in targets:
                target(t_ns, msg)
        notes = [
            f"type {t} decoded with the standard definition: the log's embedded one does not fit"
            for t in sorted(deserialize.used_fallback)
        ]
        return Extracted(series=ex.series(), metadata=ex.metadata, summary=summary, notes=notes)
    except MissingField as err:
        raise MissingField(err.detail, path=path) from err
    except RinaLogsError:
        raise
    except _READ_ERRORS as err:
        cls = CorruptLog if isinstance(reader, _RecoveredReader) else _Unreadable
        raise cls(f"cannot decode {format_name(path)}: {_why(err)}", path=path) from err
    finally:
        ex.close()
        reader.close()


@dataclass
class _Ext:
    serialization_format: str | None


@dataclass(eq=False)
class _RecoveredConnection:
    id: int
    topic: str
    msgtype: str
    msgcount: int
    ext: _Ext


class _RecoveredReader:
    """The few parts of AnyReader the readers use, over the messages recovered from a damaged bag."""

    def __init__(self, recovered: Recovered, ros1: bool) -> None:
        self.recovered = recovered
        self.connections = [
            _RecoveredConnection(c.id, c.topic, c.msgtype, c.msgcount, _Ext(None if ros1 else c.serialization))
            for c in recovered.connections
        ]
        self.typestore = _recovered_typestore(recovered, ros1)

    def messages(self, connections: Any = None) -> Iterator[tuple[Any, int, bytes]]:
        """Yield (connection, log time ns, raw bytes) in file order, for ``connections`` (default all)."""
        wanted = {c.id: c for c in (self.connections if connections is None else connections)}
        for cid, t_ns, raw in self.recovered.messages:
            conn = wanted.get(cid)
            if conn is not None:
                yield conn, t_ns, raw

    def close(self) -> None:
        """Nothing to close: the messages are in memory."""


def _recovered_typestore(rec: Recovered, ros1: bool) -> Typestore:
    """Return a typestore with the definitions the damaged file embeds, else the standard and bundled ones."""
    store: Typestore = default_typestore(ros1=ros1)
    typs: dict[str, Any] = {}
    for c in rec.connections:
        try:
            if c.msgdef_format == "msg" and c.msgdef:
                typs.update(get_types_from_msg(c.msgdef, c.msgtype))
            elif c.msgdef_format == "idl" and c.msgdef:
                sep = "=" * 80 + "\n"
                for part in c.msgdef.split(sep):
                    if part.strip():
                        typs.update(get_types_from_idl(part.split("\n", 1)[1] if part.startswith("IDL:") else part))
        except _READ_ERRORS:
            continue  # a definition damaged too: the standard type of the same name is tried instead
    if typs:
        own: Typestore = get_typestore(Stores.EMPTY)
        try:
            own.register(typs)
            own.register({k: v for k, v in store.fielddefs.items() if k not in own.fielddefs})
        except _READ_ERRORS:
            return store  # the embedded definitions contradict each other: the standard ones
        return own
    return store


def _recover(path: Path, err: CorruptLog) -> _RecoveredReader:
    """Return a reader over what a damaged bag holds before the damage; re-raise ``err`` if nothing is left."""
    try:
        if path.is_dir():
            files = _bag_folder_files(path)
            if files == [path]:
                raise err  # a compressed bag: nothing is recovered from inside zstd frames
        else:
            files = [path]
        parts = [_recover_file(f) for f in files]
    except RinaLogsError:
        raise
    except _READ_ERRORS as other:  # the recovery failed as well: the original error says more
        raise err from other
    rec = _merge(parts)
    if not rec.messages:
        where = f" ({rec.damage.describe()})" if rec.damage is not None else ""
        raise CorruptLog(f"{err.detail}; no message is recoverable{where}", path=path) from err
    return _RecoveredReader(rec, path.suffix.lower() == ".bag")


def _recover_file(path: Path) -> Recovered:
    suffix = path.suffix.lower()
    if suffix == ".bag":
        return recover_ros1(path)
    if suffix == ".mcap":
        return recover_mcap(path)
    return recover_sqlite(path)


def _merge(parts: list[Recovered]) -> Recovered:
    """Return the recovered parts of a split bag as one (connection ids renumbered per file)."""
    if len(parts) == 1:
        return parts[0]
    out = Recovered(connections=[])
    for i, part in enumerate(parts):
        base = i << 32
        for c in part.connections:
            out.connections.append(dataclasses.replace(c, id=base + c.id))
        out.messages.extend((base + cid, t, raw) for cid, t, raw in part.messages)
        if out.damage is None and part.damage is not None:
            out.damage = part.damage
    return out


ROSBAG_READER = RosbagReader()


def to_plain(msg: Any) -> Any:
    """Return a decoded message as plain Python values (dicts, lists, numbers, strings)."""
    fields = getattr(msg, "__dataclass_fields__", None)
    if fields is not None:
        return {f: to_plain(getattr(msg, f)) for f in fields if f != "__msgtype__"}
    if hasattr(msg, "tolist"):
        return msg.tolist()
    if isinstance(msg, (list, tuple)):
        return [to_plain(v) for v in msg]
    return msg


def _flatten(value: Any, prefix: str, out: dict[str, Any]) -> None:
    if isinstance(value, dict):
        for k, v in value.items():
            _flatten(v, f"{prefix}.{k}" if prefix else k, out)
    else:
        out[prefix] = value


def raw_table(path: Path, topic: str) -> pd.DataFrame:
    """Return one topic of a bag as a table: log time ``t_ns`` plus one column per (flattened) field."""
    reader = _open(path)
    try:
        conns = [c for c in reader.connections if c.topic == topic]
        if not conns:
            have = sorted({c.topic for c in reader.connections})
            raise CorruptLog(f"log has no topic {topic!r}; it has {have}", path=path)
        rows: list[dict[str, Any]] = []
        deserialize = _Deserializer(reader, path.suffix.lower() == ".bag")
        for conn, t_ns, raw in reader.messages(connections=conns):
            row: dict[str, Any] = {"t_ns": t_ns}
            _flatten(to_plain(deserialize(raw, conn.msgtype)), "", row)
            rows.append(row)
        return pd.DataFrame(rows)
    except RinaLogsError:
        raise
    except _READ_ERRORS as err:
        raise CorruptLog(f"cannot decode {format_name(path)}: {_why(err)}", path=path) from err
    finally:
        reader.close()


def iter_messages(path: Path, topics: set[str]) -> Iterator[tuple[str, int, Any]]:
    """Yield (topic, log time ns, decoded message) for the given topics (a bare AnyReader loop)."""
    reader = _open(path)
    try:
        conns = [c for c in reader.connections if c.topic in topics]
        for conn, t_ns, raw in reader.messages(connections=conns) if conns else ():
            yield conn.topic, t_ns, reader.deserialize(raw, conn.msgtype)
    finally:
        reader.close()
