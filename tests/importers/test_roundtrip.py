"""Round trips: logs written in tmp_path in every format import to the values written (bit-exact on one clock)."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
from rosbags.rosbag1 import Writer as Writer1
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from ruamel.yaml import YAML

from rina_logs.errors import MissingField, MissingTopic
from rina_logs.files import sha256_file
from rina_logs.importers.pipeline import import_log
from rina_logs.importers.presets import get_preset
from rina_logs.importers.topicmap import parse_topic_map
from rina_logs.replay.twin.writers import LogStreams, write_log
from rina_logs.run import JOINT_NAMES, read_run, write_run
from rina_logs.spatial import quat_rotate

FORMATS = [
    ("log.mcap", None), ("log.db3", None), ("log.bag", None), ("log.csv", None), ("bag_mcap", "ros2-mcap"),
    ("bag_sqlite", "ros2-sqlite3"), ("bz2.bag", "bag-bz2"), ("lz4.bag", "bag-lz4"),
]  # fmt: skip


def assert_matches_streams(run, s: LogStreams) -> None:  # type: ignore[no-untyped-def]
    """Assert that an imported Run holds exactly what the streams say (one shared clock)."""
    np.testing.assert_array_equal(run.t_ns, s.joint_t_ns)
    for group, arr in (("q", s.q), ("dq", s.dq), ("tau_meas", s.tau_meas), ("tau_cmd", s.tau_cmd),
                       ("imu_quat", s.imu_quat_wxyz), ("imu_gyro", s.imu_gyro), ("imu_acc", s.imu_acc)):  # fmt: skip
        np.testing.assert_array_equal(run.array(group), arr, err_msg=group)
    # /cmd_vel at a tenth of the rate, held (zero-order) onto the joint clock
    held = np.hstack([s.cmd_lin, s.cmd_ang])[np.arange(len(s.joint_t_ns)) // 10]
    np.testing.assert_array_equal(run.array("cmd"), held)
    if s.odom_t_ns is not None:
        np.testing.assert_array_equal(run.array("gt_pos"), s.odom_pos)
        np.testing.assert_array_equal(run.array("gt_quat"), s.odom_quat_wxyz)
        np.testing.assert_array_equal(run.array("gt_angvel"), s.odom_angvel_body)
        np.testing.assert_allclose(run.array("gt_linvel"), quat_rotate(s.odom_quat_wxyz, s.odom_linvel_body),
                                   rtol=0, atol=1e-15)  # fmt: skip
        np.testing.assert_array_equal(run.array("foot_force"), s.foot_forces)
        np.testing.assert_array_equal(run.array("gt_contact"), (s.foot_forces > 5.0).astype(float))


@pytest.mark.parametrize(("name", "fmt"), FORMATS)
def test_ros2_standard_round_trip_is_bit_exact(tmp_path: Path, make_streams, name: str, fmt: str | None) -> None:
    s = make_streams()
    log = write_log(tmp_path / name, s, fmt=fmt)
    run = import_log(log, get_preset("ros2-standard"))
    assert_matches_streams(run, s)
    m = run.meta
    assert m.payload.label == "5lb-F" and m.payload.mass_kg == 2.27 and m.payload.offset_m == [0.0762, 0.0, 0.05]
    assert m.terrain == "grass"
    assert [(e.name, e.params) for e in m.effects] == [("friction", {"leg": "FR", "viscous": 0.2})]
    assert "scenario: unit-test" in m.notes
    assert m.sample_rate_hz == pytest.approx(250.0)
    assert m.gaps == [] and m.nonfinite == {}
    assert m.stages[-1].name == "import" and m.stages[-1].params["max_gap_samples"] == 10
    src = m.sources[0]
    assert src.path == str(log)
    if log.is_file():
        assert src.sha256 == sha256_file(log)
    if fmt != "csv" and not name.endswith(".csv"):
        assert src.message_counts["/joint_states"] == len(s.joint_t_ns)
        assert src.message_counts["/cmd_vel"] == len(s.cmd_vel_t_ns)
    # the Run survives the Parquet round trip unchanged
    out = write_run(run, tmp_path / "out" / "run.parquet", inputs=[log])
    back = read_run(out)
    np.testing.assert_array_equal(back.array("tau_cmd"), s.tau_cmd)
    assert back.meta.payload == m.payload


def test_rows_packed_in_many_chunks_stay_in_order(tmp_path: Path, make_streams, monkeypatch) -> None:
    import rina_logs.importers.extract as extract

    monkeypatch.setattr(extract, "CHUNK", 7)  # 100 rows -> 15 blocks per group
    s = make_streams()
    run = import_log(write_log(tmp_path / "chunks.mcap", s), get_preset("ros2-standard"))
    assert_matches_streams(run, s)


def test_joint_order_shuffled_inside_messages_is_mapped_by_name(tmp_path: Path, make_streams) -> None:
    s = make_streams(extras=False)
    perm = np.random.default_rng(3).permutation(12)
    shuffled = LogStreams(**{**s.__dict__, "joint_names": [JOINT_NAMES[i] for i in perm],  # short names: FR_hip
                             "q": s.q[:, perm], "dq": s.dq[:, perm], "tau_meas": s.tau_meas[:, perm],
                             "tau_cmd": s.tau_cmd[:, perm]})  # fmt: skip
    run = import_log(write_log(tmp_path / "shuffled.bag", shuffled), get_preset("ros2-standard"))
    np.testing.assert_array_equal(run.array("q"), s.q)
    np.testing.assert_array_equal(run.array("tau_cmd"), s.tau_cmd)


def test_missing_joint_is_one_error_naming_it(tmp_path: Path, make_streams) -> None:
    s = make_streams(extras=False)
    names = list(s.joint_names)
    names[4] = "FL_knee_joint"
    bad = LogStreams(**{**s.__dict__, "joint_names": names})
    log = write_log(tmp_path / "bad.mcap", bad)
    with pytest.raises(MissingField, match=r"joint\(s\) \['FL_thigh'\] missing from field 'name'.*FL_knee_joint"):
        import_log(log, get_preset("ros2-standard"))


def _slice(s: LogStreams, lo: int, hi: int) -> LogStreams:
    """Return the streams whose stamps fall in [lo, hi)."""
    out = dict(s.__dict__)
    for stamps, fields in (("joint_t_ns", ("q", "dq", "tau_meas")), ("cmd_t_ns", ("tau_cmd",)),
                           ("imu_t_ns", ("imu_quat_wxyz", "imu_gyro", "imu_acc")),
                           ("cmd_vel_t_ns", ("cmd_lin", "cmd_ang")), ("contacts_t_ns", ("foot_forces",)),
                           ("odom_t_ns", ("odom_pos", "odom_quat_wxyz", "odom_linvel_body",
                                          "odom_angvel_body"))):  # fmt: skip
        t = getattr(s, stamps)
        keep = (t >= lo) & (t < hi)
        out[stamps] = t[keep]
        for f in fields:
            out[f] = getattr(s, f)[keep]
    return LogStreams(**out)


def test_split_ros2_bag_imports_as_one_log(tmp_path: Path, make_streams) -> None:
    s = make_streams()
    mid = int(s.joint_t_ns[len(s.joint_t_ns) // 2])
    first = write_log(tmp_path / "split", _slice(s, 0, mid), fmt="ros2-sqlite3")
    second = write_log(tmp_path / "part2", _slice(s, mid, 2**62), fmt="ros2-sqlite3")
    shutil.move(second / "part2.db3", first / "split_1.db3")
    (first / "split.db3").rename(first / "split_0.db3")
    safe_loader = YAML(typ="safe")  # ruamel safe loader: no arbitrary objects
    meta = safe_loader.load((first / "metadata.yaml").read_text())
    other = safe_loader.load((second / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    info = meta["rosbag2_bagfile_information"]
    info["relative_file_paths"] = ["split_0.db3", "split_1.db3"]
    info["files"] = [dict(info["files"][0], path="split_0.db3"), dict(other["files"][0], path="split_1.db3")]
    info["message_count"] += other["message_count"]
    counts = {t["topic_metadata"]["name"]: t["message_count"] for t in other["topics_with_message_count"]}
    for t in info["topics_with_message_count"]:
        t["message_count"] += counts[t["topic_metadata"]["name"]]
    with open(first / "metadata.yaml", "w") as fh:
        safe_loader.dump(meta, fh)
    run = import_log(first, get_preset("ros2-standard"))
    assert_matches_streams(run, s)
    assert run.meta.sources[0].message_counts["/joint_states"] == len(s.joint_t_ns)


# --- unitree-sdk: custom types, LowState/LowCmd -------------------------------------------------------------


@pytest.mark.parametrize(("ros1", "strip"), [(True, False), (False, False), (False, True)],
                         ids=["ros1-bag", "ros2-sqlite3", "ros2-without-definitions"])  # fmt: skip
def test_unitree_sdk_lowstate_lowcmd(tmp_path: Path, unitree_log, ros1: bool, strip: bool) -> None:
    """Types from the definitions the log embeds, or from the bundled .msg files when it embeds none."""
    path, vals, quat, stamps = unitree_log(tmp_path, ros1=ros1, strip=strip)
    n = len(stamps)
    run = import_log(path, get_preset("unitree-sdk"))
    as64 = {k: v.astype(np.float64) for k, v in vals.items()}
    np.testing.assert_array_equal(run.t_ns, stamps)
    np.testing.assert_array_equal(run.array("q"), as64["q"])
    np.testing.assert_array_equal(run.array("tau_meas"), as64["tau"])
    for group, key in (("tau_ff", "ff"), ("q_des", "qd"), ("dq_des", "dqd"), ("kp", "kp"), ("kd", "kd")):
        np.testing.assert_array_equal(run.array(group), as64[key], err_msg=group)
    expected = as64["ff"] + as64["kp"] * (as64["qd"] - as64["q"]) + as64["kd"] * (as64["dqd"] - as64["dq"])
    np.testing.assert_allclose(run.array("tau_cmd"), expected, rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(run.array("imu_quat"), quat.astype(np.float64))  # Unitree order is w, x, y, z
    np.testing.assert_array_equal(run.array("cmd")[:, [0, 5]], np.tile([0.5, 0.2], (n, 1)))
    assert run.meta.payload.label == "undeclared"


def test_custom_type_from_log_through_topic_map(tmp_path: Path) -> None:
    """A message type no typestore knows: read from the definition the bag embeds, mapped by a TOML-shaped map."""
    msgdef = "string[] joint\nfloat64[] pos\nfloat64[] vel\n"
    store = get_typestore(Stores.ROS1_NOETIC)
    store.register(get_types_from_msg(msgdef, "rina_test_msgs/msg/Legs"))
    legs = store.types["rina_test_msgs/msg/Legs"]
    order = list(reversed(JOINT_NAMES))
    rng = np.random.default_rng(1)
    pos = rng.normal(0, 1, (20, 12))
    path = tmp_path / "custom.bag"
    with Writer1(path) as w:
        conn = w.add_connection("/legs", "rina_test_msgs/msg/Legs", typestore=store)
        for i in range(20):
            msg = legs(joint=[f"{j}_joint" for j in order], pos=pos[i, ::-1].copy(), vel=np.zeros(12))
            w.write(conn, 10_000_000 * (i + 1), store.serialize_ros1(msg, "rina_test_msgs/msg/Legs"))
    tmap = parse_topic_map({"name": "legs", "clock": "legs",
                            "topics": {"legs": {"topic": "/legs", "stamp": "log", "names": "joint", "q": "pos",
                                                "dq": "vel"}}})  # fmt: skip
    run = import_log(path, tmap)
    np.testing.assert_array_equal(run.array("q"), pos)
    assert run.meta.topic_map["name"] == "legs"
    with pytest.raises(MissingTopic, match=r"log has no topic '/joint_states'.*the log has: /legs \(rina_test_msgs"):
        import_log(path, get_preset("ros2-standard"))


def test_missing_field_names_what_the_message_has(tmp_path: Path, make_streams) -> None:
    log = write_log(tmp_path / "x.bag", make_streams(extras=False))
    tmap = parse_topic_map({"clock": "j", "topics": {"j": {"topic": "/joint_states", "names": "name",
                                                           "q": "positions"}}})  # fmt: skip
    with pytest.raises(MissingField, match=r"'/joint_states': cannot read .*has fields \['header', 'name', 'position'"):
        import_log(log, tmap)


def test_write_log_checks_shapes_and_never_overwrites_silently(tmp_path: Path, make_streams) -> None:
    from rina_logs.errors import ConfigError, OutputExists

    s = make_streams(extras=False)
    with pytest.raises(ConfigError, match=r"LogStreams.tau_cmd must have shape \(100, 12\) to match cmd_t_ns"):
        LogStreams(**{**s.__dict__, "tau_cmd": s.tau_cmd[:, :6]})
    with pytest.raises(ConfigError, match=r"cannot tell the log format from extension '\.txt'"):
        write_log(tmp_path / "x.txt", s)
    bag = write_log(tmp_path / "folder", s, fmt="ros2-mcap")
    with pytest.raises(OutputExists, match="output exists"):
        write_log(bag, s, fmt="ros2-mcap")
    assert write_log(bag, s, fmt="ros2-mcap", overwrite=True) == bag
    assert sorted(p.name for p in tmp_path.iterdir()) == ["folder"]  # no temporary left behind
    assert sorted(p.name for p in bag.iterdir()) == ["folder.mcap", "metadata.yaml"]
