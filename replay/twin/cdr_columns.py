"""ROS 2 CDR messages of a whole stream at once: the same bytes as rosbags' ``serialize_cdr``, built from columns.

A twin log has tens of thousands of messages per minute whose layout never changes within a stream (constant frame
ids, joint names and array lengths), so each stream's messages are rows of one byte matrix: constant bytes (the
encapsulation header, string lengths and contents, sequence counts) written once per column, the numbers copied
in as little-endian columns at their CDR offsets (aligned to their size from the start of the payload, as CDR
and rosbags do). ``tests/twin/test_cdr_columns.py`` checks every message against ``serialize_cdr``.
"""

from __future__ import annotations

import struct
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

if TYPE_CHECKING:
    from rina_logs.replay.twin.writers import LogStreams

CDR_LE = b"\x00\x01\x00\x00"  # encapsulation header: CDR, little endian


class CdrColumns:
    """Builds the rows of one stream: ``n`` messages of the same layout."""

    def __init__(self, n: int) -> None:
        self.n = int(n)
        self.pos = 0  # offset in the payload (after the 4-byte encapsulation header)
        self._consts: list[tuple[int, bytes]] = []
        self._cols: list[tuple[int, npt.NDArray[np.uint8]]] = []

    def _align(self, size: int) -> None:
        self.pos += -self.pos % size

    def _const(self, data: bytes) -> None:
        self._consts.append((self.pos, data))
        self.pos += len(data)

    def u32(self, value: int) -> None:
        """Append a constant uint32 (sequence counts, string lengths, integer fields)."""
        self._align(4)
        self._const(struct.pack("<I", value))

    def string(self, text: str) -> None:
        """Append a constant string: uint32 length with the NUL, then the bytes and the NUL."""
        data = text.encode() + b"\0"
        self.u32(len(data))
        self._const(data)

    def column(self, values: npt.ArrayLike, dtype: str) -> None:
        """Append a per-message column (n, k) of ``dtype`` ('<f8', '<i4', '<u4'), aligned to its item size."""
        raw = np.asarray(values)
        width = 1 if raw.ndim <= 1 else int(np.prod(raw.shape[1:]))  # from the shape: a stream may have 0 messages
        arr = np.ascontiguousarray(raw.reshape(self.n, width), dtype=dtype)
        self._align(arr.itemsize)
        self._cols.append((self.pos, arr.view(np.uint8).reshape(self.n, width * arr.itemsize)))
        self.pos += arr.shape[1] * arr.itemsize

    def zeros_f64(self, count: int) -> None:
        """Append a constant fixed-size float64 array of zeros (the covariances)."""
        self._align(8)
        self._const(bytes(8 * count))

    def f64_sequence(self, values: npt.ArrayLike | None, width: int) -> None:
        """Append a float64[] field: its count, then (when not empty) the per-message column."""
        self.u32(width)
        if width and values is not None:
            self.column(values, "<f8")

    def header(self, t_ns: npt.NDArray[np.int64], frame: str) -> None:
        """Append a std_msgs/Header: the stamp split into (sec, nanosec) per message, then the frame id."""
        sec, nsec = np.divmod(np.asarray(t_ns, dtype=np.int64), 1_000_000_000)
        self.column(sec, "<i4")
        self.column(nsec, "<u4")
        self.string(frame)

    def rows(self) -> list[bytes]:
        """Return the ``n`` serialised messages (encapsulation header included)."""
        buf = np.zeros((self.n, 4 + self.pos), dtype=np.uint8)
        buf[:, :4] = np.frombuffer(CDR_LE, dtype=np.uint8)
        for pos, data in self._consts:
            buf[:, 4 + pos : 4 + pos + len(data)] = np.frombuffer(data, dtype=np.uint8)
        for pos, col in self._cols:
            buf[:, 4 + pos : 4 + pos + col.shape[1]] = col
        return [row.tobytes() for row in buf]


def _joint_states(
    t_ns: npt.NDArray[np.int64], names: list[str], arrays: list[npt.NDArray[np.float64] | None]
) -> list[bytes]:
    """Return sensor_msgs/JointState rows: frame "base", the names, position/velocity/effort (None: empty)."""
    b = CdrColumns(len(t_ns))
    b.header(t_ns, "base")
    b.u32(len(names))
    for name in names:
        b.string(name)
    for arr in arrays:
        b.f64_sequence(arr, 0 if arr is None else len(names))
    return b.rows()


def string_row(text: str) -> bytes:
    """Return the CDR bytes of one std_msgs/String."""
    b = CdrColumns(1)
    b.string(text)
    return b.rows()[0]


def stream_rows(s: LogStreams) -> dict[str, list[bytes]]:
    """Return topic -> its messages' CDR bytes for every stream of ``s`` but the metadata (as ``_messages``)."""
    wxyz_to_xyzw = [1, 2, 3, 0]
    out = {
        "/joint_states": _joint_states(s.joint_t_ns, list(s.joint_names), [s.q, s.dq, s.tau_meas]),
        "/joint_commands": _joint_states(s.cmd_t_ns, list(s.joint_names), [None, None, s.tau_cmd]),
    }
    b = CdrColumns(len(s.cmd_vel_t_ns))  # geometry_msgs/Twist: linear, angular
    b.column(s.cmd_lin, "<f8")
    b.column(s.cmd_ang, "<f8")
    out["/cmd_vel"] = b.rows()
    b = CdrColumns(len(s.imu_t_ns))
    b.header(s.imu_t_ns, "imu")
    b.column(np.asarray(s.imu_quat_wxyz)[:, wxyz_to_xyzw], "<f8")
    b.zeros_f64(9)
    b.column(s.imu_gyro, "<f8")
    b.zeros_f64(9)
    b.column(s.imu_acc, "<f8")
    b.zeros_f64(9)
    out["/imu"] = b.rows()
    if s.contacts_t_ns is not None and s.foot_forces is not None:
        b = CdrColumns(len(s.contacts_t_ns))
        b.u32(1)  # layout.dim: one dimension
        b.string("FR,FL,RR,RL")
        b.u32(4)  # size
        b.u32(4)  # stride
        b.u32(0)  # data_offset
        b.f64_sequence(s.foot_forces, 4)
        out["/foot_contacts"] = b.rows()
    if s.odom_t_ns is not None and s.odom_pos is not None and s.odom_quat_wxyz is not None:
        assert s.odom_linvel_body is not None and s.odom_angvel_body is not None
        b = CdrColumns(len(s.odom_t_ns))
        b.header(s.odom_t_ns, "world")
        b.string("base")
        b.column(s.odom_pos, "<f8")
        b.column(np.asarray(s.odom_quat_wxyz)[:, wxyz_to_xyzw], "<f8")
        b.zeros_f64(36)
        b.column(s.odom_linvel_body, "<f8")
        b.column(s.odom_angvel_body, "<f8")
        b.zeros_f64(36)
        out["/ground_truth/odom"] = b.rows()
    return out
