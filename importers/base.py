"""The importer contract: a small Protocol, typed summaries, and the IMPORTERS registry.

Each format module (rosbag.py, mcap_reader.py, csv_reader.py) provides one reader object
with ``summarize`` (what ``inspect`` shows) and ``extract`` (per-topic arrays for a topic map).
"""

from __future__ import annotations

import stat
from dataclasses import dataclass, field
from pathlib import Path
from typing import BinaryIO, Protocol, Union

import numpy as np
import numpy.typing as npt

from rina_logs.errors import CorruptLog, UnsupportedFormat
from rina_logs.importers.topicmap import TopicMap
from rina_logs.run import JSONValue

IntArray = npt.NDArray[np.int64]
FloatArray = npt.NDArray[np.float64]
LOG_SUFFIXES = (".bag", ".mcap", ".db3", ".csv", ".lcm")


@dataclass
class TopicSummary:
    """One topic (or CSV table) of a raw log."""

    topic: str
    msgtype: str
    count: int
    encoding: str = "cdr"
    first_ns: int | None = None
    last_ns: int | None = None
    skipped: str | None = None  # why it cannot be decoded, if it cannot
    connections: int = 1  # ROS 1 bags may record one topic over several connections

    @property
    def rate_hz(self) -> float:
        """Return the mean message rate over the topic's own span (0 when it has under two messages)."""
        if self.count < 2 or self.first_ns is None or self.last_ns is None or self.last_ns <= self.first_ns:
            return 0.0
        return (self.count - 1) / ((self.last_ns - self.first_ns) * 1e-9)


@dataclass
class LogSummary:
    """What a raw log holds: its topics with types and counts, and its time span."""

    path: Path
    format: str
    topics: list[TopicSummary]
    start_ns: int | None = None
    end_ns: int | None = None
    notes: list[str] = field(default_factory=list)

    @property
    def duration_s(self) -> float:
        """Return the span between the first and the last message in seconds."""
        if self.start_ns is None or self.end_ns is None:
            return 0.0
        return max(0, self.end_ns - self.start_ns) * 1e-9

    def topic(self, name: str) -> TopicSummary | None:
        """Return the summary of topic ``name`` or None."""
        return next((t for t in self.topics if t.topic == name), None)


@dataclass(frozen=True)
class SpilledGroup:
    """One group's (n, k) float64 rows in arrival order, kept in a raw file instead of memory.

    ``rina-logs import`` spills what it extracts so that its memory does not grow with the log: only the
    stamps stay in memory, and the alignment reads back the rows one window of the clock at a time.
    """

    path: Path
    n: int
    k: int

    @property
    def shape(self) -> tuple[int, int]:
        """Return (rows, columns) like an array's shape."""
        return (self.n, self.k)

    def __len__(self) -> int:
        return self.n

    def rows(self, start: int, stop: int) -> FloatArray:
        """Return rows ``start:stop`` (read from the file; nothing stays mapped)."""
        with open(self.path, "rb") as fh:
            return self._read(fh, start, stop)

    def take(self, idx: IntArray, max_step: int = 16) -> FloatArray:
        """Return the rows at arrival indices ``idx`` (any order), reading each run of nearby rows at once.

        Rows less than ``max_step`` apart are read as one block, so at most ``max_step`` times the rows
        asked for are ever read; a far-displaced (out-of-order) row costs one small read of its own.
        """
        if len(idx) == 0:
            return np.zeros((0, self.k))
        order = np.unique(idx)
        cuts = np.flatnonzero(np.diff(order) > max_step) + 1
        parts = []
        with open(self.path, "rb") as fh:
            for run in np.split(order, cuts) if len(cuts) else [order]:
                lo, hi = int(run[0]), int(run[-1]) + 1
                block = self._read(fh, lo, hi)
                parts.append(block if hi - lo == len(run) else block[run - lo])
        got = parts[0] if len(parts) == 1 else np.concatenate(parts)
        return np.asarray(got[np.searchsorted(order, idx)], dtype=np.float64)

    def _read(self, fh: BinaryIO, start: int, stop: int) -> FloatArray:
        count = max(0, stop - start)
        fh.seek(start * self.k * 8)
        out = np.fromfile(fh, dtype=np.float64, count=count * self.k)
        if len(out) != count * self.k:
            raise CorruptLog(f"spill file holds {len(out)} values, not rows {start}:{stop} of {self.k}", path=self.path)
        return out.reshape(count, self.k)


GroupData = Union[FloatArray, SpilledGroup]  # noqa: UP007


@dataclass
class Series:
    """The samples one topic spec produced: arrival-order stamps and one (n, k) array (or spill file) per group."""

    label: str
    topic: str
    t_ns: IntArray
    groups: dict[str, GroupData]


@dataclass
class Extracted:
    """Everything a reader pulls out of one log for a topic map."""

    series: dict[str, Series]
    metadata: dict[str, JSONValue] | None
    summary: LogSummary
    notes: list[str] = field(default_factory=list)
    topic_map: TopicMap | None = None  # the map actually used, when the reader chose it (CSV in Run columns)
    damage: dict[str, JSONValue] | None = None  # the file was damaged: where, why, messages recovered


class LogReader(Protocol):
    """A reader for one family of formats."""

    name: str

    def summarize(self, path: Path) -> LogSummary:
        """Return what the log holds (topics, types, counts, time span)."""
        ...

    def extract(self, path: Path, tmap: TopicMap, *, spill: Path | None = None) -> Extracted:
        """Return the per-topic arrays the topic map asks for (written into folder ``spill`` when given)."""
        ...


def _registry() -> dict[str, LogReader]:
    from rina_logs.importers.csv_reader import CSV_READER
    from rina_logs.importers.lcm_reader import LCM_READER
    from rina_logs.importers.mcap_reader import MCAP_READER
    from rina_logs.importers.rosbag import ROSBAG_READER

    return {"rosbag": ROSBAG_READER, "mcap": MCAP_READER, "csv": CSV_READER, "lcm": LCM_READER}


IMPORTERS: dict[str, LogReader] = {}


def get_importer(name: str) -> LogReader:
    """Return the reader registered as ``name``; an unknown name lists the known ones."""
    if not IMPORTERS:
        IMPORTERS.update(_registry())
    if name not in IMPORTERS:
        raise UnsupportedFormat(f"unknown importer {name!r}; known: {', '.join(IMPORTERS)}")
    return IMPORTERS[name]


def detect_importer(path: Path) -> str:
    """Return the importer name for a log path (file extension, or a ROS 2 bag folder)."""
    if path.is_dir():
        if (path / "metadata.yaml").is_file():
            return "rosbag"
        storage = orphan_storage(path)
        if storage:
            raise CorruptLog(
                f"folder holds ROS 2 storage files ({', '.join(storage[:3])}) but no metadata.yaml", path=path
            )
        raise UnsupportedFormat("folder is not a ROS 2 bag: no metadata.yaml", path=path)
    if not path.exists():
        raise UnsupportedFormat("no such file", path=path)
    if not path.is_file():  # a FIFO would block and a device (/dev/urandom) never ends: neither is a log
        kind = "a FIFO" if stat.S_ISFIFO(path.stat().st_mode) else "a device or socket"
        raise UnsupportedFormat(f"not a regular file ({kind}); rina-logs reads log files and bag folders", path=path)
    if path.stat().st_size == 0:
        raise CorruptLog("file is empty (0 bytes)", path=path)
    suffix = path.suffix.lower()
    if suffix in (".bag", ".db3"):
        return "rosbag"
    if suffix == ".mcap":
        return "mcap"
    if suffix == ".csv":
        return "csv"
    if suffix == ".lcm" or path.name.startswith("lcmlog") or _starts_with(path, LCM_MAGIC):
        return "lcm"  # lcm-logger names its files lcmlog-YYYY-MM-DD.NN: the extension is a counter
    raise UnsupportedFormat(
        f"unsupported extension {path.suffix or '(none)'!r}; rina-logs reads "
        f"{', '.join(LOG_SUFFIXES)} files and ROS 2 bag folders",
        path=path,
    )


LCM_MAGIC = b"\xed\xa1\xda\x01"  # the sync word every LCM log event starts with


def _starts_with(path: Path, magic: bytes) -> bool:
    try:
        with open(path, "rb") as fh:
            return fh.read(len(magic)) == magic
    except OSError:
        return False


def orphan_storage(folder: Path) -> list[str]:
    """Return storage files named like the folder's own bag (``<folder>_0.db3``) when metadata.yaml is gone."""
    if (folder / "metadata.yaml").is_file():
        return []
    prefix = f"{folder.name}_"
    return sorted(
        p.name
        for p in folder.iterdir()
        if p.suffix in (".db3", ".mcap") and p.stem.startswith(prefix) and p.stem[len(prefix) :].isdigit()
    )


def check_magic(path: Path) -> None:
    """Raise if the file's first bytes contradict its extension (a renamed or truncated file)."""
    expected = {".bag": b"#ROSBAG V2.0\n", ".mcap": b"\x89MCAP0\r\n", ".db3": b"SQLite format 3\x00", ".lcm": LCM_MAGIC}
    magic = expected.get(path.suffix.lower())
    if magic is None or path.is_dir():
        return
    with open(path, "rb") as fh:
        head = fh.read(len(magic))
    if head != magic:
        raise UnsupportedFormat(f"file does not start like a {path.suffix} file (first bytes {head[:8]!r})", path=path)
