"""ROS 1 bags (uncompressed, bz2, lz4) and ROS 2 bags (sqlite3 or MCAP storage, split bags) through rosbags.

Message types come from the definitions the log embeds; a log without any falls back to the
ROS standard types plus the bundled unitree_legged_msgs definitions. sensor_msgs/JointState in
ROS 2 CDR goes through the direct decoder of cdr_fast.py (rosbags decodes what it declines).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path, PurePath
from typing import Any

import pandas as pd
from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.interfaces import Connection
from rosbags.rosbag1 import ReaderError as Reader1Error
from rosbags.rosbag2 import ReaderError as Reader2Error
from rosbags.serde import SerdeError
from rosbags.typesys.base import TypesysError
from rosbags.typesys.store import Typestore
from ruamel.yaml import YAML
from ruamel.yaml.error import YAMLError
from zstandard import ZstdError

from rina_logs.errors import CorruptLog, MissingField, RinaLogsError, UnsupportedFormat
from rina_logs.importers.base import Extracted, LogSummary, TopicSummary, check_magic
from rina_logs.importers.cdr_fast import JOINT_STATE, JointStateDecoder
from rina_logs.importers.extract import MapExtractor
from rina_logs.importers.presets import default_typestore
from rina_logs.importers.topicmap import TopicMap

_READ_ERRORS = (
    AnyReaderError, Reader1Error, Reader2Error, SerdeError, TypesysError, KeyError, ValueError, AssertionError,
    IndexError, EOFError, OSError, UnicodeDecodeError, TypeError, YAMLError, RuntimeError, ZstdError,
)  # fmt: skip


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
        raise CorruptLog(f"cannot open {format_name(path)}: {_why(err)}", path=path) from err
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
    otherwise yield no messages at all. metadata.yaml is checked here as rosbags would check it.
    """
    try:
        info = YAML(typ="safe").load((folder / "metadata.yaml").read_text(encoding="utf-8"))
        info = info["rosbag2_bagfile_information"]
        version, storage = int(info["version"]), str(info["storage_identifier"])
        names = [str(n) for n in info["relative_file_paths"]]
        topics = [t["topic_metadata"] for t in info.get("topics_with_message_count") or []]
    except (KeyError, TypeError, ValueError) as err:
        raise CorruptLog(f"metadata.yaml lacks or mangles key {err}", path=folder) from err
    if version > 9:
        raise UnsupportedFormat(f"metadata.yaml: rosbag2 version {version} is newer than rina-logs reads (9)",
                                path=folder)  # fmt: skip
    if storage not in ("sqlite3", "mcap"):
        raise UnsupportedFormat(f"metadata.yaml: storage_identifier {storage!r}; rina-logs reads sqlite3 and mcap",
                                path=folder)  # fmt: skip
    formats = {str(t.get("serialization_format")) for t in topics} - {"cdr"}
    if formats:
        wrong = sorted(str(t.get("name")) for t in topics if t.get("serialization_format") != "cdr")
        raise UnsupportedFormat(f"topic(s) {wrong} use serialization format(s) {sorted(formats)}; "
                                "rina-logs reads 'cdr' (ROS 2) and ROS 1", path=folder)  # fmt: skip
    files = [folder / PurePath(n).name for n in names]
    missing = [f.name for f in files if not f.exists()]
    if missing:
        raise CorruptLog(f"storage file(s) {missing} listed in metadata.yaml are missing", path=folder)
    if str(info.get("compression_mode", "") or "").lower() not in ("", "none"):
        return [folder]  # compressed bags need rosbags' folder reader to decompress
    return files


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

    def __init__(self, reader: AnyReader, ros1: bool) -> None:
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


def _summary(path: Path, reader: AnyReader) -> LogSummary:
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
        """Return the bag's topics, types, counts, rates and duration."""
        reader = _open(path)
        try:
            return _summary(path, reader)
        except _READ_ERRORS as err:
            raise CorruptLog(f"cannot read {format_name(path)}: {_why(err)}", path=path) from err
        finally:
            reader.close()

    def extract(self, path: Path, tmap: TopicMap, *, spill: Path | None = None) -> Extracted:
        """Return the arrays ``tmap`` asks for, streaming the bag once (into folder ``spill`` when given)."""
        reader = _open(path)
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
            raise CorruptLog(f"cannot decode {format_name(path)}: {_why(err)}", path=path) from err
        finally:
            ex.close()
            reader.close()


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
