"""The Go1's joint and leg names (Unitree order), below the Run schema that names its columns after them."""

from __future__ import annotations

JOINT_NAMES: tuple[str, ...] = (
    "FR_hip", "FR_thigh", "FR_calf",
    "FL_hip", "FL_thigh", "FL_calf",
    "RR_hip", "RR_thigh", "RR_calf",
    "RL_hip", "RL_thigh", "RL_calf",
)  # fmt: skip
LEGS: tuple[str, ...] = ("FR", "FL", "RR", "RL")


def model_joint_name(joint: str) -> str:
    """Return the model's joint name (``FR_hip`` -> ``FR_hip_joint``)."""
    return f"{joint}_joint"
