"""Write robot streams as an LCM event log in the ``cheetah-lcm`` layout (what ``twin run --out x.lcm`` writes).

Channels: ``leg_control_data`` (q, qd, tau_est; foot p, v left zero), ``leg_control_command`` (the commanded
torque as ``tau_ff``, all gains zero: the twin commands torque), ``microstrain`` (IMU), and rina-logs' own
``cmd_vel``, ``foot_contacts``, ``ground_truth`` and ``rina_logs/metadata``. Messages are encoded from the
bundled ``.lcm`` types (importers/lcm_types/) with their fingerprints, and written with lcm's EventLog in
time order. LCM stamps are microseconds: a stamp that is not a whole microsecond is floored. Cheetah types
hold float32, so q, dq, torques and IMU values round-trip to float32 precision; rina-logs' types hold float64.
"""

from __future__ import annotations

import heapq
import json
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

import lcm

from rina_logs.errors import ConfigError
from rina_logs.importers.lcm_schema import MessageCodec, type_registry
from rina_logs.run import JOINT_NAMES
from rina_logs.spatial import quat_to_rpy

if TYPE_CHECKING:
    from rina_logs.replay.twin.writers import LogStreams

METADATA_CHANNEL = "rina_logs/metadata"
Event = tuple[int, str, dict[str, Any]]  # (t_ns, channel, message)


def _unitree_order(joint_names: list[str]) -> list[int]:
    """Return the column of each Unitree-order joint among ``joint_names`` (model or short names)."""
    short = [str(n).removesuffix("_joint") for n in joint_names]
    missing = [j for j in JOINT_NAMES if j not in short]
    if missing:
        raise ConfigError(f"LogStreams.joint_names {joint_names} lack joint(s) {missing}")
    return [short.index(j) for j in JOINT_NAMES]


def _channels(s: LogStreams) -> list[Iterator[Event]]:
    order = _unitree_order(s.joint_names)
    zeros = [0.0] * 12

    def legs() -> Iterator[Event]:
        q, dq, tau = s.q[:, order], s.dq[:, order], s.tau_meas[:, order]
        for i, t in enumerate(s.joint_t_ns):
            yield int(t), "leg_control_data", {"q": q[i].tolist(), "qd": dq[i].tolist(), "p": zeros, "v": zeros,
                                               "tau_est": tau[i].tolist()}  # fmt: skip

    def commands() -> Iterator[Event]:
        tau = s.tau_cmd[:, order]
        for i, t in enumerate(s.cmd_t_ns):
            msg: dict[str, Any] = dict.fromkeys(("f_ff", "q_des", "qd_des", "p_des", "v_des", "kp_cartesian",
                                                 "kd_cartesian", "kp_joint", "kd_joint"), zeros)  # fmt: skip
            msg["tau_ff"] = tau[i].tolist()
            yield int(t), "leg_control_command", msg

    def imu() -> Iterator[Event]:
        for i, t in enumerate(s.imu_t_ns):
            quat = s.imu_quat_wxyz[i]
            yield int(t), "microstrain", {"quat": quat.tolist(), "rpy": list(quat_to_rpy(quat)),
                                          "omega": s.imu_gyro[i].tolist(), "acc": s.imu_acc[i].tolist(),
                                          "good_packets": i, "bad_packets": 0}  # fmt: skip

    def cmd_vel() -> Iterator[Event]:
        for i, t in enumerate(s.cmd_vel_t_ns):
            yield int(t), "cmd_vel", {"twist": [*s.cmd_lin[i].tolist(), *s.cmd_ang[i].tolist()]}

    def contacts() -> Iterator[Event]:
        assert s.contacts_t_ns is not None and s.foot_forces is not None
        for i, t in enumerate(s.contacts_t_ns):
            yield int(t), "foot_contacts", {"force": s.foot_forces[i].tolist()}

    def truth() -> Iterator[Event]:
        assert s.odom_t_ns is not None and s.odom_pos is not None and s.odom_quat_wxyz is not None
        assert s.odom_linvel_body is not None and s.odom_angvel_body is not None
        for i, t in enumerate(s.odom_t_ns):
            yield int(t), "ground_truth", {"p": s.odom_pos[i].tolist(), "quat": s.odom_quat_wxyz[i].tolist(),
                                           "v_body": s.odom_linvel_body[i].tolist(),
                                           "omega_body": s.odom_angvel_body[i].tolist()}  # fmt: skip

    def metadata() -> Iterator[Event]:
        t0 = int(s.joint_t_ns[0]) if len(s.joint_t_ns) else 0
        yield t0, METADATA_CHANNEL, {"data": json.dumps(s.metadata, sort_keys=True)}

    out = [metadata(), legs(), commands(), imu(), cmd_vel()]
    if s.contacts_t_ns is not None:
        out.append(contacts())
    if s.odom_t_ns is not None:
        out.append(truth())
    return out


_TYPES = {
    "leg_control_data": "leg_control_data_lcmt", "leg_control_command": "leg_control_command_lcmt",
    "microstrain": "microstrain_lcmt", "cmd_vel": "rina_logs.cmd_vel_lcmt",
    "foot_contacts": "rina_logs.foot_contacts_lcmt", "ground_truth": "rina_logs.ground_truth_lcmt",
    METADATA_CHANNEL: "rina_logs.metadata_lcmt",
}  # fmt: skip


def write_lcm(path: Path, s: LogStreams) -> None:
    """Write the streams as one LCM event log at ``path`` (a new file; ``write_log`` renames it into place)."""
    reg = type_registry()
    codecs = {ch: MessageCodec(reg, reg.structs[name]) for ch, name in _TYPES.items()}
    log = lcm.EventLog(str(path), "w", overwrite=True)
    try:
        for t_ns, channel, msg in heapq.merge(*_channels(s), key=lambda e: e[0]):
            log.write_event(t_ns // 1000, channel, codecs[channel].encode(msg))
    finally:
        log.close()
