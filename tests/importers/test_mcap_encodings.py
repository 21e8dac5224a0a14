"""Bare MCAP through the mcap library: JSON and protobuf channels import, unknown encodings are named and skipped."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from mcap.writer import Writer

from rina_logs.errors import MissingTopic
from rina_logs.importers.pipeline import import_log, summarize_log
from rina_logs.importers.topicmap import parse_topic_map
from rina_logs.run import JOINT_NAMES

T0 = 1_600_000_000_000_000_000
N = 40


def _imu_proto() -> tuple[type, bytes]:
    """Return a protobuf message class built at run time and its FileDescriptorSet bytes."""
    fdp = descriptor_pb2.FileDescriptorProto(name="rina_test_imu.proto", package="rina_test", syntax="proto3")
    msg = fdp.message_type.add(name="Imu")
    for i, name in enumerate(("qw", "qx", "qy", "qz", "gx", "gy", "gz", "ax", "ay", "az"), start=1):
        msg.field.add(name=name, number=i, type=descriptor_pb2.FieldDescriptorProto.TYPE_DOUBLE,
                      label=descriptor_pb2.FieldDescriptorProto.LABEL_OPTIONAL)  # fmt: skip
    pool = descriptor_pool.DescriptorPool()
    pool.Add(fdp)
    cls = message_factory.GetMessageClass(pool.FindMessageTypeByName("rina_test.Imu"))
    return cls, descriptor_pb2.FileDescriptorSet(file=[fdp]).SerializeToString()


def _write(path: Path) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(5)
    q = rng.normal(0, 1, (N, 12))
    imu = rng.normal(0, 1, (N, 10))
    imu[:, :4] /= np.linalg.norm(imu[:, :4], axis=1, keepdims=True)
    order = np.random.default_rng(2).permutation(12)
    imu_cls, fds = _imu_proto()
    with open(path, "wb") as fh:
        w = Writer(fh)
        w.start(profile="", library="test")
        js = w.register_schema(name="Joints", encoding="jsonschema", data=b'{"type": "object"}')
        pb = w.register_schema(name="rina_test.Imu", encoding="protobuf", data=fds)
        odd = w.register_schema(name="Example", encoding="c", data=b"4 5 6")
        c_js = w.register_channel(topic="/joints", message_encoding="json", schema_id=js)
        c_pb = w.register_channel(topic="/imu_pb", message_encoding="protobuf", schema_id=pb)
        c_odd = w.register_channel(topic="/mystery", message_encoding="a", schema_id=odd)
        for i in range(N):
            t = T0 + i * 5_000_000
            body = {"header": {"stamp": {"sec": t // 10**9, "nanosec": t % 10**9}},
                    "name": [JOINT_NAMES[j] + "_joint" for j in order], "position": q[i, order].tolist()}  # fmt: skip
            w.add_message(c_js, log_time=t, data=json.dumps(body).encode(), publish_time=t)
            fields = dict(zip(("qw", "qx", "qy", "qz", "gx", "gy", "gz", "ax", "ay", "az"), imu[i], strict=True))
            w.add_message(c_pb, log_time=t, data=imu_cls(**fields).SerializeToString(), publish_time=t)
            w.add_message(c_odd, log_time=t, data=b"\x01\x02\x03", publish_time=t)
        w.finish()
    return {"q": q, "imu": imu}


MAP = {
    "name": "mixed-encodings",
    "clock": "joints",
    "topics": {
        "joints": {"topic": "/joints", "names": "name", "q": "position"},
        "imu": {"topic": "/imu_pb", "stamp": "log", "imu_quat": ["qw", "qx", "qy", "qz"],
                "imu_gyro": ["gx", "gy", "gz"], "imu_acc": ["ax", "ay", "az"]},
    },
}  # fmt: skip


def test_json_and_protobuf_channels_import_and_unknown_is_skipped(tmp_path: Path) -> None:
    path = tmp_path / "mixed.mcap"
    truth = _write(path)
    run = import_log(path, parse_topic_map(MAP))
    np.testing.assert_array_equal(run.array("q"), truth["q"])
    np.testing.assert_array_equal(run.array("imu_quat"), truth["imu"][:, :4])
    np.testing.assert_array_equal(run.array("imu_acc"), truth["imu"][:, 7:])
    summary = summarize_log(path)
    mystery = summary.topic("/mystery")
    assert mystery is not None and mystery.count == N
    assert mystery.skipped == "message encoding 'a' with schema encoding 'c' is not supported"
    assert summary.topic("/joints").encoding == "json"  # type: ignore[union-attr]
    assert summary.topic("/imu_pb").skipped is None  # type: ignore[union-attr]


def test_mapping_an_undecodable_channel_names_the_reason(tmp_path: Path) -> None:
    path = tmp_path / "mixed.mcap"
    _write(path)
    tmap = parse_topic_map({**MAP, "topics": {**MAP["topics"], "odd": {"topic": "/mystery", "cmd": "x"}}})
    with pytest.raises(MissingTopic, match=r"topic '/mystery' cannot be decoded: message encoding 'a'"):
        import_log(path, tmap)
