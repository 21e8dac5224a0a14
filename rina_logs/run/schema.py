"""Column names and units of a Run: the schema every stage reads and writes.

Columns are flat and named ``<group>_<field>[_<joint|leg|axis>]``; ``COLUMN_GROUPS`` lists every group with
its unit. Joint groups take the Run's joint names as suffixes.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Union

import numpy as np
import numpy.typing as npt

from rina_logs.errors import SchemaError
from rina_logs.robots.go1.joints import JOINT_NAMES, LEGS, model_joint_name

__all__ = [
    "CMD_FIELDS", "COLUMN_GROUPS", "JOINT", "JOINT_NAMES", "LEGS", "PARQUET_META_KEY", "SCHEMA_VERSION",
    "TIME_COLUMNS", "WRENCH", "WXYZ", "XYZ", "ColumnGroup", "FloatArray", "JSONValue", "columns", "group",
    "model_joint_name", "schema_unit", "schema_units",
]  # fmt: skip

SCHEMA_VERSION = 1
PARQUET_META_KEY = b"rina_logs"

XYZ: tuple[str, ...] = ("x", "y", "z")
WXYZ: tuple[str, ...] = ("w", "x", "y", "z")
CMD_FIELDS: tuple[str, ...] = ("vx", "vy", "vz", "wx", "wy", "wz")
WRENCH: tuple[str, ...] = ("fx", "fy", "fz", "mx", "my", "mz")

FloatArray = npt.NDArray[np.float64]
JSONValue = Union[str, int, float, bool, None, list["JSONValue"], dict[str, "JSONValue"]]  # noqa: UP007


# --- column groups -------------------------------------------------------------------
# (group prefix, unit, suffixes, description). A column is `<prefix>_<suffix>`.
# Joint groups take the Run's joint names as suffixes.
JOINT = "<joint>"


@dataclass(frozen=True)
class ColumnGroup:
    """A family of columns sharing a prefix and a unit."""

    prefix: str
    unit: str
    suffixes: tuple[str, ...] | str
    description: str

    def columns(self, joints: Sequence[str] = JOINT_NAMES) -> list[str]:
        """Return the column names of this group for the given joints."""
        suffixes = tuple(joints) if self.suffixes == JOINT else self.suffixes
        return [f"{self.prefix}_{s}" for s in suffixes]


COLUMN_GROUPS: tuple[ColumnGroup, ...] = (
    # joints, raw
    ColumnGroup("q", "rad", JOINT, "joint position"),
    ColumnGroup("dq", "rad/s", JOINT, "joint velocity"),
    ColumnGroup("ddq", "rad/s^2", JOINT, "joint acceleration"),
    ColumnGroup("tau_meas", "N*m", JOINT, "measured joint torque (motor estimate)"),
    ColumnGroup("tau_cmd", "N*m", JOINT, "a_ex: commanded torque as the motor applied it"),
    ColumnGroup("tau_ff", "N*m", JOINT, "feed-forward torque part of the command"),
    ColumnGroup("q_des", "rad", JOINT, "commanded joint position (PD part)"),
    ColumnGroup("dq_des", "rad/s", JOINT, "commanded joint velocity (PD part)"),
    ColumnGroup("kp", "N*m/rad", JOINT, "commanded position gain"),
    ColumnGroup("kd", "N*m*s/rad", JOINT, "commanded velocity gain"),
    ColumnGroup(
        "f_cart",
        "N",
        tuple(f"{leg}_{a}" for leg in LEGS for a in XYZ),
        "commanded foot force f_ff + Kp_cart (p_des - p) + Kd_cart (v_des - v), leg frame (Cheetah LCM)",
    ),
    ColumnGroup("tau_cart", "N*m", JOINT, "joint torque of the commanded foot force, J^T f_cart (part of a_ex)"),
    # IMU (body frame; acc is specific force, +9.81 on z at rest)
    ColumnGroup("imu_quat", "1", WXYZ, "IMU orientation, world from base, (w, x, y, z)"),
    ColumnGroup("imu_gyro", "rad/s", XYZ, "IMU angular velocity, base frame"),
    ColumnGroup("imu_acc", "m/s^2", XYZ, "IMU specific force, base frame"),
    # expected behaviour b_ex (commanded body-frame twist)
    ColumnGroup("cmd", "m/s|rad/s", CMD_FIELDS, "b_ex: commanded base twist, base frame"),
    # foot sensors
    ColumnGroup("foot_force", "N", LEGS, "measured foot contact force (normal)"),
    # ground truth (twin or motion capture)
    ColumnGroup("gt_pos", "m", XYZ, "ground-truth base position, world"),
    ColumnGroup("gt_quat", "1", WXYZ, "ground-truth base orientation (w, x, y, z)"),
    ColumnGroup("gt_linvel", "m/s", XYZ, "ground-truth base linear velocity, world"),
    ColumnGroup("gt_angvel", "rad/s", XYZ, "ground-truth base angular velocity, base frame"),
    ColumnGroup("gt_contact", "1", LEGS, "ground-truth contact flag (0/1)"),
    ColumnGroup("gt_force", "N", LEGS, "ground-truth normal contact force"),
    # estimation stage
    ColumnGroup("est_pos", "m", XYZ, "estimated base position, world (smoothed)"),
    ColumnGroup("est_linvel", "m/s", XYZ, "estimated base linear velocity, world (smoothed)"),
    ColumnGroup("est_linvel_causal", "m/s", XYZ, "causal Kalman filter base velocity, world"),
    ColumnGroup("est_quat", "1", WXYZ, "estimated base orientation (w, x, y, z)"),
    ColumnGroup("est_angvel", "rad/s", XYZ, "estimated base angular velocity, base frame"),
    ColumnGroup("est_linacc", "m/s^2", XYZ, "estimated base linear acceleration, world"),
    ColumnGroup("est_angacc", "rad/s^2", XYZ, "estimated base angular acceleration, base frame"),
    ColumnGroup("contact", "1", LEGS, "estimated contact flag (0/1)"),
    # dynamics stage
    ColumnGroup("a_act", "N*m", JOINT, "a_act: joint torque the measured motion needed"),
    ColumnGroup("res", "N*m", JOINT, "y = a_act - a_ex"),
    ColumnGroup("rfree", "N*m", JOINT, "contact-free residual r, joint rows"),
    ColumnGroup("rfree_base", "N|N*m", WRENCH, "contact-free residual r, base rows"),
    ColumnGroup("fhat_FR", "N", XYZ, "estimated stance force, FR foot, world"),
    ColumnGroup("fhat_FL", "N", XYZ, "estimated stance force, FL foot, world"),
    ColumnGroup("fhat_RR", "N", XYZ, "estimated stance force, RR foot, world"),
    ColumnGroup("fhat_RL", "N", XYZ, "estimated stance force, RL foot, world"),
    # replay stage
    ColumnGroup("yhat", "N*m", JOINT, "predicted residual (compensation)"),
    ColumnGroup("a_rina", "N*m", JOINT, "compensated command a_ex - yhat"),
)
TIME_COLUMNS: dict[str, str] = {"t_ns": "ns", "t": "s"}


def group(prefix: str) -> ColumnGroup:
    """Return the column group with this prefix."""
    for g in COLUMN_GROUPS:
        if g.prefix == prefix:
            return g
    known = ", ".join(g.prefix for g in COLUMN_GROUPS)
    raise SchemaError(f"unknown column group {prefix!r}; known: {known}")


def columns(prefix: str, joints: Sequence[str] = JOINT_NAMES) -> list[str]:
    """Return the column names of group ``prefix`` (``columns('q')`` -> ``q_FR_hip``…)."""
    return group(prefix).columns(joints)


def schema_unit(column: str, joints: Sequence[str] = JOINT_NAMES) -> str | None:
    """Return the schema's unit for a column name, or None for a column it does not know."""
    return schema_units(joints).get(column)


def schema_units(joints: Sequence[str] = JOINT_NAMES) -> dict[str, str]:
    """Return the schema's unit of every column it knows for these joints (the longest matching prefix wins)."""
    units: dict[str, str] = {}
    for g in sorted(COLUMN_GROUPS, key=lambda g: len(g.prefix)):  # (prefixes of one length never share a column)
        units.update(dict.fromkeys(g.columns(joints), g.unit))
    units.update(TIME_COLUMNS)
    return units
