"""Bare MCAP files through the mcap library: ROS 2 CDR, JSON and protobuf channels.

CDR channels are decoded with rosbags from the ``ros2msg``/``ros2idl`` schema the file embeds;
JSON channels become dicts; protobuf channels use mcap-protobuf-support. A channel with any
other encoding is reported by name (``inspect`` and the import notes) and skipped; the rest
still imports.
"""

from __future__ import annotations

import json
import struct
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any

from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Channel, Message, Schema
from mcap_protobuf.decoder import DecoderFactory as ProtobufDecoderFactory
from rosbags.serde import SerdeError
from rosbags.typesys import Stores, get_types_from_idl, get_types_from_msg, get_typestore
from rosbags.typesys.base import TypesysError
from zstandard import ZstdError

from rina_logs.errors import CorruptLog, RinaLogsError
from rina_logs.importers.base import Extracted, LogSummary, TopicSummary, check_magic
from rina_logs.importers.cdr_fast import JOINT_STATE, JointStateDecoder
from rina_logs.importers.extract import MapExtractor
from rina_logs.importers.recover import Recovered, recover_mcap
from rina_logs.importers.topicmap import TopicMap

Decoder = Callable[[bytes], Any]
_ERRORS: tuple[type[BaseException], ...] = (
    McapError, struct.error, ValueError, KeyError, EOFError, OSError, AssertionError, IndexError, TypeError,
    UnicodeDecodeError, TypesysError, SerdeError, ZstdError, RuntimeError, MemoryError, RecursionError, Exception,
)  # fmt: skip
# the named ones are what the decoders raise; Exception catches the rest: a damaged file is bad input, never a crash


class _Unreadable(CorruptLog):
    """Reading the file's records failed: the messages before the damage may be recovered."""


class _Decoders:
    """Builds one decoder per channel, or the reason there is none."""

    def __init__(self) -> None:
        self.store = get_typestore(Stores.EMPTY)
        self.protobuf = ProtobufDecoderFactory()
        self.cache: dict[int, Decoder | str] = {}

    def get(self, schema: Schema | None, channel: Channel) -> Decoder | str:
        """Return the decoder for ``channel``, or a string saying why it cannot be decoded."""
        found = self.cache.get(channel.id)
        if found is None:
            found = self._build(schema, channel)
            self.cache[channel.id] = found
        return found

    def _build(self, schema: Schema | None, channel: Channel) -> Decoder | str:
        enc = channel.message_encoding
        if enc == "json":
            return json.loads
        if enc == "cdr" and schema is not None and schema.encoding in ("ros2msg", "ros2idl"):
            text = schema.data.decode("utf-8")
            if schema.encoding == "ros2msg":
                types = get_types_from_msg(text, schema.name)
            else:
                types = {}
                for part in text.split("=" * 80 + "\n"):
                    if part.strip():
                        types.update(get_types_from_idl(part.split("\n", 1)[1] if part.startswith("IDL:") else part))
            self.store.register({k: v for k, v in types.items() if k not in self.store.fielddefs})
            name = schema.name
            store = self.store
            if name == JOINT_STATE:  # the direct decoder, with rosbags for whatever it declines
                fast = JointStateDecoder()
                return lambda data: fast(data) or store.deserialize_cdr(data, name)
            return lambda data: store.deserialize_cdr(data, name)
        if enc == "protobuf":
            dec = self.protobuf.decoder_for(enc, schema)
            if dec is not None:
                return dec
        schema_enc = schema.encoding if schema is not None else "(none)"
        return f"message encoding {enc!r} with schema encoding {schema_enc!r} is not supported"


def _reader(fh: Any, path: Path) -> Any:
    try:
        return make_reader(fh, validate_crcs=True)
    except _ERRORS as err:
        raise _Unreadable(f"cannot open MCAP: {_why(err)}", path=path) from err


def _channel_type(schema: Schema | None) -> str:
    return schema.name if schema is not None and schema.name else "(no schema)"


def _topic_summary(schema: Schema | None, channel: Channel, dec: Decoder | str) -> TopicSummary:
    """Return an empty summary of a channel; ``dec`` is its decoder, or why it cannot be decoded."""
    return TopicSummary(
        topic=channel.topic,
        msgtype=_channel_type(schema),
        count=0,
        encoding=channel.message_encoding,
        skipped=dec if isinstance(dec, str) else None,
    )


class McapFileReader:
    """Reader for bare MCAP files."""

    name = "mcap"

    def summarize(self, path: Path) -> LogSummary:
        """Return the file's channels with types, encodings, counts and spans (decodable or not)."""
        check_magic(path)
        decoders = _Decoders()
        topics: dict[int, TopicSummary] = {}
        with open(path, "rb") as fh:
            try:
                reader = _reader(fh, path)
            except _Unreadable as err:
                return _recovered_summary(path, err)
            try:
                _count_messages(reader.iter_messages(log_time_order=False), decoders, topics)
                summary = reader.get_summary()
            except _ERRORS as err:
                return _recovered_summary(path, CorruptLog(f"cannot read MCAP: {_why(err)}", path=path))
        if summary is not None:  # channels that have no messages still belong in the listing
            for cid, channel in summary.channels.items():
                if cid not in topics:
                    schema = summary.schemas.get(channel.schema_id)
                    topics[cid] = _topic_summary(schema, channel, decoders.get(schema, channel))
        return _listing(path, topics, [])

    def extract(self, path: Path, tmap: TopicMap, *, spill: Path | None = None) -> Extracted:
        """Return the arrays ``tmap`` asks for (into folder ``spill`` when given); undecodable channels are skipped.

        A file that cannot be read to its end (cut off, a chunk failing its CRC) gives every message before
        the damage, with a note naming where the damage starts and how many messages were recovered.
        """
        check_magic(path)
        try:
            with open(path, "rb") as fh:
                reader = _reader(fh, path)
                try:
                    found = reader.iter_messages(topics=sorted(MapExtractor(tmap, path, None).topics))
                    return _extract(path, tmap, spill, found)
                except _Unreadable:
                    raise
                except RinaLogsError:
                    raise
                except _ERRORS as err:
                    raise _Unreadable(f"cannot read MCAP: {_why(err)}", path=path) from err
        except _Unreadable as err:
            rec = _recover(path, err)
            wanted = MapExtractor(tmap, path, None).topics
            ex = _extract(path, tmap, spill, ((s, c, m) for s, c, m in _recovered_messages(rec) if c.topic in wanted),
                          recovered=True)  # fmt: skip
            note = rec.note(path)
            ex.notes.insert(0, note)
            if ex.summary.notes is not ex.notes:
                ex.summary.notes.insert(0, note)
            ex.damage = {**(rec.damage.to_json() if rec.damage is not None else {}),
                         "messages_recovered": len(rec.messages)}  # fmt: skip
            return ex


def _why(err: BaseException) -> str:
    text = (str(err).strip().splitlines() or [""])[0]
    return f"{type(err).__name__}: {text}" if text else type(err).__name__


def _extract(path: Path, tmap: TopicMap, spill: Path | None, found: Iterable[tuple[Any, Any, Any]], *,
             recovered: bool = False) -> Extracted:  # fmt: skip
    decoders = _Decoders()
    ex = MapExtractor(tmap, path, spill)
    seen: dict[str, TopicSummary] = {}
    try:
        for schema, channel, message in found:
            dec = decoders.get(schema, channel)
            ts = seen.get(channel.topic)
            if ts is None:
                ts = seen[channel.topic] = _topic_summary(schema, channel, dec)
            ts.count += 1
            if isinstance(dec, str):
                continue
            ex.add(channel.topic, message.log_time, dec(message.data))
    except RinaLogsError:
        raise
    except _ERRORS as err:
        cls = CorruptLog if recovered else _Unreadable
        raise cls(f"cannot decode MCAP: {_why(err)}", path=path) from err
    finally:
        ex.close()
    listed = list(seen.values())
    notes = [f"channel {t.topic!r} skipped: {t.skipped}" for t in listed if t.skipped]
    summary = LogSummary(path=path, format="mcap", topics=listed, notes=notes)
    return Extracted(series=ex.series(), metadata=ex.metadata, summary=summary, notes=notes)


def _recover(path: Path, err: CorruptLog) -> Recovered:
    """Return what the damaged file holds before the damage; raise ``err`` (with where) if nothing is left."""
    try:
        rec = recover_mcap(path)
    except _ERRORS as other:
        raise err from other
    if not rec.messages:
        where = f" ({rec.damage.describe()})" if rec.damage is not None else ""
        raise CorruptLog(f"{err.detail}; no message is recoverable{where}", path=path) from err
    return rec


def _recovered_messages(rec: Recovered) -> Iterator[tuple[Schema | None, Channel, Any]]:
    """Yield (schema, channel, message) records rebuilt from what ``recover_mcap`` found, in file order."""
    pairs: dict[int, tuple[Schema | None, Channel]] = {}
    for c in rec.connections:
        schema = Schema(id=c.id, name=c.msgtype, encoding=c.schema_encoding, data=c.schema_data) if c.msgtype else None
        channel = Channel(id=c.id, schema_id=c.id if schema is not None else 0, topic=c.topic,
                          message_encoding=c.message_encoding, metadata={})  # fmt: skip
        pairs[c.id] = (schema, channel)
    for cid, t_ns, raw in rec.messages:
        schema, channel = pairs[cid]
        yield schema, channel, Message(channel_id=cid, sequence=0, log_time=t_ns, publish_time=t_ns, data=raw)


def _recovered_summary(path: Path, err: CorruptLog) -> LogSummary:
    rec = _recover(path, err)
    decoders = _Decoders()
    topics: dict[int, TopicSummary] = {}
    _count_messages(_recovered_messages(rec), decoders, topics)
    return _listing(path, topics, [rec.note(path)])


def _count_messages(
    records: Iterable[tuple[Schema | None, Channel, Message]], decoders: _Decoders, topics: dict[int, TopicSummary]
) -> None:
    """Count each channel's messages and widen its first/last stamps in ``topics`` (a clean or a recovered read)."""
    for schema, channel, message in records:
        ts = topics.get(channel.id)
        if ts is None:
            ts = topics[channel.id] = _topic_summary(schema, channel, decoders.get(schema, channel))
        ts.count += 1
        t = message.log_time
        ts.first_ns = t if ts.first_ns is None else min(ts.first_ns, t)
        ts.last_ns = t if ts.last_ns is None else max(ts.last_ns, t)


def _listing(path: Path, topics: dict[int, TopicSummary], notes: list[str]) -> LogSummary:
    """Return the summary of the counted ``topics``, sorted by name, spanning their stamps; skipped ones noted."""
    listed = sorted(topics.values(), key=lambda t: (t.topic, t.msgtype))
    firsts = [t.first_ns for t in listed if t.first_ns is not None]
    lasts = [t.last_ns for t in listed if t.last_ns is not None]
    notes = notes + [f"channel {t.topic!r} skipped: {t.skipped}" for t in listed if t.skipped]
    return LogSummary(path=path, format="mcap", topics=listed, start_ns=min(firsts) if firsts else None,
                      end_ns=max(lasts) if lasts else None, notes=notes)  # fmt: skip


MCAP_READER = McapFileReader()
