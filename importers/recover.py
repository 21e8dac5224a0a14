"""What a damaged recording still holds: every message before the damage, and where the damage starts.

A field log that ends because the battery died has no index (ROS 1), no summary and footer (MCAP) or
misses the pages written last (sqlite3). The readers here walk the file from its start as the
references for recovery do (``rosbag reindex``, the mcap CLI's ``recover``, sqlite's ``.recover``) and
stop at the first record that cannot be read:

- ROS 1 bag: records one after another; chunks (plain, bz2, lz4) are opened and their connection and
  message records kept; index records are not needed.
- MCAP (bare, or a ROS 2 bag's storage): the record stream through mcap's StreamReader with CRCs
  checked, so a damaged chunk ends the prefix instead of giving wrong numbers.
- sqlite3 (ROS 2 .db3): every b-tree leaf page whose rows have the shape of the ``topics`` or
  ``messages`` table, whatever interior pages were lost.

Each returns a ``Recovered``: the connections, the raw messages in file order, and a ``Damage`` saying
where reading stopped and why. Nothing here decodes a message: the format readers do that as usual.
"""

from __future__ import annotations

import bz2
import io
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

MAX_RECORD = 1 << 30  # a record or chunk longer than this is damage, not data
ROS1_MAGIC = b"#ROSBAG V2.0\n"


@dataclass
class Damage:
    """Where reading a damaged file stopped (byte offset, or the page for sqlite3) and why."""

    offset: int
    reason: str
    size: int

    def describe(self) -> str:
        """Return one line naming where the damage starts and what it is."""
        return f"damage at byte {self.offset} of {self.size}: {self.reason}"

    def to_json(self) -> dict[str, Any]:
        """Return the damage as plain JSON values (for the Run's import stage)."""
        return {"offset": self.offset, "size": self.size, "reason": self.reason}


@dataclass
class RecoveredConnection:
    """One topic connection found in a damaged file, with its embedded definition if any."""

    id: int
    topic: str
    msgtype: str
    msgdef: str = ""
    msgdef_format: str = "none"  # "msg" | "idl" | "none"
    digest: str = ""
    serialization: str = "cdr"  # "cdr" (ROS 2) or "ros1"
    message_encoding: str = "cdr"
    schema_encoding: str = ""
    schema_data: bytes = b""
    msgcount: int = 0


@dataclass
class Recovered:
    """Everything readable before the damage: connections and raw messages (connection id, log time, bytes)."""

    connections: list[RecoveredConnection]
    messages: list[tuple[int, int, bytes]] = field(default_factory=list)
    damage: Damage | None = None

    def note(self, path: Path) -> str:
        """Return the warning an import and ``inspect`` show for this file."""
        where = self.damage.describe() if self.damage is not None else "damage not located"
        span = ""
        if self.messages:
            t = [m[1] for m in self.messages]
            span = f", log time {min(t)} to {max(t)} ns"
        return f"damaged file: {where}; recovered {len(self.messages)} messages before it{span}"


# --- ROS 1 ------------------------------------------------------------------------------------------------


def _fields(buf: bytes, where: int) -> dict[str, bytes]:
    out: dict[str, bytes] = {}
    pos = 0
    while pos < len(buf):
        if pos + 4 > len(buf):
            raise ValueError(f"record header field cut at byte {where + pos}")
        (n,) = struct.unpack_from("<I", buf, pos)
        pos += 4
        if n > len(buf) - pos:
            raise ValueError(f"record header field of {n} bytes runs past its header at byte {where + pos}")
        name, sep, value = buf[pos : pos + n].partition(b"=")
        if not sep:
            raise ValueError(f"record header field without '=' at byte {where + pos}")
        out[name.decode("latin-1")] = value
        pos += n
    return out


def _lz4(data: bytes) -> bytes:
    from lz4.frame import decompress

    return bytes(decompress(data))


def recover_ros1(path: Path) -> Recovered:
    """Return the connections and messages of a ROS 1 bag up to its first unreadable record.

    The chunk the file ends inside gives the records its readable part holds (for bz2 and lz4, the
    complete compressed blocks): ``rosbag reindex`` salvages the same.
    """
    data = path.read_bytes()
    out = Recovered(connections=[])
    conns: dict[int, RecoveredConnection] = {}
    if not data.startswith(ROS1_MAGIC):
        out.damage = Damage(0, "the file does not start with '#ROSBAG V2.0'", len(data))
        return out
    pos = len(ROS1_MAGIC)
    try:
        while pos < len(data):
            header, body, cut = _ros1_next(data, pos)
            op = header.get("op", b"")
            if op == b"\x05":
                comp = header.get("compression", b"none").decode("latin-1")
                if comp not in ("none", "bz2", "lz4"):
                    raise ValueError(f"chunk compression {comp!r} is unknown")
                if cut:
                    inner = _partial(body, "" if comp == "none" else comp)
                    _ros1_inner(inner, conns, out, whole=False)
                    raise ValueError("the file ends inside a chunk (cut off)")
                inner = body if comp == "none" else bz2.decompress(body) if comp == "bz2" else _lz4(body)
                _ros1_inner(inner, conns, out, whole=True)
            elif cut:
                raise ValueError("the file ends inside a record (cut off)")
            elif op in (b"\x07", b"\x02"):
                _ros1_record(header, body, conns, out)
            elif op not in (b"\x03", b"\x04", b"\x06"):
                raise ValueError(f"record op {op!r} is unknown")
            pos += 8 + len(body) + _hlen(data, pos)
    except (ValueError, struct.error, OSError, EOFError, RuntimeError, MemoryError, KeyError) as err:
        out.damage = Damage(pos, str(err) or type(err).__name__, len(data))
    out.connections = list(conns.values())
    return out


def _hlen(data: bytes, pos: int) -> int:
    return int(struct.unpack_from("<I", data, pos)[0])


def _ros1_next(data: bytes, pos: int) -> tuple[dict[str, bytes], bytes, bool]:
    """Return (header fields, data bytes, cut) of the record at ``pos``; ``cut``: its data runs past the end."""
    end = len(data)
    if pos + 4 > end:
        raise ValueError("record header length cut off")
    hlen = _hlen(data, pos)
    if hlen > min(MAX_RECORD, end - pos - 4):
        raise ValueError(f"record header length {hlen} runs past the end")
    header = _fields(data[pos + 4 : pos + 4 + hlen], pos + 4)
    dpos = pos + 4 + hlen
    if dpos + 4 > end:
        return header, b"", True
    (dlen,) = struct.unpack_from("<I", data, dpos)
    if dlen > MAX_RECORD:
        raise ValueError(f"record data length {dlen} is absurd")
    body = data[dpos + 4 : dpos + 4 + dlen]
    return header, body, len(body) < dlen


def _ros1_inner(inner: bytes, conns: dict[int, RecoveredConnection], out: Recovered, *, whole: bool) -> None:
    pos = 0
    kept: list[tuple[dict[str, bytes], bytes]] = []
    while pos < len(inner):
        try:
            header, body, cut = _ros1_next(inner, pos)
        except (ValueError, struct.error):
            if whole:
                raise
            break
        if cut:
            if whole:
                raise ValueError("chunk ends inside a record")
            break
        kept.append((header, body))
        pos += 8 + len(body) + _hlen(inner, pos)
    for header, body in kept:  # a whole chunk is kept whole or not at all
        _ros1_record(header, body, conns, out)


def _ros1_record(h: dict[str, bytes], body: bytes, conns: dict[int, RecoveredConnection], out: Recovered) -> None:
    op = h.get("op", b"")
    if op == b"\x07":
        cid = struct.unpack("<I", h["conn"])[0]
        if cid in conns:
            return
        info = _fields(body, 0)
        conns[cid] = RecoveredConnection(
            id=cid,
            topic=h["topic"].decode("utf-8"),
            msgtype=_ros1_type(info["type"].decode("utf-8")),
            msgdef=info.get("message_definition", b"").decode("utf-8"),
            msgdef_format="msg" if info.get("message_definition") else "none",
            digest=info.get("md5sum", b"").decode("latin-1"),
            serialization="ros1",
        )
    elif op == b"\x02":
        cid = struct.unpack("<I", h["conn"])[0]
        sec, nsec = struct.unpack("<II", h["time"])
        if cid not in conns:
            raise ValueError(f"message on connection {cid} before its connection record")
        conns[cid].msgcount += 1
        out.messages.append((cid, sec * 1_000_000_000 + nsec, body))


def _ros1_type(name: str) -> str:
    """Return a ROS 1 type name (``pkg/Type``) the way rosbags names it (``pkg/msg/Type``)."""
    pkg, _, typ = name.partition("/")
    return f"{pkg}/msg/{typ}" if typ and "/" not in typ else name


# --- MCAP -------------------------------------------------------------------------------------------------


MCAP_MAGIC = b"\x89MCAP0\r\n"


def _partial(data: bytes, compression: str) -> bytes:
    """Return what a cut-off compressed stream decodes to (its complete blocks: a true prefix of the data)."""
    if compression == "":
        return data
    try:
        if compression == "zstd":
            import zstandard

            return bytes(zstandard.ZstdDecompressor().decompressobj().decompress(data))
        if compression == "lz4":
            from lz4.frame import LZ4FrameDecompressor

            return bytes(LZ4FrameDecompressor().decompress(data))
        if compression == "bz2":
            return bz2.BZ2Decompressor().decompress(data)
    except Exception:  # nothing decodable in the cut-off stream
        return b""
    return b""


def _mcap_inner(buf: bytes, out: Recovered, state: dict[str, Any], *, whole: bool) -> None:
    """Keep the schema, channel and message records of a chunk's records (a cut chunk: the whole ones)."""
    from mcap.data_stream import ReadDataStream
    from mcap.records import Channel, Message, Schema

    pos = 0
    while pos + 9 <= len(buf):
        op, length = struct.unpack_from("<BQ", buf, pos)
        if length > len(buf) - pos - 9:
            if whole:
                raise ValueError(f"chunk record of {length} bytes runs past its chunk")
            return
        body = buf[pos + 9 : pos + 9 + length]
        stream = ReadDataStream(io.BytesIO(body))
        if op == 3:
            _mcap_keep(Schema.read(stream), out, state)
        elif op == 4:
            _mcap_keep(Channel.read(stream), out, state)
        elif op == 5:
            _mcap_keep(Message.read(stream, length), out, state)
        pos += 9 + length
    if whole and pos != len(buf):
        raise ValueError("chunk ends inside a record")


def _mcap_keep(record: Any, out: Recovered, state: dict[str, Any]) -> None:
    from mcap.records import Channel, Message, Schema

    schemas: dict[int, Any] = state["schemas"]
    conns: dict[int, RecoveredConnection] = state["conns"]
    if isinstance(record, Schema):
        schemas[record.id] = record
    elif isinstance(record, Channel) and record.id not in conns:
        schema = schemas.get(record.schema_id)
        enc = schema.encoding if schema is not None else ""
        text = schema.data.decode("utf-8", errors="replace") if schema is not None else ""
        conns[record.id] = RecoveredConnection(
            id=record.id, topic=record.topic, msgtype=schema.name if schema is not None else "",
            msgdef=text, msgdef_format={"ros2msg": "msg", "ros2idl": "idl"}.get(enc, "none"),
            message_encoding=record.message_encoding, schema_encoding=enc,
            schema_data=schema.data if schema is not None else b"",
        )  # fmt: skip
    elif isinstance(record, Message):
        conn = conns.get(record.channel_id)
        if conn is None:
            raise ValueError(f"message on channel {record.channel_id} before its channel record")
        conn.msgcount += 1
        out.messages.append((record.channel_id, record.log_time, bytes(record.data)))


def recover_mcap(path: Path) -> Recovered:
    """Return the schemas, channels and messages of an MCAP file up to its first unreadable record.

    Whole chunks must pass their CRC; the chunk the file ends inside gives the records its readable
    compressed blocks hold (a cut stream decodes to a true prefix; a flipped byte fails the CRC instead).
    """
    from mcap.data_stream import ReadDataStream
    from mcap.records import Chunk
    from mcap.stream_reader import breakup_chunk

    data = path.read_bytes()
    size = len(data)
    out = Recovered(connections=[])
    state: dict[str, Any] = {"schemas": {}, "conns": {}}
    if not data.startswith(MCAP_MAGIC):
        out.damage = Damage(0, "the file does not start with the MCAP magic", size)
        return out
    pos = len(MCAP_MAGIC)
    try:
        while True:
            if pos + 9 > size:
                raise ValueError("the file ends without a footer (cut off)")
            op, length = struct.unpack_from("<BQ", data, pos)
            body_at = pos + 9
            if op == 2:  # footer: the data section ended whole
                if length > size - body_at:
                    raise ValueError("footer cut off")
                break
            if length > size - body_at:
                if op == 6:
                    _mcap_cut_chunk(data[body_at:], out, state)
                raise ValueError(f"record (opcode {op}) of {length} bytes runs past the end of the file")
            body = data[body_at : body_at + length]
            if op == 6:
                chunk = Chunk.read(ReadDataStream(io.BytesIO(body)))
                for rec in breakup_chunk(chunk, validate_crc=True):
                    _mcap_keep(rec, out, state)
            elif op in (3, 4, 5):
                _mcap_inner(data[pos : body_at + length], out, state, whole=True)
            elif op == 15:  # data end: what follows is the summary, not needed
                break
            pos = body_at + length
    except Exception as err:  # any decoder failure is where the damage starts
        out.damage = Damage(pos, f"{type(err).__name__}: {(str(err).splitlines() or [''])[0]}", size)
    out.connections = list(state["conns"].values())
    return out


def _mcap_cut_chunk(body: bytes, out: Recovered, state: dict[str, Any]) -> None:
    """Keep the whole records of a chunk the file ends inside (header: 3 u64, u32 crc, compression, u64 len)."""
    if len(body) < 28:
        return
    (clen,) = struct.unpack_from("<I", body, 28)
    at = 32 + clen
    if len(body) < at + 8:
        return
    compression = body[32:at].decode("utf-8", errors="replace")
    _mcap_inner(_partial(body[at + 8 :], compression), out, state, whole=False)


# --- sqlite3 ----------------------------------------------------------------------------------------------


def _varint(buf: bytes, pos: int) -> tuple[int, int]:
    value = 0
    for i in range(9):
        if pos + i >= len(buf):
            raise ValueError("varint cut off")
        b = buf[pos + i]
        if i == 8:
            return (value << 8) | b, pos + 9
        value = (value << 7) | (b & 0x7F)
        if b < 0x80:
            return value, pos + i + 1
    raise AssertionError("unreachable")


def _value(serial: int, buf: bytes, pos: int) -> tuple[Any, int]:
    if serial == 0:
        return None, pos
    if 1 <= serial <= 6:
        n = (1, 2, 3, 4, 6, 8)[serial - 1]
        if pos + n > len(buf):
            raise ValueError("integer cut off")
        return int.from_bytes(buf[pos : pos + n], "big", signed=True), pos + n
    if serial == 7:
        return struct.unpack_from(">d", buf, pos)[0], pos + 8
    if serial in (8, 9):
        return serial - 8, pos
    if serial >= 12:
        n = (serial - 12) // 2
        if pos + n > len(buf):
            raise ValueError("blob or text cut off")
        raw = bytes(buf[pos : pos + n])
        return (raw if serial % 2 == 0 else raw.decode("utf-8", errors="replace")), pos + n
    raise ValueError(f"serial type {serial} is reserved")


def _record(payload: bytes) -> list[Any]:
    hsize, pos = _varint(payload, 0)
    if hsize > len(payload):
        raise ValueError("record header runs past its payload")
    serials = []
    while pos < hsize:
        s, pos = _varint(payload, pos)
        serials.append(s)
    values = []
    pos = hsize
    for s in serials:
        v, pos = _value(s, payload, pos)
        values.append(v)
    return values


def _cell_payload(data: bytes, page_size: int, usable: int, pos: int) -> tuple[int, bytes] | None:
    """Return (rowid, payload) of a table-leaf cell at ``pos`` (following overflow pages), None if lost."""
    plen, pos = _varint(data, pos)
    rowid, pos = _varint(data, pos)
    max_local = usable - 35
    if plen <= max_local:
        return rowid, data[pos : pos + plen]
    min_local = (usable - 12) * 32 // 255 - 23
    local = min_local + (plen - min_local) % (usable - 4)
    local = local if local <= max_local else min_local
    parts = [data[pos : pos + local]]
    got = local
    (nxt,) = struct.unpack_from(">I", data, pos + local)
    hops = 0
    while got < plen:
        start = (nxt - 1) * page_size
        if nxt == 0 or start + 4 > len(data) or hops > len(data) // page_size:
            return None  # an overflow page was lost: the row is not whole
        take = min(plen - got, usable - 4)
        parts.append(data[start + 4 : start + 4 + take])
        got += take
        (nxt,) = struct.unpack_from(">I", data, start)
        hops += 1
    return rowid, b"".join(parts)


def recover_sqlite(path: Path) -> Recovered:
    """Return the topics and messages a rosbag2 sqlite3 file still holds in its readable leaf pages.

    A row counts only if its cell parses whole and has the shape of its table: ``topics`` rows are
    (id, name, type, serialization_format, …) texts, ``messages`` rows (id, topic_id, timestamp, data).
    """
    data = path.read_bytes()
    out = Recovered(connections=[])
    size = len(data)
    if size < 100 or not data.startswith(b"SQLite format 3\x00"):
        out.damage = Damage(0, "the file does not start like an sqlite3 database", size)
        return out
    page_size = struct.unpack_from(">H", data, 16)[0]
    page_size = 65536 if page_size == 1 else page_size
    if page_size < 512 or page_size & (page_size - 1):
        out.damage = Damage(16, f"page size {page_size} is not a power of two from 512", size)
        return out
    usable = page_size - data[20]
    claimed = struct.unpack_from(">I", data, 28)[0]
    pages = size // page_size
    topics: dict[int, RecoveredConnection] = {}
    rows: dict[int, tuple[int, int, bytes]] = {}
    bad_pages: list[int] = []
    for n in range(pages):
        base = n * page_size
        head = base + (100 if n == 0 else 0)
        if data[head] != 0x0D:  # only table leaves hold rows
            continue
        try:
            ncells = struct.unpack_from(">H", data, head + 3)[0]
            for i in range(ncells):
                (ptr,) = struct.unpack_from(">H", data, head + 8 + 2 * i)
                if not 0 < ptr < page_size:
                    raise ValueError(f"cell pointer {ptr}")
                cell = _cell_payload(data, page_size, usable, base + ptr)
                if cell is None:
                    continue
                rowid, payload = cell
                _sqlite_row(rowid, _record(payload), topics, rows)
        except (ValueError, struct.error, IndexError, UnicodeDecodeError):
            bad_pages.append(n + 1)
    for _, (tid, _, _) in rows.items():
        if tid in topics:
            topics[tid].msgcount += 1
    ordered = [rows[k] for k in sorted(rows) if rows[k][0] in topics]
    out.messages = ordered
    out.connections = list(topics.values())
    if pages < claimed:
        out.damage = Damage(pages * page_size, f"file ends after page {pages} of the {claimed} its header "
                            f"counts (cut at byte {size})", size)  # fmt: skip
    elif bad_pages:
        out.damage = Damage((bad_pages[0] - 1) * page_size, f"page(s) {bad_pages[:5]} do not parse", size)
    else:
        out.damage = Damage(size, "pages parse, but the database does not open (index or schema damaged)", size)
    return out


def _sqlite_row(rowid: int, values: list[Any], topics: dict[int, RecoveredConnection],
                rows: dict[int, tuple[int, int, bytes]]) -> None:  # fmt: skip
    if (
        len(values) == 4
        and values[0] is None
        and isinstance(values[1], int)
        and isinstance(values[2], int)
        and isinstance(values[3], bytes)
    ):
        rows[rowid] = (values[1], values[2], values[3])
    elif (
        len(values) >= 5
        and values[0] is None
        and all(isinstance(v, str) for v in values[1:5])
        and str(values[1]).startswith("/")
        and "/" in str(values[2])
    ):
        topics[rowid] = RecoveredConnection(id=rowid, topic=values[1], msgtype=values[2], serialization=values[3])
