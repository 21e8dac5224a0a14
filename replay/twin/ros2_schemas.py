"""Return the ``ros2msg`` schema text of the message types a twin log carries, as an MCAP file's schema records need.

The definitions are those of ROS 2 Humble's interfaces (std_msgs, builtin_interfaces, geometry_msgs, sensor_msgs,
nav_msgs); the text is the message's own fields followed by each type it uses, depth first in field order and
each once, under an 80-character ``=`` line and ``MSG: package/Name``: the form rosbags' ``generate_msgdef``
gives (``tests/twin/test_mcap_file.py`` compares every type). Writing an MCAP this way needs no typestore, whose
import (hundreds of message classes) was ≈ 0.2 s of every ``twin run``.
"""

from __future__ import annotations

import functools

# package/msg/Name -> its fields, one "type name" per line (nested types by their package/Name)
FIELDS: dict[str, str] = {
    "builtin_interfaces/msg/Time": "int32 sec\nuint32 nanosec",
    "std_msgs/msg/Header": "builtin_interfaces/Time stamp\nstring frame_id",
    "std_msgs/msg/String": "string data",
    "std_msgs/msg/MultiArrayDimension": "string label\nuint32 size\nuint32 stride",
    "std_msgs/msg/MultiArrayLayout": "std_msgs/MultiArrayDimension[] dim\nuint32 data_offset",
    "std_msgs/msg/Float64MultiArray": "std_msgs/MultiArrayLayout layout\nfloat64[] data",
    "geometry_msgs/msg/Vector3": "float64 x\nfloat64 y\nfloat64 z",
    "geometry_msgs/msg/Point": "float64 x\nfloat64 y\nfloat64 z",
    "geometry_msgs/msg/Quaternion": "float64 x\nfloat64 y\nfloat64 z\nfloat64 w",
    "geometry_msgs/msg/Pose": "geometry_msgs/Point position\ngeometry_msgs/Quaternion orientation",
    "geometry_msgs/msg/PoseWithCovariance": "geometry_msgs/Pose pose\nfloat64[36] covariance",
    "geometry_msgs/msg/Twist": "geometry_msgs/Vector3 linear\ngeometry_msgs/Vector3 angular",
    "geometry_msgs/msg/TwistWithCovariance": "geometry_msgs/Twist twist\nfloat64[36] covariance",
    "sensor_msgs/msg/JointState": (
        "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\nfloat64[] effort"
    ),
    "sensor_msgs/msg/Imu": (
        "std_msgs/Header header\ngeometry_msgs/Quaternion orientation\nfloat64[9] orientation_covariance\n"
        "geometry_msgs/Vector3 angular_velocity\nfloat64[9] angular_velocity_covariance\n"
        "geometry_msgs/Vector3 linear_acceleration\nfloat64[9] linear_acceleration_covariance"
    ),
    "nav_msgs/msg/Odometry": (
        "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/PoseWithCovariance pose\n"
        "geometry_msgs/TwistWithCovariance twist"
    ),
}
_SEPARATOR = "=" * 80


def _nested(msgtype: str) -> list[str]:
    """Return the full names of the message types ``msgtype``'s fields use, in field order."""
    out = []
    for line in FIELDS[msgtype].splitlines():
        kind = line.split()[0].split("[")[0]
        if "/" in kind:
            package, name = kind.split("/")
            out.append(f"{package}/msg/{name}")
    return out


@functools.cache
def ros2_msgdef(msgtype: str) -> str:
    """Return the ``ros2msg`` schema text of ``msgtype`` (``package/msg/Name``); KeyError for a type not known here."""
    order: list[str] = []

    def visit(kind: str) -> None:
        for sub in _nested(kind):
            if sub not in order:
                order.append(sub)
                visit(sub)

    visit(msgtype)
    parts = [FIELDS[msgtype]]
    for sub in order:
        parts.append(f"{_SEPARATOR}\nMSG: {sub.replace('/msg/', '/')}\n{FIELDS[sub]}")
    return "\n".join(parts) + "\n"
