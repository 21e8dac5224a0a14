"""The bulk MCAP writer gives byte for byte the file the mcap library's writer writes fed one message at a time."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer
from rosbags.typesys import Stores, get_typestore

from rina_logs.errors import ConfigError
from rina_logs.replay.twin.mcap_file import Stream, write_mcap
from rina_logs.replay.twin.ros2_schemas import FIELDS, ros2_msgdef
from rina_logs.replay.twin.scenarios import get_scenario
from rina_logs.replay.twin.sim import simulate
from rina_logs.replay.twin.writers import LogStreams, _merged, _messages, write_log


@pytest.mark.parametrize("msgtype", sorted(FIELDS))
def test_schema_texts_are_rosbags_humble_msgdefs(msgtype: str) -> None:
    ts = get_typestore(Stores.ROS2_HUMBLE)
    assert ros2_msgdef(msgtype) == ts.generate_msgdef(msgtype, ros_version=2)[0]


def library_bytes(streams: list[Stream], chunk_size: int = 1024 * 1024) -> bytes:
    """Return what mcap.writer.Writer writes for ``streams`` merged by time (the twin's writer before mcap_file)."""
    fh = io.BytesIO()
    writer = Writer(fh, compression=CompressionType.ZSTD, chunk_size=chunk_size)
    writer.start(profile="ros2", library="rina-logs")
    schemas: dict[str, int] = {}
    channels: dict[str, int] = {}
    for s in streams:
        if s.schema_name not in schemas:
            schemas[s.schema_name] = writer.register_schema(name=s.schema_name, encoding="ros2msg", data=s.schema_data)
        channels[s.topic] = writer.register_channel(s.topic, "cdr", schemas[s.schema_name])
    topics = {s.topic: (s.schema_name, zip(np.asarray(s.log_ns).tolist(), s.data, strict=True)) for s in streams}
    for seq, (topic, tn, data) in enumerate(_merged(topics)):  # type: ignore[arg-type]
        writer.add_message(channels[topic], log_time=tn, data=data, publish_time=tn, sequence=seq & 0xFFFFFFFF)
    writer.finish()  # type: ignore[no-untyped-call]
    return fh.getvalue()


def bulk_bytes(streams: list[Stream], chunk_size: int = 1024 * 1024) -> bytes:
    fh = io.BytesIO()
    write_mcap(fh, streams, chunk_size=chunk_size)
    return fh.getvalue()


def stream(topic: str, schema: str, t_ns: list[int] | np.ndarray, sizes: list[int] | int, seed: int = 0) -> Stream:
    rng = np.random.default_rng(seed)
    n = len(t_ns)
    lengths = [sizes] * n if isinstance(sizes, int) else sizes
    data = [rng.bytes(k) for k in lengths]
    return Stream(topic, schema, f"# {schema}\nfloat64 x\n".encode(), np.asarray(t_ns, dtype=np.int64), data)


@pytest.fixture(scope="module")
def twin_streams() -> LogStreams:
    return simulate(get_scenario("7.5lb-FL").with_overrides(twin="go1"), duration=0.4).streams()


def test_a_twin_log_is_the_library_writers_file(twin_streams: LogStreams, tmp_path: Path) -> None:
    out = write_log(tmp_path / "twin.mcap", twin_streams)
    ts = get_typestore(Stores.ROS2_HUMBLE)
    topics = _messages(ts, twin_streams, ros1=False)  # rosbags' message objects, one at a time
    fh = io.BytesIO()
    writer = Writer(fh, compression=CompressionType.ZSTD)
    writer.start(profile="ros2", library="rina-logs")
    schemas: dict[str, int] = {}
    channels: dict[str, int] = {}
    for topic, (mt, _) in topics.items():
        if mt not in schemas:
            schemas[mt] = writer.register_schema(mt, "ros2msg", ts.generate_msgdef(mt, ros_version=2)[0].encode())
        channels[topic] = writer.register_channel(topic, "cdr", schemas[mt])
    types = {topic: mt for topic, (mt, _) in topics.items()}
    for seq, (topic, tn, msg) in enumerate(_merged(topics)):
        writer.add_message(channels[topic], tn, bytes(ts.serialize_cdr(msg, types[topic])), tn, seq & 0xFFFFFFFF)
    writer.finish()  # type: ignore[no-untyped-call]
    assert out.read_bytes() == fh.getvalue()
    with open(out, "rb") as f:
        stats = make_reader(f).get_summary().statistics  # type: ignore[union-attr]
    assert stats is not None and stats.message_count == 5 * 200 + 20 + 1  # 500 Hz streams, 50 Hz cmd_vel, metadata


@pytest.mark.parametrize("chunk_size", [1024 * 1024, 20_000, 4096, 200, 1, 0])
def test_chunks_split_where_the_library_splits_them(twin_streams: LogStreams, chunk_size: int) -> None:
    ts = get_typestore(Stores.ROS2_HUMBLE)
    streams = []
    for topic, (mt, messages) in _messages(ts, twin_streams, ros1=False).items():
        pairs = [(tn, bytes(ts.serialize_cdr(msg, mt))) for tn, msg in messages]
        data = [d for _, d in pairs]
        streams.append(Stream(topic, mt, ts.generate_msgdef(mt, ros_version=2)[0].encode(),
                              np.array([t for t, _ in pairs], dtype=np.int64), data))  # fmt: skip
    got = bulk_bytes(streams, chunk_size)
    assert got == library_bytes(streams, chunk_size)
    summary = make_reader(io.BytesIO(got)).get_summary()
    assert summary is not None
    chunks = len(summary.chunk_indexes)
    if chunk_size == 1024 * 1024:
        assert chunks == 1  # 0.4 s of log: ≈ 130 kB
    elif chunk_size <= 1:  # every message takes its chunk over the limit: one message per chunk
        assert chunks == sum(len(s.data) for s in streams)
    else:
        assert 1 < chunks < sum(len(s.data) for s in streams)


CASES = {
    "ties across channels keep channel order": [
        stream("/a", "A", [0, 10, 10, 20], 12),
        stream("/b", "B", [10, 10, 20, 20], 7, 1),
    ],
    "a channel without messages, a schema shared": [
        stream("/a", "A", [5, 6, 7], [3, 300, 30]),
        stream("/none", "B", [], 1),
        stream("/c", "A", [6], 9, 2),
    ],
    "no messages at all": [stream("/a", "A", [], 1), stream("/b", "B", [], 1)],
    "no channels": [],
    "stamps going back inside a stream": [
        stream("/a", "A", [50, 40, 60, 10, 70], 16),
        stream("/b", "B", [45, 45, 5], [1, 2000, 3], 3),
    ],
    "variable sizes, large times": [
        stream("/a", "A", np.arange(300) * 3_000_000 + 1_700_000_000_000_000_000, list(range(1, 301)), 4),
        stream("/b", "B", np.arange(40) * 20_000_000 + 1_700_000_000_000_000_000, 5000, 5),
    ],
}


@pytest.mark.parametrize("name", sorted(CASES))
@pytest.mark.parametrize("chunk_size", [1024 * 1024, 1000, 1])
def test_edge_cases_match_the_library(name: str, chunk_size: int) -> None:
    streams = CASES[name]
    assert bulk_bytes(streams, chunk_size) == library_bytes(streams, chunk_size)


def test_a_schema_larger_than_a_chunk_still_gets_its_messages() -> None:
    big = Stream("/x", "X", b"#" * 5000, np.arange(20, dtype=np.int64), [b"abc"] * 20)
    for chunk_size in (1000, 4096):
        got = bulk_bytes([big], chunk_size)
        assert got == library_bytes([big], chunk_size)
        assert [m.data for _, _, m in make_reader(io.BytesIO(got)).iter_messages()] == [b"abc"] * 20


def test_negative_times_and_ragged_streams_are_errors() -> None:
    with pytest.raises(ConfigError, match=r"MCAP stream /a: log time -3 ns is negative"):
        bulk_bytes([stream("/a", "A", [0, -3], 4)])
    ragged = Stream("/r", "R", b"", np.array([1, 2, 3], dtype=np.int64), [b"x"])
    with pytest.raises(ConfigError, match=r"MCAP stream /r: 1 messages but 3 log times"):
        bulk_bytes([ragged])
