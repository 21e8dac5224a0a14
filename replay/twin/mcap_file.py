"""Write a chunked MCAP file from whole streams at once: the bytes ``mcap.writer.Writer`` writes, message by message.

The twin's logs have tens of thousands of messages per simulated minute; the mcap library's writer spends about
10 µs of Python on each (a record object, a dozen ``struct.pack`` calls, index tuples), which was ≈ 1.5 s of a
60 s ``twin run``. Here the messages' framing (opcode, length, channel, sequence, times) is one numpy record array,
chunk boundaries come from the cumulative record sizes, and each chunk is one ``bytes.join``.

The layout follows the MCAP spec (https://mcap.dev/spec) as the mcap library (1.x) writes it with its defaults,
so the file is byte for byte what that writer produces for the same calls (``tests/twin/test_mcap_file.py``
checks this against it): magic, header, chunks of at most ``chunk_size`` uncompressed bytes (a chunk is closed by
the first message that takes it over; the first chunk also holds the schema and channel records), each chunk
zstd-compressed with its uncompressed CRC and followed by one message index per channel (in the order the
channels first appear in it), data end, then the summary (schemas, channels, statistics, chunk indexes, empty
attachment and metadata index groups), the summary offsets, the footer with the summary CRC and the magic again.
"""

from __future__ import annotations

import heapq
import struct
import zlib
from collections.abc import Sequence
from dataclasses import dataclass
from typing import BinaryIO

import numpy as np
import numpy.typing as npt
import zstandard

from rina_logs.errors import ConfigError

MAGIC = b"\x89MCAP0\r\n"
HEADER, FOOTER, SCHEMA, CHANNEL, MESSAGE, CHUNK = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06
MESSAGE_INDEX, CHUNK_INDEX, ATTACHMENT_INDEX, STATISTICS = 0x07, 0x08, 0x0A, 0x0B
METADATA_INDEX, SUMMARY_OFFSET, DATA_END = 0x0D, 0x0E, 0x0F
CHUNK_SIZE = 1024 * 1024  # the mcap library's default

# opcode, record length, then the Message record's fields (spec: channel_id u16, sequence u32, log/publish time u64)
_FRAME = np.dtype([("op", "u1"), ("len", "<u8"), ("ch", "<u2"), ("seq", "<u4"), ("log", "<u8"), ("pub", "<u8")])
_FRAME_BYTES = _FRAME.itemsize  # 31: packed, no padding
assert _FRAME_BYTES == 31


@dataclass(frozen=True)
class Stream:
    """One channel's messages: ``log_ns[i]`` is the log (and publish) time of the serialised ``data[i]``."""

    topic: str
    schema_name: str
    schema_data: bytes
    log_ns: npt.NDArray[np.int64]
    data: Sequence[bytes]


def _string(text: str) -> bytes:
    """Return ``text`` as an MCAP string: uint32 byte length, then the UTF-8 bytes."""
    raw = text.encode()
    return struct.pack("<I", len(raw)) + raw


def _record(op: int, body: bytes) -> bytes:
    """Return one MCAP record: opcode, uint64 body length, body."""
    return struct.pack("<BQ", op, len(body)) + body


def _merge_order(times: Sequence[npt.NDArray[np.int64]]) -> npt.NDArray[np.int64]:
    """Return the indices into the concatenated ``times`` in the order ``heapq.merge`` gives the streams by time.

    Streams whose times never decrease (the twin's) merge as a stable sort, ties in stream order; otherwise the
    merge itself runs, so that the order stays what merging the streams one message at a time gives.
    """
    if all(len(t) < 2 or bool(np.all(t[1:] >= t[:-1])) for t in times):
        return np.argsort(np.concatenate([np.zeros(0, dtype=np.int64), *times]), kind="stable")
    starts = np.concatenate([[0], np.cumsum([len(t) for t in times])]).tolist()
    tagged = ([(tn, starts[k] + i) for i, tn in enumerate(t.tolist())] for k, t in enumerate(times))
    return np.array([j for _, j in heapq.merge(*tagged, key=lambda item: item[0])], dtype=np.int64)


def write_mcap(
    fh: BinaryIO,
    streams: Sequence[Stream],
    *,
    profile: str = "ros2",
    library: str = "rina-logs",
    schema_encoding: str = "ros2msg",
    message_encoding: str = "cdr",
    chunk_size: int = CHUNK_SIZE,
) -> None:
    """Write ``streams`` (one channel each, in this order; a schema per distinct name) to ``fh``; return None.

    Raises ConfigError for a negative log time (MCAP times are unsigned) or a stream whose data and times differ
    in length.
    """
    times = [np.asarray(s.log_ns, dtype=np.int64).reshape(-1) for s in streams]
    for s, t in zip(streams, times, strict=True):
        if len(s.data) != len(t):
            raise ConfigError(f"MCAP stream {s.topic}: {len(s.data)} messages but {len(t)} log times")
        if len(t) and int(t.min()) < 0:
            raise ConfigError(f"MCAP stream {s.topic}: log time {int(t.min())} ns is negative")
    pos = 0

    def emit(block: bytes) -> None:
        nonlocal pos
        fh.write(block)
        pos += len(block)

    emit(MAGIC)
    emit(_record(HEADER, _string(profile) + _string(library)))
    schema_ids: dict[str, int] = {}
    schemas: list[bytes] = []
    channels: list[bytes] = []
    registered: list[bytes] = []  # the first chunk opens with them, in the order they were registered
    for ch, s in enumerate(streams, start=1):
        if s.schema_name not in schema_ids:
            schema_ids[s.schema_name] = len(schema_ids) + 1
            body = struct.pack("<H", schema_ids[s.schema_name]) + _string(s.schema_name) + _string(schema_encoding)
            schemas.append(_record(SCHEMA, body + struct.pack("<I", len(s.schema_data)) + s.schema_data))
            registered.append(schemas[-1])
        body = struct.pack("<HH", ch, schema_ids[s.schema_name]) + _string(s.topic) + _string(message_encoding)
        channels.append(_record(CHANNEL, body + struct.pack("<I", 0)))  # no channel metadata
        registered.append(channels[-1])

    order = _merge_order(times)
    n = len(order)
    which = np.concatenate([np.zeros(0, np.int64), *(np.full(len(t), k, np.int64) for k, t in enumerate(times))])
    which = which[order]
    log = np.concatenate([np.zeros(0, dtype=np.int64), *times])[order]
    flat = [d for s in streams for d in s.data]
    data = [flat[j] for j in order.tolist()]
    sizes = np.fromiter(map(len, data), dtype=np.int64, count=n)
    ends = np.cumsum(sizes + _FRAME_BYTES)  # where each message record ends in the run of all of them

    chunk_indexes: list[bytes] = []
    start, prefix = 0, b"".join(registered)
    while start < n:
        base = int(ends[start - 1]) if start else 0
        # the library closes a chunk after the first message that takes it over chunk_size
        over = int(np.searchsorted(ends, chunk_size + base - len(prefix), side="right"))
        stop = min(max(over, start) + 1, n)
        frames = np.zeros(stop - start, dtype=_FRAME)  # per chunk: a long run's framing is never all in memory
        frames["op"] = MESSAGE
        frames["len"] = sizes[start:stop] + (_FRAME_BYTES - 9)
        frames["ch"] = which[start:stop] + 1
        frames["seq"] = np.arange(start, stop, dtype=np.int64) & 0xFFFFFFFF
        frames["log"] = frames["pub"] = log[start:stop]
        raw = frames.tobytes()
        parts = [prefix]
        for i in range(stop - start):
            parts += (raw[i * _FRAME_BYTES : (i + 1) * _FRAME_BYTES], data[start + i])
        chunk = b"".join(parts)
        t0, t1 = int(log[start:stop].min()), int(log[start:stop].max())
        packed = zstandard.compress(chunk)
        body = struct.pack("<QQQI", t0, t1, len(chunk), zlib.crc32(chunk)) + _string("zstd")
        chunk_at = pos
        emit(_record(CHUNK, body + struct.pack("<Q", len(packed)) + packed))
        chunk_len, index_at = pos - chunk_at, pos
        offsets = len(prefix) + np.concatenate([[0], ends[start : stop - 1] - base])
        index_offsets = b""
        chans, first = np.unique(which[start:stop], return_index=True)
        for k in chans[np.argsort(first)].tolist():
            mine = which[start:stop] == k
            pairs = np.column_stack([log[start:stop][mine], offsets[mine]]).astype("<u8").tobytes()
            index_offsets += struct.pack("<HQ", k + 1, pos)
            emit(_record(MESSAGE_INDEX, struct.pack("<HI", k + 1, len(pairs)) + pairs))
        chunk_indexes.append(
            _record(
                CHUNK_INDEX,
                struct.pack("<QQQQI", t0, t1, chunk_at, chunk_len, len(index_offsets))
                + index_offsets
                + struct.pack("<Q", pos - index_at)
                + _string("zstd")
                + struct.pack("<QQ", len(packed), len(chunk)),
            )
        )
        start, prefix = stop, b""
    emit(_record(DATA_END, struct.pack("<I", 0)))  # no data-section CRC (the library's default)

    summary_start = pos
    counts = np.bincount(which, minlength=len(streams))
    seen = np.unique(which, return_index=True)[1]
    per_channel = b"".join(struct.pack("<HQ", k + 1, int(counts[k])) for k in which[np.sort(seen)].tolist())
    t_first, t_last = (int(log.min()), int(log.max())) if n else (0, 0)
    stats = struct.pack("<QHIIIIQQI", n, len(schemas), len(channels), 0, 0, len(chunk_indexes), t_first, t_last,
                        len(per_channel)) + per_channel  # fmt: skip
    groups = [(SCHEMA, schemas), (CHANNEL, channels), (STATISTICS, [_record(STATISTICS, stats)]),
              (CHUNK_INDEX, chunk_indexes), (ATTACHMENT_INDEX, []), (METADATA_INDEX, [])]  # fmt: skip
    summary, summary_offsets = b"", b""
    for op, records in groups:
        block = b"".join(records)
        summary_offsets += _record(SUMMARY_OFFSET, struct.pack("<BQQ", op, summary_start + len(summary), len(block)))
        summary += block
    offsets_start = summary_start + len(summary)
    summary += summary_offsets
    footer_head = struct.pack("<BQQQ", FOOTER, 20, summary_start, offsets_start)
    crc = zlib.crc32(footer_head, zlib.crc32(summary))
    emit(summary)
    emit(footer_head + struct.pack("<I", crc))
    emit(MAGIC)
