"""Built-in topic maps: ``ros2-standard`` (what the twin writes), ``unitree-sdk``, ``cheetah-lcm`` (LCM logs).

Each preset is an ordinary topic map (see topicmap.py), so a user's TOML map and a preset
go through the same code. The unitree-sdk preset ships the unitree_legged_msgs .msg files
(importers/msgs/) for logs that do not embed their type definitions.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from rina_logs.errors import ConfigError
from rina_logs.importers.topicmap import TopicMap, parse_topic_map

MSG_DIR = Path(__file__).parent / "msgs"
UNITREE_PACKAGE = "unitree_legged_msgs"
_XYZ = ("x", "y", "z")


def _vec(prefix: str) -> list[str]:
    return [f"{prefix}.{a}" for a in _XYZ]


ROS2_STANDARD: dict[str, Any] = {
    "name": "ros2-standard",
    "clock": "joint_states",
    "metadata_topic": "/rina_logs/metadata",
    "topics": {
        "joint_states": {"topic": "/joint_states", "names": "name", "q": "position", "dq": "velocity",
                         "tau_meas": "effort"},
        "joint_commands": {"topic": "/joint_commands", "names": "name", "tau_cmd": "effort"},
        "imu": {"topic": "/imu", "imu_quat": [f"orientation.{a}" for a in ("w", "x", "y", "z")],
                "imu_gyro": _vec("angular_velocity"), "imu_acc": _vec("linear_acceleration")},
        # geometry_msgs/Twist has no header: its stamp is the log time
        "cmd_vel": {"topic": "/cmd_vel", "stamp": "log", "cmd": _vec("linear") + _vec("angular")},
        "foot_contacts": {"topic": "/foot_contacts", "optional": True, "foot_force": "data"},
        # nav_msgs/Odometry: pose in the world frame, twist in the child (base) frame
        "odom": {"topic": "/ground_truth/odom", "optional": True, "frame": "child",
                 "gt_pos": _vec("pose.pose.position"),
                 "gt_quat": [f"pose.pose.orientation.{a}" for a in ("w", "x", "y", "z")],
                 "gt_linvel": _vec("twist.twist.linear"), "gt_angvel": _vec("twist.twist.angular")},
    },
}  # fmt: skip

UNITREE_SDK: dict[str, Any] = {
    "name": "unitree-sdk",
    "clock": "low_state",
    "metadata_topic": "/rina_logs/metadata",
    "msg_dirs": ["<bundled>"],
    "topics": {
        # LowState/LowCmd carry no header and no joint names: log time, motors in Unitree order
        "low_state": {"topic": "/low_state", "stamp": "log", "q": "motorState[].q", "dq": "motorState[].dq",
                      "tau_meas": "motorState[].tauEst", "imu_quat": "imu.quaternion", "imu_gyro": "imu.gyroscope",
                      "imu_acc": "imu.accelerometer"},
        # tau_cmd is derived: tau + Kp (q_des - q) + Kd (dq_des - dq), the parts are kept
        "low_cmd": {"topic": "/low_cmd", "stamp": "log", "tau_ff": "motorCmd[].tau", "q_des": "motorCmd[].q",
                    "dq_des": "motorCmd[].dq", "kp": "motorCmd[].Kp", "kd": "motorCmd[].Kd"},
        # optional: real Unitree logs are often driven from the remote and have no /cmd_vel; estimate, dynamics
        # and diagnose do not need it, and the Run's notes say tracking metrics are unavailable
        "cmd_vel": {"topic": "/cmd_vel", "stamp": "log", "optional": True, "cmd": _vec("linear") + _vec("angular")},
    },
}  # fmt: skip

# MIT Cheetah-software LCM channels (types in importers/lcm_types/, matched by fingerprint). Arrays are leg-major
# FR, FL, HR, HL x (abad, hip, knee): the Unitree order FR, FL, RR, RL x (hip, thigh, calf), taken positionally
# (LCM messages carry no joint names). The signs are taken as the robot model's (a Go1 running Cheetah-style
# control). Another leg order is a topic map's "joints"; per-joint sign flips (Mini Cheetah) are not supported yet.
CHEETAH_LCM: dict[str, Any] = {
    "name": "cheetah-lcm",
    "clock": "leg_control_data",
    "metadata_topic": "rina_logs/metadata",
    "msg_dirs": ["<bundled>"],
    "topics": {
        "leg_control_data": {"topic": "leg_control_data", "stamp": "log", "q": "q", "dq": "qd",
                             "tau_meas": "tau_est"},
        # tau_cmd is derived: tau_ff + kp (q_des - q) + kd (qd_des - qd) + J^T f_cart; f_cart (the commanded foot
        # force with its cartesian PD, from the leg data of the same tick) is computed by the LCM reader
        "leg_control_command": {"topic": "leg_control_command", "stamp": "log", "tau_ff": "tau_ff",
                                "q_des": "q_des", "dq_des": "qd_des", "kp": "kp_joint", "kd": "kd_joint",
                                "f_cart": "f_cart"},
        "imu": {"topic": "microstrain", "stamp": "log", "imu_quat": "quat", "imu_gyro": "omega", "imu_acc": "acc"},
        "state_estimator": {"topic": "state_estimator", "stamp": "log", "optional": True, "est_pos": "p",
                            "est_linvel": "vWorld", "est_quat": "quat", "est_angvel": "omegaBody"},
        # rina-logs' own channels (rina_logs_lcmt.lcm): what the twin writes beside the Cheetah ones
        "cmd_vel": {"topic": "cmd_vel", "stamp": "log", "optional": True, "cmd": "twist"},
        "foot_contacts": {"topic": "foot_contacts", "stamp": "log", "optional": True, "foot_force": "force"},
        "ground_truth": {"topic": "ground_truth", "stamp": "log", "optional": True, "frame": "child",
                         "gt_pos": "p", "gt_quat": "quat", "gt_linvel": "v_body", "gt_angvel": "omega_body"},
    },
}  # fmt: skip

PRESETS: dict[str, dict[str, Any]] = {"ros2-standard": ROS2_STANDARD, "unitree-sdk": UNITREE_SDK,
                                      "cheetah-lcm": CHEETAH_LCM}  # fmt: skip


def get_preset(name: str) -> TopicMap:
    """Return the preset topic map ``name``; an unknown name lists the known ones."""
    if name not in PRESETS:
        raise ConfigError(f"unknown preset {name!r}; known: {', '.join(PRESETS)}")
    return parse_topic_map(PRESETS[name], where=f"preset {name}")


def bundled_msg_types() -> dict[str, Any]:
    """Return the rosbags field definitions of every bundled .msg file (unitree_legged_msgs)."""
    typs: dict[str, Any] = {}
    for p in sorted(MSG_DIR.glob("*.msg")):
        typs.update(get_types_from_msg(p.read_text(encoding="utf-8"), f"{UNITREE_PACKAGE}/msg/{p.stem}"))
    return typs


def default_typestore(ros1: bool) -> Typestore:
    """Return the typestore used when a log embeds no definitions: ROS standard types plus the bundled ones."""
    store = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    store.register(bundled_msg_types())
    return store
