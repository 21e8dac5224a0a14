"""The wide CSV that ``write_log`` writes: Run column names on the joint-state clock, metadata on line one."""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from rina_logs.errors import ConfigError
from rina_logs.run import CMD_FIELDS, JOINT_NAMES, LEGS, WXYZ, XYZ, columns
from rina_logs.spatial import quat_rotate

if TYPE_CHECKING:
    from rina_logs.replay.twin.writers import LogStreams

IntArray = npt.NDArray[np.int64]
FloatArray = npt.NDArray[np.float64]


def _hold(t_src: IntArray, values: FloatArray, t_dst: IntArray) -> FloatArray:
    """Return ``values`` held (last sample at or before) on ``t_dst``; NaN before the first sample."""
    if len(t_src) == 0:
        return np.full((len(t_dst), values.shape[1]), np.nan)
    idx = np.searchsorted(t_src, t_dst, side="right") - 1
    out = values[np.clip(idx, 0, None)].astype(np.float64)
    out[idx < 0] = np.nan
    return out


def write_csv(path: Path, s: LogStreams) -> None:
    """Write the streams as one wide CSV on the joint-state clock in Run column names (exact decimals)."""
    t = np.asarray(s.joint_t_ns, dtype=np.int64)
    order = _joint_order(s.joint_names)
    blocks: list[tuple[list[str], FloatArray]] = [
        (columns("q"), s.q[:, order]), (columns("dq"), s.dq[:, order]), (columns("tau_meas"), s.tau_meas[:, order]),
        (columns("tau_cmd"), _hold(s.cmd_t_ns, s.tau_cmd[:, order], t)),
        (columns("imu_quat"), _hold(s.imu_t_ns, s.imu_quat_wxyz, t)),
        (columns("imu_gyro"), _hold(s.imu_t_ns, s.imu_gyro, t)),
        (columns("imu_acc"), _hold(s.imu_t_ns, s.imu_acc, t)),
        ([f"cmd_{f}" for f in CMD_FIELDS], _hold(s.cmd_vel_t_ns, np.hstack([s.cmd_lin, s.cmd_ang]), t)),
    ]  # fmt: skip
    if s.contacts_t_ns is not None and s.foot_forces is not None:
        blocks.append(([f"foot_force_{leg}" for leg in LEGS], _hold(s.contacts_t_ns, s.foot_forces, t)))
    if s.odom_t_ns is not None:
        assert s.odom_pos is not None and s.odom_quat_wxyz is not None
        assert s.odom_linvel_body is not None and s.odom_angvel_body is not None
        blocks += [
            ([f"gt_pos_{a}" for a in XYZ], _hold(s.odom_t_ns, s.odom_pos, t)),
            ([f"gt_quat_{a}" for a in WXYZ], _hold(s.odom_t_ns, s.odom_quat_wxyz, t)),
            # the CSV is already on the Run's conventions: linear velocity in the world frame
            ([f"gt_linvel_{a}" for a in XYZ], _hold(s.odom_t_ns, quat_rotate(s.odom_quat_wxyz, s.odom_linvel_body), t)),
            ([f"gt_angvel_{a}" for a in XYZ], _hold(s.odom_t_ns, s.odom_angvel_body, t)),
        ]
    names = ["t_ns"] + [c for cols, _ in blocks for c in cols]
    data = np.hstack([arr for _, arr in blocks]) if blocks else np.zeros((len(t), 0))
    with open(path, "w", encoding="utf-8", newline="") as fh:
        fh.write(f"# rina_logs: {json.dumps(s.metadata, sort_keys=True)}\n")
        fh.write(",".join(names) + "\n")
        table = np.hstack([t[:, None].astype(np.float64), data])
        # %.17g round-trips float64 exactly; t_ns is an integer below 2**53 only for short clocks, so write it apart
        body = np.char.add(t.astype(str)[:, None], np.char.add(",", _format_rows(table[:, 1:])[:, None]))
        fh.write("\n".join(body[:, 0].tolist()))
        fh.write("\n")


def _format_rows(data: FloatArray) -> npt.NDArray[np.str_]:
    """Return each row of ``data`` as a comma-joined string of exact (round-tripping) decimals."""
    if data.shape[1] == 0:
        return np.full(len(data), "", dtype=str)
    cells = np.char.mod("%.17g", data)
    row = cells[:, 0]
    for j in range(1, data.shape[1]):
        row = np.char.add(np.char.add(row, ","), cells[:, j])
    return row


def _joint_order(names: list[str]) -> list[int]:
    """Return indices that put ``names`` into Unitree order (accepts ``FR_hip`` and ``FR_hip_joint``)."""
    short = [n.removesuffix("_joint") for n in names]
    missing = [j for j in JOINT_NAMES if j not in short]
    if missing:
        raise ConfigError(f"LogStreams.joint_names lacks {missing}; it has {names}")
    return [short.index(j) for j in JOINT_NAMES]
