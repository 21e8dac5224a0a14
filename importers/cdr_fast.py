"""A direct little-endian CDR decoder for sensor_msgs/JointState, the busiest topic of a quadruped log.

rosbags decodes every joint name of every message (12 strings, 2 topics, 500 Hz); the names
rarely change, so this decoder compares the raw bytes of the name list with the previous
message's and reuses the decoded list, and reads the three float64 arrays as numpy views.
It returns None for anything it does not expect (big-endian, sizes that do not add up), and
the caller then falls back to rosbags, so the result is always what rosbags would give.
Layout (ROS 2 CDR, XCDR1): 4-byte encapsulation, then fields aligned to their size relative
to the end of it; a float64 sequence is aligned to 8 only when it is not empty.
"""

from __future__ import annotations

import struct
from typing import Any

import numpy as np

JOINT_STATE = "sensor_msgs/msg/JointState"
_U32 = struct.Struct("<I")
_STAMP = struct.Struct("<iII")  # sec, nanosec, frame_id length
_EMPTY = np.zeros(0, dtype=np.float64)


class Stamp:
    """builtin_interfaces/Time."""

    __slots__ = ("nanosec", "sec")

    def __init__(self, sec: int, nanosec: int) -> None:
        self.sec, self.nanosec = sec, nanosec


class Header:
    """std_msgs/Header (ROS 2)."""

    __slots__ = ("frame_id", "stamp")

    def __init__(self, stamp: Stamp, frame_id: str) -> None:
        self.stamp, self.frame_id = stamp, frame_id


class JointState:
    """sensor_msgs/JointState with numpy arrays, as the importer reads it."""

    FIELDS = ("header", "name", "position", "velocity", "effort")  # message order, for error messages
    __slots__ = ("effort", "header", "name", "position", "velocity")

    def __init__(self, header: Header, name: list[str], position: Any, velocity: Any, effort: Any) -> None:
        self.header, self.name = header, name
        self.position, self.velocity, self.effort = position, velocity, effort


def _align(pos: int, size: int) -> int:
    """Return ``pos`` (absolute, after the 4-byte encapsulation header) aligned to ``size``."""
    return 4 + ((pos - 4 + size - 1) & ~(size - 1))


class JointStateDecoder:
    """Decodes JointState messages of one topic, caching the decoded joint-name list."""

    def __init__(self) -> None:
        self.names_raw: bytes | None = None
        self.names: list[str] = []

    def __call__(self, raw: bytes | memoryview) -> JointState | None:
        """Return the decoded message, or None when rosbags should decode it instead."""
        b = bytes(raw) if isinstance(raw, memoryview) else raw
        size = len(b)
        if size < 20 or b[0:2] != b"\x00\x01":
            return None
        try:
            sec, nanosec, flen = _STAMP.unpack_from(b, 4)
            if flen < 1 or 16 + flen > size:
                return None
            frame = b[16 : 15 + flen].decode()
            pos = _align(16 + flen, 4)
            start = pos
            cached = self.names_raw
            if cached is not None and b.startswith(cached, start):
                names = self.names
                pos = start + len(cached)
            else:
                (count,) = _U32.unpack_from(b, pos)
                pos += 4
                names = []
                for _ in range(count):
                    pos = _align(pos, 4)
                    (slen,) = _U32.unpack_from(b, pos)
                    if slen < 1 or pos + 4 + slen > size:
                        return None
                    names.append(b[pos + 4 : pos + 3 + slen].decode())
                    pos += 4 + slen
                self.names_raw, self.names = b[start:pos], names
            arrays = []
            for _ in range(3):
                pos = _align(pos, 4)
                (n,) = _U32.unpack_from(b, pos)
                pos += 4
                if n:
                    pos = _align(pos, 8)
                    if pos + 8 * n > size:
                        return None
                    arrays.append(np.frombuffer(b, np.float64, n, pos))
                    pos += 8 * n
                else:
                    arrays.append(_EMPTY)
        except (struct.error, UnicodeDecodeError):
            return None
        if pos > size or pos + 3 < size:  # rosbags accepts up to 3 bytes of trailing padding, so do we
            return None
        return JointState(Header(Stamp(sec, nanosec), frame), names, arrays[0], arrays[1], arrays[2])
