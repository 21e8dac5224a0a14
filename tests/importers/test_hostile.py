"""Hostile and off-spec files (issue 13.3): each one a typed, one-line error naming the file, or a clean import.

Every file is made here from a log the project's own writers produced, then broken on purpose.
"""

from __future__ import annotations

import os
import re
import shutil
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from rina_logs.errors import ConfigError, CorruptLog, RinaLogsError, SchemaError, UnsupportedFormat
from rina_logs.importers.pipeline import import_log, summarize_log
from rina_logs.importers.presets import get_preset
from rina_logs.importers.topicmap import load_topic_map
from rina_logs.replay.twin.writers import write_log
from rina_logs.run import PARQUET_META_KEY, read_run, write_run

ROS2 = get_preset("ros2-standard")


@pytest.fixture(scope="module")
def logs(tmp_path_factory: pytest.TempPathFactory, session_streams) -> dict[str, Path]:  # type: ignore[no-untyped-def]
    """Return one clean 0.4 s log per format (written once for the module)."""
    src = tmp_path_factory.mktemp("clean")
    s = session_streams(extras=False)
    out = {fmt: write_log(src / f"good.{fmt}", s) for fmt in ("mcap", "csv")}
    out["ros2-mcap"] = write_log(src / "bag_mcap", s, fmt="ros2-mcap")
    out["ros2-sqlite3"] = write_log(src / "bag_sqlite", s, fmt="ros2-sqlite3")
    return out


def _copy(src: Path, dst: Path) -> Path:
    if src.is_dir():
        shutil.copytree(src, dst)
    else:
        shutil.copy(src, dst)
    return dst


def _both(path: Path) -> None:
    """Assert that inspect's and import's readers both raise a typed error naming ``path`` (or import cleanly)."""
    for call in (summarize_log, lambda p: import_log(p, ROS2)):
        try:
            call(path)
        except RinaLogsError as err:
            assert str(path) in str(err), err
            assert "\n" not in str(err), err


def _storage(bag: Path) -> Path:
    return next(p for p in bag.iterdir() if p.suffix in (".db3", ".mcap"))


def _edit_yaml(bag: Path, old: str, new: str) -> None:
    meta = bag / "metadata.yaml"
    text = meta.read_text()
    assert old in text, text
    meta.write_text(text.replace(old, new, 1))


@pytest.mark.parametrize("kind", ["ros2-mcap", "ros2-sqlite3"])
def test_zeroed_4k_block_in_ros2_bag(tmp_path: Path, logs: dict[str, Path], kind: str) -> None:
    """A zeroed 4 KiB block (MemoryError from the mcap storage before): an error naming the bag, or its valid part."""
    for where in (0.1, 0.5, 0.9):
        bag = _copy(logs[kind], tmp_path / f"z{int(where * 10)}")
        f = _storage(bag)
        data = bytearray(f.read_bytes())
        i = int(len(data) * where) // 4096 * 4096
        data[i : i + 4096] = bytes(4096)
        f.write_bytes(bytes(data))
        _both(bag)


def test_truncated_sqlite3_bag(tmp_path: Path, logs: dict[str, Path]) -> None:
    """A cut sqlite3 bag (apsw.CorruptError before) imports its valid start, with the damage in the metadata."""
    bag = _copy(logs["ros2-sqlite3"], tmp_path / "cut")
    f = _storage(bag)
    f.write_bytes(f.read_bytes()[: f.stat().st_size // 2])
    summary = summarize_log(bag)
    assert any(n.startswith("damaged file: damage at byte") for n in summary.notes), summary.notes
    run = import_log(bag, ROS2)
    clean = import_log(logs["ros2-sqlite3"], ROS2)
    assert 0.3 * len(clean) <= len(run) < len(clean)
    damaged = run.meta.stages[0].params["damaged_source"]
    assert isinstance(damaged, dict) and damaged["messages_recovered"] > 0
    np.testing.assert_array_equal(run.table["q_FR_hip"], clean.table["q_FR_hip"][: len(run)])


@pytest.mark.parametrize(
    ("old", "new", "match"),
    [
        ("topic_metadata:", "topic_metadata: oops\n    was:", r"topic_metadata = 'oops' is not dict"),
        ("version: 9", "version: -5", r"rosbag2 version -5 is not one rina-logs reads"),
        ("version: 9", "version: nine", r"version = 'nine' is not int"),
        ("compression_mode: ''", "compression_mode: FILE", r"compression_mode 'FILE', but .* is not zstd-compressed"),
        ("relative_file_paths:", "relative_file_paths: 5\n  was:", r"relative_file_paths = 5 is not list"),
    ],
)
def test_mangled_metadata_yaml(tmp_path: Path, logs: dict[str, Path], old: str, new: str, match: str) -> None:
    bag = _copy(logs["ros2-sqlite3"], tmp_path / "bag")
    _edit_yaml(bag, old, new)
    if "compression_mode" in new:
        _edit_yaml(bag, "compression_format: ''", "compression_format: zstd")
    for call in (summarize_log, lambda p: import_log(p, ROS2)):
        with pytest.raises((CorruptLog, UnsupportedFormat), match=match) as info:
            call(bag)
        assert str(bag) in str(info.value)


def test_billion_laughs_and_huge_metadata_are_refused_fast(tmp_path: Path, logs: dict[str, Path]) -> None:
    bag = _copy(logs["ros2-sqlite3"], tmp_path / "lol")
    lol = "a: &a [x,x,x,x,x,x,x,x,x,x]\n" + "".join(
        f"{chr(98 + i)}: &{chr(98 + i)} [" + ",".join([f"*{chr(97 + i)}"] * 10) + "]\n" for i in range(8)
    )
    (bag / "metadata.yaml").write_text(lol)
    assert len(lol) < 1200
    t0 = time.perf_counter()
    with pytest.raises(CorruptLog, match=r"metadata\.yaml expands to more than \d+ nodes"):
        summarize_log(bag)
    with pytest.raises(CorruptLog, match=r"metadata\.yaml expands to more than \d+ nodes"):
        import_log(bag, ROS2)
    (bag / "metadata.yaml").write_text("a: " + "x" * (50 << 20) + "\n")  # a 50 MB scalar
    with pytest.raises(CorruptLog, match=r"metadata\.yaml is 52428804 bytes; refusing more than \d+"):
        summarize_log(bag)
    assert time.perf_counter() - t0 < 10.0


def test_run_metadata_types_checked_at_read(tmp_path: Path, logs: dict[str, Path]) -> None:
    """``sample_rate_hz: "fast"`` (TypeError in inspect/estimate/view before) is one SchemaError at read."""
    good = write_run(import_log(logs["mcap"], ROS2), tmp_path / "good.parquet")
    table = pq.read_table(good)
    for key, value, match in [
        ("sample_rate_hz", "fast", r"metadata\.sample_rate_hz = 'fast' is not float"),
        ("sample_rate_hz", -250.0, r"sample_rate_hz = -250\.0 is negative or not finite"),
        ("terrain", 5, r"metadata\.terrain = 5 is not str"),
        ("notes", "x", r"metadata\.notes = 'x' is not list"),
    ]:
        import json

        meta = json.loads(table.schema.metadata[PARQUET_META_KEY])
        meta[key] = value
        bad = tmp_path / f"bad_{key}.parquet"
        pq.write_table(table.replace_schema_metadata({**table.schema.metadata, PARQUET_META_KEY: json.dumps(meta)}),
                       bad)  # fmt: skip
        with pytest.raises(SchemaError, match=match) as info:
            read_run(bad)
        assert str(bad) in str(info.value)


def test_parquet_byte_flips_are_errors_or_identical(tmp_path: Path, logs: dict[str, Path]) -> None:
    """Page checksums: a flipped byte anywhere in a Run is an error or changes nothing, never a different number."""
    good = write_run(import_log(logs["mcap"], ROS2), tmp_path / "good.parquet")
    clean = read_run(good).table
    data = good.read_bytes()
    rng = np.random.default_rng(3)
    errors = 0
    for n, i in enumerate([*sorted(rng.choice(len(data) - 8, 40, replace=False)), len(data) // 3]):
        flipped = bytearray(data)
        flipped[int(i)] ^= 1 << int(rng.integers(8))
        path = tmp_path / f"f{n}.parquet"
        path.write_bytes(bytes(flipped))
        try:
            table = read_run(path).table
        except SchemaError as err:
            assert str(path) in str(err)
            errors += 1
            continue
        assert table.equals(clean), f"byte {i} flipped gives different values"
    assert errors >= 30


def test_csv_off_spec(tmp_path: Path, logs: dict[str, Path]) -> None:
    lines = logs["csv"].read_text().splitlines(keepends=True)
    n = sum(1 for ln in lines if ln[:1].isdigit())
    cases = {
        "extra.csv": (lambda ls: [*ls[:5], ls[5].rstrip("\n") + ",7\n", *ls[6:]],
                      r"line 6 has 66 fields, the header 65"),
        "semi.csv": (lambda ls: [ls[0], *(ln.replace(",", ";") for ln in ls[1:])], r"delimiter looks like ';'"),
        "tab.csv": (lambda ls: [ls[0], *(ln.replace(",", "\t") for ln in ls[1:])], r"delimiter looks like '\\t'"),
        "dup.csv": (lambda ls: [ls[0], ls[1].replace("q_FL_hip", "q_FR_hip"), *ls[2:]],
                    r"names column 'q_FR_hip' twice"),
    }  # fmt: skip
    assert lines[0].startswith("# rina_logs:")
    for name, (edit, match) in cases.items():
        path = tmp_path / name
        path.write_text("".join(edit(lines)))
        with pytest.raises(CorruptLog, match=match) as info:
            import_log(path, ROS2)
        assert str(info.value).startswith(f"{path}: ")
    bom = tmp_path / "bom.csv"
    bom.write_bytes(b"\xef\xbb\xbf" + logs["csv"].read_bytes())
    assert len(import_log(bom, ROS2)) == n == len(import_log(logs["csv"], ROS2))


def test_csv_absurd_stamps(tmp_path: Path, logs: dict[str, Path]) -> None:
    lines = logs["csv"].read_text().splitlines(keepends=True)
    for row, value, match in [(50, "9000000000000000000", r"beyond the year 2100"),
                              (50, "1800000000000000000", r"message 48 lies .* s from its neighbours")]:  # fmt: skip
        edited = list(lines)
        edited[row] = value + edited[row][edited[row].index(",") :]
        path = tmp_path / f"stamp{value[:2]}.csv"
        path.write_text("".join(edited))
        with pytest.raises(CorruptLog, match=match) as info:
            import_log(path, ROS2)
        assert str(path) in str(info.value)


def test_special_files(tmp_path: Path) -> None:
    fifo = tmp_path / "pipe.bag"
    os.mkfifo(fifo)
    for call in (summarize_log, lambda p: import_log(p, ROS2)):
        with pytest.raises(UnsupportedFormat, match=r"not a regular file \(a FIFO\)"):
            call(fifo)
    if Path("/dev/urandom").exists():
        with pytest.raises(UnsupportedFormat, match=r"/dev/urandom: not a regular file \(a device or socket\)"):
            summarize_log("/dev/urandom")
    with pytest.raises(ConfigError, match=r"topic map is not a regular file"):
        load_topic_map(tmp_path)
    bad = tmp_path / "map.toml"
    bad.write_bytes(b"\xff\xfe[topics")
    with pytest.raises(ConfigError, match=re.escape(f"{bad}: topic map is not valid TOML")):
        load_topic_map(bad)


def test_unitree_without_cmd_vel(tmp_path: Path, unitree_log) -> None:  # type: ignore[no-untyped-def]
    path, *_ = unitree_log(tmp_path, ros1=True, cmd_vel=False)
    run = import_log(path, get_preset("unitree-sdk"))
    assert not any(c.startswith("cmd_") for c in run.table.columns)
    assert any(n.startswith("no commanded velocity") and "tracking metrics" in n for n in run.meta.notes)
    assert len(run) == 60


def test_csv_map_reading_one_column_twice(tmp_path: Path, logs: dict[str, Path]) -> None:
    """Found by the fuzz campaign: a map naming column 5 by index and by name gave an AttributeError."""
    names = ", ".join(
        f'"q_{j}"'
        for j in (
            "FR_hip",
            "FR_thigh",
            "FR_calf",
            "FL_hip",
            "FL_thigh",
            "FL_calf",
            "RR_hip",
            "RR_thigh",
            "RR_calf",
            "RL_hip",
            "RL_thigh",
            "RL_calf",
        )
    )
    text = f'name = "m"\nclock = "js"\n[csv]\ntime = "t_ns"\n[topics.js]\ntopic = ""\nstamp = "log"\nq = [{names}]\n'
    bad = tmp_path / "map.toml"
    bad.write_text(text.replace('"q_FR_hip"', '"5"'))  # column 5 is q_FL_thigh, listed again by name
    with pytest.raises(ConfigError, match=r"field 'q' reads CSV column 'q_FL_thigh' twice") as info:
        import_log(logs["csv"], load_topic_map(bad))
    assert str(logs["csv"]) in str(info.value)
    good = tmp_path / "good.toml"
    good.write_text(text)
    assert len(import_log(logs["csv"], load_topic_map(good))) == len(import_log(logs["csv"], ROS2))
