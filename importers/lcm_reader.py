"""LCM event logs (``.lcm``, ``lcmlog-*``) through the ``lcm`` package's EventLog, decoded by fingerprint.

Each event is (channel, utime µs, bytes); the bytes start with the fingerprint of their type. Types come
from ``.lcm`` definitions: the bundled ones (importers/lcm_types/: MIT Cheetah-software's leg, estimator
and IMU messages plus rina-logs' own channels) and the folders a topic map's ``msg_dirs`` or
``--lcm-types`` names. A channel whose fingerprint no definition gives is listed and skipped by name.

A damaged log keeps what can be read: reading stops where the event framing breaks (a truncated last
event, a broken header), and events whose bytes do not fit their type are dropped and counted. Both are
reported in the import notes (``damaged: …``), in the import stage and as a DamagedLogWarning.
"""

from __future__ import annotations

import warnings
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import lcm

from rina_logs.errors import CorruptLog, DamagedLogWarning, RinaLogsError, UnsupportedFormat
from rina_logs.importers.base import LCM_MAGIC, Extracted, LogSummary, TopicSummary
from rina_logs.importers.extract import MapExtractor
from rina_logs.importers.lcm_cartesian import CommandPairing
from rina_logs.importers.lcm_schema import BUNDLED as BUNDLED
from rina_logs.importers.lcm_schema import BUNDLED_TYPES as BUNDLED_TYPES
from rina_logs.importers.lcm_schema import LcmStruct, MessageCodec, TypeRegistry
from rina_logs.importers.lcm_schema import type_registry as type_registry  # its old home
from rina_logs.importers.topicmap import TopicMap

_HEADER = 28  # sync word, event number, utime, channel length, data length
MAX_UTIME = (2**63 - 1) // 1000  # µs stamps beyond this do not fit the Run's int64 ns clock: a damaged stamp


def is_lcm_name(path: Path) -> bool:
    """Return True for the names LCM logs carry: ``*.lcm`` or lcm-logger's ``lcmlog-YYYY-MM-DD.NN``."""
    return path.suffix.lower() == ".lcm" or path.name.startswith("lcmlog")


def has_lcm_magic(path: Path) -> bool:
    """Return True when the file starts with the LCM event sync word 0xEDA1DA01."""
    try:
        with open(path, "rb") as fh:
            return bool(fh.read(4) == LCM_MAGIC)
    except OSError:
        return False


@dataclass
class Damage:
    """Where a log stops being readable and what was dropped."""

    events_read: int = 0
    stop_offset: int | None = None  # byte where the framing broke (None: read to the end)
    size: int = 0
    bad_events: dict[str, int] = field(default_factory=dict)  # channel -> events that did not decode
    first_bad: str | None = None

    @property
    def damaged(self) -> bool:
        """Return True when anything was lost."""
        return self.stop_offset is not None or bool(self.bad_events)

    def notes(self, path: Path) -> list[str]:
        """Return the damage as import notes (each starts with ``damaged:``)."""
        out = []
        if self.stop_offset is not None:
            out.append(f"damaged: event framing breaks at byte {self.stop_offset} of {self.size} "
                       f"({self.size - self.stop_offset} bytes after it unreadable); {self.events_read} events "
                       "recovered before it")  # fmt: skip
        for ch, n in sorted(self.bad_events.items()):
            out.append(
                f"damaged: channel {ch!r}: {n} event(s) do not decode as their type (or carry an impossible "
                "stamp) and were dropped"
                + (f" (first: {self.first_bad})" if self.first_bad and ch in self.first_bad else "")
            )
        return out

    def to_json(self) -> dict[str, Any]:
        """Return the damage record stored in the import stage."""
        return {"events_recovered": self.events_read, "stop_offset": self.stop_offset, "file_size": self.size,
                "undecodable_events": dict(self.bad_events)}  # fmt: skip


def _events(path: Path, damage: Damage) -> Iterator[tuple[str, int, bytes]]:
    """Yield (channel, utime µs, data) of every readable event; ``damage`` learns where reading stopped."""
    if not has_lcm_magic(path):
        with open(path, "rb") as fh:
            head = fh.read(8)
        raise UnsupportedFormat(f"not an LCM log: first bytes {head!r}, expected the LCM sync word "
                                f"{LCM_MAGIC.hex()}", path=path)  # fmt: skip
    try:
        log = lcm.EventLog(str(path), "r")
    except (OSError, ValueError, RuntimeError) as err:
        raise CorruptLog(f"cannot open LCM log: {err}", path=path) from err
    try:
        damage.size = size = int(log.size())
        expected = 0
        while True:
            try:
                ev = log.read_next_event()
            except (OSError, ValueError, RuntimeError) as err:
                raise CorruptLog(f"cannot read LCM event {damage.events_read}: {err}", path=path) from err
            if ev is None:
                break
            end = int(log.tell())
            data = bytes(ev.data)
            channel = str(ev.channel)
            start = end - _HEADER - len(channel.encode("utf-8", "surrogateescape")) - len(data)
            if start != expected:  # lcm skipped bytes to find the next sync word: stop where the damage starts
                damage.stop_offset = expected
                return
            expected = end
            damage.events_read += 1
            yield channel, int(ev.timestamp), data
        if expected < size:
            damage.stop_offset = expected
    finally:
        log.close()


def _warn(path: Path, damage: Damage) -> list[str]:
    notes = damage.notes(path)
    for n in notes:
        warnings.warn(f"{path}: {n}", DamagedLogWarning, stacklevel=3)
    return notes


def _codec_for(data: bytes, codecs: dict[int, MessageCodec], by_fp: dict[int, LcmStruct],
               reg: TypeRegistry) -> MessageCodec | int | None:  # fmt: skip
    """Return the codec of a message's fingerprint, the fingerprint when no type has it, None when too short."""
    if len(data) < 8:
        return None
    fp = int.from_bytes(data[:8], "big")
    codec = codecs.get(fp)
    if codec is None:
        s = by_fp.get(fp)
        if s is None:
            return fp
        codec = codecs[fp] = MessageCodec(reg, s)
    return codec


class LcmLogReader:
    """Reader for LCM event logs."""

    name = "lcm"

    def summarize(self, path: Path, dirs: list[str] | None = None) -> LogSummary:
        """Return the log's channels with their types (by fingerprint), counts and spans."""
        reg = type_registry(dirs)
        by_fp = reg.by_fingerprint()
        topics: dict[str, TopicSummary] = {}
        damage = Damage()
        for channel, utime, data in _events(path, damage):
            if not 0 <= utime <= MAX_UTIME:
                _bad(damage, channel, f"event {damage.events_read - 1} has an impossible stamp ({utime} µs)")
                continue
            ts = topics.get(channel)
            if ts is None:
                fp = int.from_bytes(data[:8], "big") if len(data) >= 8 else None
                s = by_fp.get(fp) if fp is not None else None
                ts = topics[channel] = TopicSummary(
                    topic=channel, msgtype=s.full_name if s else f"(fingerprint {fp:#018x})" if fp else "(empty)",
                    count=0, encoding="lcm",
                    skipped=None if s else _unknown(fp),
                )  # fmt: skip
            ts.count += 1
            t = utime * 1000
            ts.first_ns = t if ts.first_ns is None else min(ts.first_ns, t)
            ts.last_ns = t if ts.last_ns is None else max(ts.last_ns, t)
        if damage.events_read == 0:
            raise CorruptLog(f"no readable LCM event ({damage.size} bytes)", path=path)
        listed = sorted(topics.values(), key=lambda t: t.topic)
        firsts = [t.first_ns for t in listed if t.first_ns is not None]
        lasts = [t.last_ns for t in listed if t.last_ns is not None]
        notes = [f"channel {t.topic!r} skipped: {t.skipped}" for t in listed if t.skipped] + damage.notes(path)
        return LogSummary(path=path, format="lcm", topics=listed, start_ns=min(firsts) if firsts else None,
                          end_ns=max(lasts) if lasts else None, notes=notes)  # fmt: skip

    def extract(self, path: Path, tmap: TopicMap, *, spill: Path | None = None) -> Extracted:
        """Return the arrays ``tmap`` asks for; undecodable channels are skipped, damage is kept and reported."""
        reg = type_registry(tmap.msg_dirs)
        by_fp = reg.by_fingerprint()
        codecs: dict[int, MessageCodec] = {}
        ex = MapExtractor(tmap, path, spill)
        wanted = ex.topics
        pairing = CommandPairing.for_map(tmap)
        seen: dict[str, TopicSummary] = {}
        damage = Damage()
        try:
            for channel, utime, data in _events(path, damage):
                if channel not in wanted:
                    continue
                if not 0 <= utime <= MAX_UTIME:
                    _bad(damage, channel, f"event {damage.events_read - 1} has an impossible stamp ({utime} µs)")
                    continue
                codec = _codec_for(data, codecs, by_fp, reg)
                ts = seen.get(channel)
                if ts is None:
                    ts = seen[channel] = TopicSummary(
                        topic=channel, encoding="lcm", count=0,
                        msgtype=codec.struct.full_name if isinstance(codec, MessageCodec) else "(unknown)",
                        skipped=None if isinstance(codec, MessageCodec) else _unknown(codec),
                    )  # fmt: skip
                ts.count += 1
                if not isinstance(codec, MessageCodec):
                    if ts.skipped is None:  # a channel that changes to an unknown type mid-log: count it as bad
                        _bad(damage, channel, f"event at {utime} µs has an unknown fingerprint")
                    continue
                try:
                    msg = codec.decode(data)
                except CorruptLog as err:
                    _bad(damage, channel, f"event at {utime} µs: {err.detail}")
                    continue
                t_ns = utime * 1000
                for item in pairing.route(channel, t_ns, msg):
                    ex.add(*item)
            for item in pairing.flush():
                ex.add(*item)
        except RinaLogsError:
            ex.close()
            raise
        if damage.events_read == 0:
            ex.close()
            raise CorruptLog(f"no readable LCM event ({damage.size} bytes)", path=path)
        notes = [f"channel {t.topic!r} skipped: {t.skipped}" for t in seen.values() if t.skipped]
        notes += _warn(path, damage)
        summary = LogSummary(path=path, format="lcm", topics=list(seen.values()), notes=notes)
        return Extracted(series=ex.series(), metadata=ex.metadata, summary=summary, notes=notes,
                         damage=damage.to_json() if damage.damaged else None)  # fmt: skip


def _unknown(fp: int | None) -> str:
    if fp is None:
        return "message shorter than an LCM fingerprint"
    return (f"unknown LCM fingerprint {fp:#018x}: no bundled or given .lcm type has it "
            "(pass the folder of the log's .lcm files with --lcm-types)")  # fmt: skip


def _bad(damage: Damage, channel: str, what: str) -> None:
    damage.bad_events[channel] = damage.bad_events.get(channel, 0) + 1
    if damage.first_bad is None:
        damage.first_bad = f"channel {channel!r} {what}"


LCM_READER = LcmLogReader()
