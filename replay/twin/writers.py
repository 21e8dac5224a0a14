"""Write robot streams as field logs (ROS1 bag, ROS2 bag, bare MCAP, wide CSV) in the ros2-standard layout.

The MuJoCo twin and the tests use this so that their logs go through exactly the same
importers as a robot's. Formats, chosen by ``fmt`` or by the path's extension:

- ``mcap`` (``.mcap``): a bare MCAP file, ROS 2 profile (CDR messages, ``ros2msg`` schemas, zstd
  chunks with CRCs), the bytes the mcap library's writer writes (mcap_file.py); both rosbags and the mcap
  library read it.
- ``ros2-mcap`` (a path without extension): a ROS 2 bag folder with MCAP storage.
- ``db3`` (``.db3``): a bare ROS 2 sqlite3 storage file; ``ros2-sqlite3``: a bag folder with it.
- ``bag`` (``.bag``): a ROS 1 bag (``bag-bz2`` / ``bag-lz4`` for compressed chunks).
- ``lcm`` (``.lcm``): an LCM event log in the cheetah-lcm layout (replay/twin/lcm_writer.py).
- ``csv`` (``.csv``): one wide CSV on the joint-state clock whose columns are the Run's
  column names, first line ``# rina_logs: {json metadata}``.

Every file is written to a temporary name next to the target and renamed into place.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from rina_logs.errors import ConfigError, OutputExists
from rina_logs.replay.twin.cdr_columns import stream_rows, string_row
from rina_logs.replay.twin.mcap_file import Stream, write_mcap
from rina_logs.replay.twin.ros2_schemas import ros2_msgdef
from rina_logs.run import JSONValue

if TYPE_CHECKING:
    from rosbags.rosbag2 import StoragePlugin
    from rosbags.typesys.store import Typestore  # only the bag writers build message objects

FORMATS: dict[str, str] = {
    "mcap": "bare MCAP file (ROS 2 CDR)",
    "ros2-mcap": "ROS 2 bag folder, MCAP storage",
    "db3": "bare ROS 2 sqlite3 storage file",
    "ros2-sqlite3": "ROS 2 bag folder, sqlite3 storage",
    "bag": "ROS 1 bag, uncompressed",
    "bag-bz2": "ROS 1 bag, bz2 chunks",
    "bag-lz4": "ROS 1 bag, lz4 chunks",
    "csv": "wide CSV on the joint-state clock",
    "lcm": "LCM event log, cheetah-lcm channels (lcm_writer.py)",
}
_BY_SUFFIX = {".mcap": "mcap", ".db3": "db3", ".bag": "bag", ".csv": "csv", ".lcm": "lcm"}
METADATA_TOPIC = "/rina_logs/metadata"

IntArray = npt.NDArray[np.int64]
FloatArray = npt.NDArray[np.float64]


@dataclass
class LogStreams:
    """The streams a ros2-standard log carries, as arrays over time (SI units, quaternions w, x, y, z)."""

    joint_names: list[str]  # model joint names, e.g. "FR_hip_joint", in the order of the array columns
    joint_t_ns: IntArray  # (N,) stamps of /joint_states
    q: FloatArray  # (N, 12)
    dq: FloatArray
    tau_meas: FloatArray
    cmd_t_ns: IntArray  # (M,) stamps of /joint_commands
    tau_cmd: FloatArray  # (M, 12) commanded effort
    imu_t_ns: IntArray
    imu_quat_wxyz: FloatArray
    imu_gyro: FloatArray
    imu_acc: FloatArray
    cmd_vel_t_ns: IntArray  # (L,) stamps of /cmd_vel
    cmd_lin: FloatArray  # (L, 3)
    cmd_ang: FloatArray  # (L, 3)
    contacts_t_ns: IntArray | None = None
    foot_forces: FloatArray | None = None  # (K, 4) FR FL RR RL
    odom_t_ns: IntArray | None = None
    odom_pos: FloatArray | None = None
    odom_quat_wxyz: FloatArray | None = None
    odom_linvel_body: FloatArray | None = None
    odom_angvel_body: FloatArray | None = None
    metadata: dict[str, JSONValue] = field(default_factory=dict)  # written as /rina_logs/metadata

    def __post_init__(self) -> None:
        checks: list[tuple[str, Any, str, int]] = [
            ("q", self.q, "joint_t_ns", 12), ("dq", self.dq, "joint_t_ns", 12),
            ("tau_meas", self.tau_meas, "joint_t_ns", 12), ("tau_cmd", self.tau_cmd, "cmd_t_ns", 12),
            ("imu_quat_wxyz", self.imu_quat_wxyz, "imu_t_ns", 4), ("imu_gyro", self.imu_gyro, "imu_t_ns", 3),
            ("imu_acc", self.imu_acc, "imu_t_ns", 3), ("cmd_lin", self.cmd_lin, "cmd_vel_t_ns", 3),
            ("cmd_ang", self.cmd_ang, "cmd_vel_t_ns", 3),
        ]  # fmt: skip
        if self.contacts_t_ns is not None:
            checks.append(("foot_forces", self.foot_forces, "contacts_t_ns", 4))
        if self.odom_t_ns is not None:
            checks += [
                ("odom_pos", self.odom_pos, "odom_t_ns", 3), ("odom_quat_wxyz", self.odom_quat_wxyz, "odom_t_ns", 4),
                ("odom_linvel_body", self.odom_linvel_body, "odom_t_ns", 3),
                ("odom_angvel_body", self.odom_angvel_body, "odom_t_ns", 3),
            ]  # fmt: skip
        if np.ndim(self.q) != 2 or len(self.joint_names) != np.shape(self.q)[1]:
            raise ConfigError(
                f"LogStreams.joint_names has {len(self.joint_names)} names, q has shape {np.shape(self.q)}"
            )
        for name, arr, stamps, width in checks:
            n = len(getattr(self, stamps))
            if arr is None or np.shape(arr) != (n, width):
                raise ConfigError(
                    f"LogStreams.{name} must have shape ({n}, {width}) to match {stamps}, got "
                    f"{None if arr is None else np.shape(arr)}"
                )


def resolve_format(path: Path, fmt: str | None) -> str:
    """Return the format name for ``path`` (from ``fmt`` or the extension)."""
    if fmt is not None:
        if fmt not in FORMATS:
            raise ConfigError(f"unknown log format {fmt!r}; known: {', '.join(FORMATS)}", path=path)
        return fmt
    found = _BY_SUFFIX.get(path.suffix.lower())
    if found is None:
        raise ConfigError(
            f"cannot tell the log format from extension {path.suffix!r}; known: {', '.join(sorted(_BY_SUFFIX))}",
            path=path,
            parameter="fmt",
        )
    return found


def write_log(path: Path, streams: LogStreams, *, fmt: str | None = None, overwrite: bool = False) -> Path:
    """Write ``streams`` as a ros2-standard log at ``path`` atomically and return the path written."""
    target = Path(path)
    kind = resolve_format(target, fmt)
    if target.exists() and not overwrite:
        raise OutputExists(path=target)
    target.parent.mkdir(parents=True, exist_ok=True)
    tmpdir = Path(tempfile.mkdtemp(prefix=f".{target.name}.", dir=target.parent))
    try:
        # each format's writer is imported when it is used: the rosbag and LCM writers are ≈ 0.1 s of
        # start-up (≈ 0.25 s without bytecode) that a twin run writing MCAP does not need
        if kind == "csv":
            from rina_logs.replay.twin.csv_writer import write_csv

            produced = tmpdir / "log.csv"
            write_csv(produced, streams)
        elif kind.startswith("bag"):
            produced = tmpdir / "log.bag"
            _write_ros1(produced, streams, kind)
        elif kind == "mcap":
            produced = tmpdir / "log.mcap"
            _write_mcap(produced, streams)
        elif kind == "lcm":
            from rina_logs.replay.twin.lcm_writer import write_lcm

            produced = tmpdir / "log.lcm"
            write_lcm(produced, streams)
        else:
            from rosbags.rosbag2 import StoragePlugin

            bagdir = tmpdir / target.stem
            _write_ros2(bagdir, streams, StoragePlugin.MCAP if "mcap" in kind else StoragePlugin.SQLITE3)
            produced = next(p for p in bagdir.iterdir() if p.suffix == ".db3") if kind == "db3" else bagdir
        if target.is_dir():  # a folder cannot be replaced in one step: move the old one aside first
            os.replace(target, tmpdir / "previous")
        os.replace(produced, target)
    finally:
        shutil.rmtree(tmpdir, ignore_errors=True)
    return target


# --- message building ------------------------------------------------------------------------


def _stamp(ts: Typestore, t_ns: int) -> Any:
    sec, nsec = divmod(int(t_ns), 1_000_000_000)
    return ts.types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec)  # rosbags uses this name for ROS 1 too


def _header(ts: Typestore, t_ns: int, frame: str, seq: int, ros1: bool) -> Any:
    hdr = ts.types["std_msgs/msg/Header"]
    if ros1:
        return hdr(seq=seq, stamp=_stamp(ts, t_ns), frame_id=frame)
    return hdr(stamp=_stamp(ts, t_ns), frame_id=frame)


Message = tuple[int, Any]  # (log time ns, message object)


def _messages(ts: Typestore, s: LogStreams, ros1: bool) -> dict[str, tuple[str, Iterator[Message]]]:
    """Return topic -> (msgtype, iterator of (t_ns, message)) for every stream present."""
    t = ts.types
    vec3 = t["geometry_msgs/msg/Vector3"]
    quat = t["geometry_msgs/msg/Quaternion"]
    names = list(s.joint_names)
    empty = np.zeros(0, dtype=np.float64)

    def joint_states() -> Iterator[Message]:
        for i, tn in enumerate(s.joint_t_ns):
            yield (
                int(tn),
                t["sensor_msgs/msg/JointState"](
                    header=_header(ts, tn, "base", i, ros1),
                    name=names,
                    position=np.ascontiguousarray(s.q[i], np.float64),
                    velocity=np.ascontiguousarray(s.dq[i], np.float64),
                    effort=np.ascontiguousarray(s.tau_meas[i], np.float64),
                ),
            )

    def joint_commands() -> Iterator[Message]:
        for i, tn in enumerate(s.cmd_t_ns):
            yield (
                int(tn),
                t["sensor_msgs/msg/JointState"](
                    header=_header(ts, tn, "base", i, ros1),
                    name=names,
                    position=empty,
                    velocity=empty,
                    effort=np.ascontiguousarray(s.tau_cmd[i], np.float64),
                ),
            )

    def imu() -> Iterator[Message]:
        cov = np.zeros(9, dtype=np.float64)
        for i, tn in enumerate(s.imu_t_ns):
            w, x, y, z = (float(v) for v in s.imu_quat_wxyz[i])
            yield (
                int(tn),
                t["sensor_msgs/msg/Imu"](
                    header=_header(ts, tn, "imu", i, ros1),
                    orientation=quat(x=x, y=y, z=z, w=w),
                    orientation_covariance=cov,
                    angular_velocity=vec3(*(float(v) for v in s.imu_gyro[i])),
                    angular_velocity_covariance=cov,
                    linear_acceleration=vec3(*(float(v) for v in s.imu_acc[i])),
                    linear_acceleration_covariance=cov,
                ),
            )

    def cmd_vel() -> Iterator[Message]:
        twist = t["geometry_msgs/msg/Twist"]
        for i, tn in enumerate(s.cmd_vel_t_ns):
            yield (
                int(tn),
                twist(linear=vec3(*(float(v) for v in s.cmd_lin[i])), angular=vec3(*(float(v) for v in s.cmd_ang[i]))),
            )

    def contacts() -> Iterator[Message]:
        assert s.contacts_t_ns is not None and s.foot_forces is not None
        layout = t["std_msgs/msg/MultiArrayLayout"](
            dim=[t["std_msgs/msg/MultiArrayDimension"](label="FR,FL,RR,RL", size=4, stride=4)], data_offset=0
        )
        for i, tn in enumerate(s.contacts_t_ns):
            yield (
                int(tn),
                t["std_msgs/msg/Float64MultiArray"](
                    layout=layout, data=np.ascontiguousarray(s.foot_forces[i], np.float64)
                ),
            )

    def odom() -> Iterator[Message]:
        assert s.odom_t_ns is not None and s.odom_pos is not None and s.odom_quat_wxyz is not None
        assert s.odom_linvel_body is not None and s.odom_angvel_body is not None
        cov = np.zeros(36, dtype=np.float64)
        for i, tn in enumerate(s.odom_t_ns):
            w, x, y, z = (float(v) for v in s.odom_quat_wxyz[i])
            pose = t["geometry_msgs/msg/Pose"](
                position=t["geometry_msgs/msg/Point"](*(float(v) for v in s.odom_pos[i])),
                orientation=quat(x=x, y=y, z=z, w=w),
            )
            twist = t["geometry_msgs/msg/Twist"](
                linear=vec3(*(float(v) for v in s.odom_linvel_body[i])),
                angular=vec3(*(float(v) for v in s.odom_angvel_body[i])),
            )
            yield (
                int(tn),
                t["nav_msgs/msg/Odometry"](
                    header=_header(ts, tn, "world", i, ros1),
                    child_frame_id="base",
                    pose=t["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=cov),
                    twist=t["geometry_msgs/msg/TwistWithCovariance"](twist=twist, covariance=cov),
                ),
            )

    def metadata() -> Iterator[Message]:
        yield (
            int(s.joint_t_ns[0]) if len(s.joint_t_ns) else 0,
            t["std_msgs/msg/String"](data=json.dumps(s.metadata, sort_keys=True)),
        )

    makers = {
        METADATA_TOPIC: metadata, "/joint_states": joint_states, "/joint_commands": joint_commands, "/imu": imu,
        "/cmd_vel": cmd_vel, "/foot_contacts": contacts, "/ground_truth/odom": odom,
    }  # fmt: skip
    return {topic: (mt, makers[topic]()) for topic, mt in _topic_types(s).items()}


def _topic_types(s: LogStreams) -> dict[str, str]:
    """Return topic -> ROS 2 message type of every stream ``s`` has, in the order the logs list them."""
    topics = {
        METADATA_TOPIC: "std_msgs/msg/String",
        "/joint_states": "sensor_msgs/msg/JointState",
        "/joint_commands": "sensor_msgs/msg/JointState",
        "/imu": "sensor_msgs/msg/Imu",
        "/cmd_vel": "geometry_msgs/msg/Twist",
    }
    if s.contacts_t_ns is not None:
        topics["/foot_contacts"] = "std_msgs/msg/Float64MultiArray"
    if s.odom_t_ns is not None:
        topics["/ground_truth/odom"] = "nav_msgs/msg/Odometry"
    return topics


def _merged(topics: dict[str, tuple[str, Iterator[Message]]]) -> Iterator[tuple[str, int, Any]]:
    """Yield (topic, t_ns, message) in time order across topics (bags are written in log-time order)."""
    import heapq

    def tagged(topic: str, it: Iterator[Message]) -> Iterator[tuple[int, str, Any]]:
        for tn, msg in it:
            yield tn, topic, msg

    streams = [tagged(topic, it) for topic, (_, it) in topics.items()]
    for tn, topic, msg in heapq.merge(*streams, key=lambda item: item[0]):
        yield topic, tn, msg


def _stamps(s: LogStreams) -> dict[str, IntArray | None]:
    """Return topic -> stamps of the streams that ``cdr_columns.stream_rows`` serialises."""
    return {
        "/joint_states": s.joint_t_ns, "/joint_commands": s.cmd_t_ns, "/imu": s.imu_t_ns,
        "/cmd_vel": s.cmd_vel_t_ns, "/foot_contacts": s.contacts_t_ns, "/ground_truth/odom": s.odom_t_ns,
    }  # fmt: skip


def _cdr_messages(ts: Typestore, s: LogStreams) -> dict[str, tuple[str, Iterator[Message]]]:
    """Return :func:`_messages` (ROS 2) with all streams but the metadata serialised: (t_ns, CDR bytes) items.

    ``cdr_columns.stream_rows`` builds a stream's messages as rows of one byte matrix (the bytes
    ``serialize_cdr`` gives, tests/twin/test_cdr_columns.py), instead of one message object and one
    serialisation per sample; the topics keep their order, so the merged order of the bag is unchanged.
    """
    topics = _messages(ts, s, ros1=False)
    stamps = _stamps(s)
    for topic, rows in stream_rows(s).items():
        t_ns = stamps[topic]
        assert t_ns is not None
        topics[topic] = (topics[topic][0], zip(t_ns.tolist(), rows, strict=True))
    return topics


def _cdr(ts: Typestore, msg: Any, msgtype: str) -> bytes:
    """Return the CDR bytes of ``msg`` (already bytes for a pre-serialised stream)."""
    return msg if isinstance(msg, bytes) else bytes(ts.serialize_cdr(msg, msgtype))


def _write_ros2(bagdir: Path, s: LogStreams, storage: StoragePlugin) -> None:
    from rosbags.rosbag2 import Writer as Writer2
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    topics = _cdr_messages(ts, s)
    with Writer2(bagdir, version=9, storage_plugin=storage) as writer:
        conns = {topic: writer.add_connection(topic, mt, typestore=ts) for topic, (mt, _) in topics.items()}
        types = {topic: mt for topic, (mt, _) in topics.items()}
        for topic, tn, msg in _merged(topics):
            writer.write(conns[topic], tn, _cdr(ts, msg, types[topic]))


def _write_mcap(path: Path, s: LogStreams) -> None:
    """Write a bare MCAP (ROS 2 profile, zstd chunks with CRCs, which rosbags' writer omits) with :mod:`mcap_file`.

    The same bytes as the mcap library's writer fed rosbags' messages one at a time (tests/twin/test_mcap_file.py),
    without its ≈ 10 µs of Python per message, and without a typestore: the CDR bytes come from
    ``cdr_columns``, the schema texts from ``ros2_schemas``.
    """
    rows = stream_rows(s)
    stamps = _stamps(s)
    rows[METADATA_TOPIC] = [string_row(json.dumps(s.metadata, sort_keys=True))]
    stamps[METADATA_TOPIC] = np.array([s.joint_t_ns[0] if len(s.joint_t_ns) else 0], dtype=np.int64)
    streams = []
    for topic, mt in _topic_types(s).items():
        t_ns = stamps[topic]
        assert t_ns is not None
        streams.append(Stream(topic, mt, ros2_msgdef(mt).encode(), t_ns, rows[topic]))
    with open(path, "wb") as fh:
        write_mcap(fh, streams, profile="ros2", library="rina-logs")


def _write_ros1(path: Path, s: LogStreams, kind: str) -> None:
    from rosbags.rosbag1 import Writer as Writer1
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS1_NOETIC)
    topics = _messages(ts, s, ros1=True)
    writer = Writer1(path)
    if kind == "bag-bz2":
        writer.set_compression(Writer1.CompressionFormat.BZ2)
    elif kind == "bag-lz4":
        writer.set_compression(Writer1.CompressionFormat.LZ4)
    with writer:
        conns = {topic: writer.add_connection(topic, mt, typestore=ts) for topic, (mt, _) in topics.items()}
        types = {topic: mt for topic, (mt, _) in topics.items()}
        for topic, tn, msg in _merged(topics):
            writer.write(conns[topic], tn, ts.serialize_ros1(msg, types[topic]))
