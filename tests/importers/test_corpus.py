"""Recorded files no one on this project wrote (../shared/corpus): topics and counts as its README states."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest

from rina_logs.cli import main
from rina_logs.importers.rosbag import raw_table

TURTLESIM = {
    "/rosout": 10, "/tf": 2688, "/tf_static": 1, "/turtle1/cmd_vel": 357, "/turtle1/color_sensor": 1351,
    "/turtle1/pose": 1344, "/turtle2/cmd_vel": 208, "/turtle2/color_sensor": 1344, "/turtle2/pose": 1344,
}  # fmt: skip


def inspect_json(capsys: pytest.CaptureFixture[str], path: Path) -> dict:  # type: ignore[type-arg]
    code = main(["inspect", "--json", str(path)])
    out = capsys.readouterr()
    assert code == 0, out.err
    return json.loads(out.out)  # type: ignore[no-any-return]


def expect_error(capsys: pytest.CaptureFixture[str], argv: list[str], pattern: str) -> str:
    code = main(argv)
    err = capsys.readouterr().err
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    assert pd.Series(lines).str.contains(pattern, regex=True).all(), lines[0]
    return lines[0]


@pytest.mark.parametrize("name", ["example.bag", "example-bz2.bag"])
def test_turtlesim_bags(corpus: Path, capsys, name: str) -> None:
    d = inspect_json(capsys, corpus / "ros1" / name)
    counts = {t["topic"]: t["count"] for t in d["topics"]}
    assert counts == TURTLESIM and sum(counts.values()) == 8647
    conns = {t["topic"]: t["connections"] for t in d["topics"]}
    if name == "example.bag":  # the README's 12 connections; the bz2 copy was re-written with one per topic
        assert sum(conns.values()) == 12 and conns["/rosout"] == 3 and conns["/tf"] == 2
    else:
        assert sum(conns.values()) == 9
    assert d["duration_s"] == pytest.approx(21.7, abs=0.05)
    types = {t["type"] for t in d["topics"]}
    assert {"rosgraph_msgs/msg/Log", "turtlesim/msg/Pose", "tf/msg/tfMessage", "tf2_msgs/msg/TFMessage",
            "geometry_msgs/msg/Twist"} <= types  # fmt: skip


def test_bz2_bag_equals_plain_bag(corpus: Path) -> None:
    for topic in ("/turtle1/pose", "/turtle1/cmd_vel"):
        plain = raw_table(corpus / "ros1" / "example.bag", topic)
        bz2 = raw_table(corpus / "ros1" / "example-bz2.bag", topic)
        pd.testing.assert_frame_equal(plain, bz2)


def test_talker_bags_equal_in_both_storages(corpus: Path, capsys) -> None:
    folders = [corpus / "ros2" / f"rosbag2_py_test_resources_{s}_talker" for s in ("mcap", "sqlite3")]
    listings = [inspect_json(capsys, f) for f in folders]
    for d in listings:
        assert {t["topic"]: t["count"] for t in d["topics"]} == {"/topic": 10, "/rosout": 10, "/parameter_events": 0}
        assert {t["topic"]: t["type"] for t in d["topics"]}["/topic"] == "std_msgs/msg/String"
    for topic in ("/topic", "/rosout"):
        tables = [raw_table(f, topic) for f in folders]
        assert len(tables[0]) == 10
        pd.testing.assert_frame_equal(tables[0], tables[1])
    assert raw_table(folders[0], "/topic")["data"].tolist() == [f"Hello, world! {i}" for i in range(10)]


def test_cdr_test_bags_every_primitive(corpus: Path, capsys) -> None:
    folders = [corpus / "ros2" / f"rosbag2_tests_resources_{s}_cdr_test" for s in ("mcap", "sqlite3")]
    for f in folders:
        d = inspect_json(capsys, f)
        assert {t["topic"]: (t["type"], t["count"]) for t in d["topics"]} == {
            "/array_topic": ("test_msgs/msg/Arrays", 4), "/test_topic": ("test_msgs/msg/BasicTypes", 3)}  # fmt: skip
    for topic in ("/test_topic", "/array_topic"):
        a, b = (raw_table(f, topic) for f in folders)
        pd.testing.assert_frame_equal(a, b)
    basic = raw_table(folders[0], "/test_topic")
    assert {"bool_value", "float64_value", "int64_value", "uint64_value"} <= set(basic.columns)


def test_wrong_rmw_is_refused(corpus: Path, capsys, tmp_path: Path) -> None:
    bag = corpus / "ros2" / "rosbag2_tests_resources_mcap_wrong_rmw_test"
    for argv in (["inspect", str(bag)], ["import", str(bag), "--out", str(tmp_path / "out")]):
        expect_error(capsys, argv, r"[Ss]erialization format.*wrong_format")


def test_empty_bag_is_a_clear_error(corpus: Path, capsys, tmp_path: Path) -> None:
    bag = corpus / "ros2" / "ros2bag_test_resources_empty_bag"
    expect_error(capsys, ["inspect", str(bag)], r"empty_bag: log holds no messages")
    expect_error(capsys, ["import", str(bag), "--out", str(tmp_path / "out")],
                 r"empty_bag: topic '/joint_states'|empty_bag: log has no topic '/joint_states'")  # fmt: skip


@pytest.mark.parametrize("name", ["TenMessages.mcap", "TenMessages-ch-chx-mx-pad-rch-rsh-st-sum.mcap"])
def test_mcap_conformance_unknown_encoding_reported(corpus: Path, capsys, name: str) -> None:
    path = corpus / "mcap" / name
    records = json.loads(path.with_suffix(".json").read_text())["records"]
    expected = sum(1 for r in records if r["type"] == "Message")
    d = inspect_json(capsys, path)
    assert [(t["topic"], t["count"], t["encoding"]) for t in d["topics"]] == [("example", expected, "a")]
    assert d["topics"][0]["skipped"] == "message encoding 'a' with schema encoding 'c' is not supported"
    assert d["notes"] == ["channel 'example' skipped: message encoding 'a' with schema encoding 'c' is not supported"]


def test_corpus_logs_without_joint_states_fail_naming_the_topic(corpus: Path, capsys, tmp_path: Path) -> None:
    bag = corpus / "ros1" / "example.bag"
    line = expect_error(capsys, ["import", str(bag), "--out", str(tmp_path / "out")],
                        r"log has no topic '/joint_states'")  # fmt: skip
    assert "/turtle1/pose (turtlesim/msg/Pose)" in line
