"""The column-wise CDR serialiser gives, message for message, the bytes of rosbags' serialize_cdr."""

from __future__ import annotations

import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore

from rina_logs.replay.twin.cdr_columns import CdrColumns, stream_rows, string_row
from rina_logs.replay.twin.scenarios import get_scenario
from rina_logs.replay.twin.sim import simulate
from rina_logs.replay.twin.writers import _messages


@pytest.fixture(scope="module")
def streams():  # type: ignore[no-untyped-def]
    log = simulate(get_scenario("mount").with_overrides(twin="go1"), duration=0.3)
    return log.streams()


def test_every_message_of_every_high_rate_stream_is_serialize_cdr(streams) -> None:  # type: ignore[no-untyped-def]
    ts = get_typestore(Stores.ROS2_HUMBLE)
    topics = _messages(ts, streams, ros1=False)
    rows = stream_rows(streams)
    assert set(rows) == {"/joint_states", "/joint_commands", "/imu", "/cmd_vel", "/foot_contacts", "/ground_truth/odom"}
    for topic, fast in rows.items():
        msgtype, messages = topics[topic]
        ref = [bytes(ts.serialize_cdr(msg, msgtype)) for _, msg in messages]
        assert len(fast) == len(ref) == (15 if topic == "/cmd_vel" else 150), topic  # cmd_vel at 50 Hz
        assert fast == ref, topic


def test_a_string_message_is_serialize_cdr() -> None:
    ts = get_typestore(Stores.ROS2_HUMBLE)
    for text in ["", "a", "abcd", '{"k": [1, 2], "name": "7.5lb-FL"}', "\u00e9t\u00e9 \u2603"]:
        msg = ts.types["std_msgs/msg/String"](data=text)
        assert string_row(text) == bytes(ts.serialize_cdr(msg, "std_msgs/msg/String")), text


def test_odd_values_keep_their_bits_and_strings_pad_to_four() -> None:
    ts = get_typestore(Stores.ROS2_HUMBLE)
    t = ts.types
    values = np.array([[-0.0, np.nan, np.inf, 5e-324, -1.5, 1e308, 2.0, 3.0]])
    b = CdrColumns(1)
    b.header(np.array([3_000_000_007]), "ab")  # a 3-byte string: the next count is padded
    b.u32(2)
    b.string("x")
    b.string("long_name")
    b.f64_sequence(values[:, :4], 4)
    b.f64_sequence(None, 0)
    b.f64_sequence(values[:, 4:], 4)
    header = t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](sec=3, nanosec=7), frame_id="ab")
    msg = t["sensor_msgs/msg/JointState"](
        header=header, name=["x", "long_name"], position=values[0, :4], velocity=np.zeros(0), effort=values[0, 4:]
    )
    assert b.rows() == [bytes(ts.serialize_cdr(msg, "sensor_msgs/msg/JointState"))]


def test_a_stream_with_no_messages_gives_no_rows() -> None:
    """A log may lack every message of one stream (a silent IMU): the builder returns no rows, not an error."""
    b = CdrColumns(0)
    b.header(np.zeros(0, dtype=np.int64), "imu")
    b.column(np.zeros((0, 4)), "<f8")
    b.zeros_f64(9)
    assert b.rows() == []
