"""Fixtures for the importer tests: synthetic ros2-standard streams and the shared corpus."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import Writer as Writer2
from rosbags.typesys import Stores, get_typestore

from rina_logs.importers.presets import bundled_msg_types
from rina_logs.replay.twin.writers import LogStreams
from tests.fixtures.streams import synthetic_streams as _synthetic_streams

CORPUS = Path(__file__).resolve().parents[2].parent / "shared" / "corpus"
METADATA: dict[str, Any] = {
    "payload": {"label": "5lb-F", "mass_kg": 2.27, "offset_m": [0.0762, 0.0, 0.05]},
    "terrain": "grass",
    "effects": [{"name": "friction", "params": {"leg": "FR", "viscous": 0.2}}],
    "scenario": "unit-test",
    "gt_contact_threshold_n": 5.0,
}


def synthetic_streams(*args: Any, metadata: dict[str, Any] | None = None, **kwargs: Any) -> LogStreams:
    """Return the shared synthetic streams (tests/fixtures/streams.py) with this folder's default metadata."""
    return _synthetic_streams(*args, metadata=dict(METADATA) if metadata is None else metadata, **kwargs)


@pytest.fixture
def make_streams() -> Callable[..., LogStreams]:
    """Return the synthetic stream factory."""
    return synthetic_streams


@pytest.fixture(scope="session")
def session_streams() -> Callable[..., LogStreams]:
    """Return the synthetic stream factory, for module- and session-scoped fixtures."""
    return synthetic_streams


@pytest.fixture(scope="session")
def corpus() -> Path:
    """Return the shared corpus folder, or skip when this clone has none."""
    if not CORPUS.is_dir():
        pytest.skip(f"corpus folder {CORPUS} is absent")
    return CORPUS


# --- unitree-sdk: custom types, LowState/LowCmd -------------------------------------------------------------


def _unitree_messages(store, n: int, ros1: bool):  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(7)
    t = store.types
    f32 = np.float32
    vals = {k: rng.normal(0, 1, (n, 12)).astype(f32) for k in ("q", "dq", "tau", "qd", "dqd", "ff")}
    vals["kp"] = rng.uniform(10, 40, (n, 12)).astype(f32)
    vals["kd"] = rng.uniform(0.5, 2, (n, 12)).astype(f32)
    quat = np.tile(np.array([0.9, 0.1, 0.3, 0.3], dtype=f32), (n, 1))

    def motor_state(i: int, j: int):  # type: ignore[no-untyped-def]
        on = j < 12
        return t["unitree_legged_msgs/msg/MotorState"](
            mode=10,
            q=f32(vals["q"][i, j] if on else 0),
            dq=f32(vals["dq"][i, j] if on else 0),
            ddq=f32(0),
            tauEst=f32(vals["tau"][i, j] if on else 0),
            q_raw=f32(0),
            dq_raw=f32(0),
            ddq_raw=f32(0),
            temperature=30,
            reserve=np.zeros(2, np.uint32),
        )

    def motor_cmd(i: int, j: int):  # type: ignore[no-untyped-def]
        on = j < 12
        return t["unitree_legged_msgs/msg/MotorCmd"](
            mode=10,
            q=f32(vals["qd"][i, j] if on else 0),
            dq=f32(vals["dqd"][i, j] if on else 0),
            tau=f32(vals["ff"][i, j] if on else 0),
            Kp=f32(vals["kp"][i, j] if on else 0),
            Kd=f32(vals["kd"][i, j] if on else 0),
            reserve=np.zeros(3, np.uint32),
        )

    bms = t["unitree_legged_msgs/msg/BmsState"](version_h=1, version_l=0, bms_status=0, SOC=90, current=0, cycle=1,
                                                 BQ_NTC=np.zeros(2, np.int8), MCU_NTC=np.zeros(2, np.int8),
                                                 cell_vol=np.zeros(10, np.uint16))  # fmt: skip
    common = {"head": np.zeros(2, np.uint8), "levelFlag": 0xFF, "frameReserve": 0, "SN": np.zeros(2, np.uint32),
              "version": np.zeros(2, np.uint32), "bandWidth": 0, "wirelessRemote": np.zeros(40, np.uint8),
              "reserve": 0, "crc": 0}  # fmt: skip
    states, cmds = [], []
    for i in range(n):
        imu = t["unitree_legged_msgs/msg/IMU"](quaternion=quat[i], gyroscope=np.zeros(3, f32),
                                               accelerometer=np.array([0, 0, 9.81], f32), rpy=np.zeros(3, f32),
                                               temperature=30)  # fmt: skip
        states.append(
            t["unitree_legged_msgs/msg/LowState"](
                imu=imu,
                motorState=[motor_state(i, j) for j in range(20)],
                bms=bms,
                footForce=np.zeros(4, np.int16),
                footForceEst=np.zeros(4, np.int16),
                tick=i,
                **common,
            )
        )
        cmds.append(
            t["unitree_legged_msgs/msg/LowCmd"](
                motorCmd=[motor_cmd(i, j) for j in range(20)],
                bms=t["unitree_legged_msgs/msg/BmsCmd"](off=0, reserve=np.zeros(3, np.uint8)),
                **common,
            )
        )
    return vals, quat, states, cmds


def write_unitree_log(
    tmp_path: Path,
    *,
    ros1: bool,
    strip: bool = False,
    n: int = 60,  # type: ignore[no-untyped-def]
    cmd_vel: bool = True,
):
    """Write a unitree-sdk log (LowState, LowCmd, /cmd_vel at a fifth of the rate): (path, vals, quat, stamps)."""
    store = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    store.register(bundled_msg_types())
    vals, quat, states, cmds = _unitree_messages(store, n, ros1)
    t0 = 1_650_000_000_000_000_000
    stamps = t0 + np.arange(n, dtype=np.int64) * 2_000_000
    twist = store.types["geometry_msgs/msg/Twist"]
    vec = store.types["geometry_msgs/msg/Vector3"]
    path = tmp_path / ("unitree.bag" if ros1 else "unitree")
    writer = Writer1(path) if ros1 else Writer2(path, version=9)
    ser = store.serialize_ros1 if ros1 else store.serialize_cdr
    with writer:
        c_state = writer.add_connection("/low_state", "unitree_legged_msgs/msg/LowState", typestore=store)
        c_cmd = writer.add_connection("/low_cmd", "unitree_legged_msgs/msg/LowCmd", typestore=store)
        c_vel = writer.add_connection("/cmd_vel", "geometry_msgs/msg/Twist", typestore=store) if cmd_vel else None
        for i in range(n):
            writer.write(c_state, int(stamps[i]), ser(states[i], "unitree_legged_msgs/msg/LowState"))
            writer.write(c_cmd, int(stamps[i]), ser(cmds[i], "unitree_legged_msgs/msg/LowCmd"))
            if cmd_vel and i % 5 == 0:
                msg = twist(linear=vec(x=0.5, y=0.0, z=0.0), angular=vec(x=0.0, y=0.0, z=0.2))
                writer.write(c_vel, int(stamps[i]), ser(msg, "geometry_msgs/msg/Twist"))
    if strip:  # a recorder that stored no definitions: only the bundled .msg files can decode it
        import sqlite3

        with sqlite3.connect(path / "unitree.db3") as db:
            db.execute("DELETE FROM message_definitions")
    return path, vals, quat, stamps


@pytest.fixture
def unitree_log() -> Callable[..., Any]:
    """Return the unitree-sdk log writer."""
    return write_unitree_log
