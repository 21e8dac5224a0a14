"""Gait, gains, limits and planner choice of the twin's nominal controller (re-exported by controller.py)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import numpy as np
import numpy.typing as npt

from rina_logs.errors import ConfigError

Vec = npt.NDArray[np.float64]


def vec(values: tuple[float, ...]) -> Vec:
    """Return ``values`` as a float array."""
    return np.asarray(values, dtype=float)


@dataclass
class ControllerConfig:
    """Gait, gains and limits of the nominal controller; every value is checked in ``__post_init__``."""

    gait_period: float = 0.36  # s, one full trot cycle
    duty: float = 0.5  # fraction of the cycle each leg is in stance
    step_height: float = 0.08  # m, swing apex above lift-off
    touchdown_depth: float = 0.02  # m, the swing ends this far below the expected ground (reaches lower ground)
    swing_xy_end: float = 1.0  # fraction of the swing by which the foot has moved horizontally to its target
    body_height: float = 0.28  # m, base above the ground under the stance feet
    foot_radius: float = 0.02  # m, foot sphere radius (the foot frame is its centre)
    settle_time: float = 0.5  # s, four-leg stance after reset before the trot starts
    mu: float = 0.4  # friction the planner assumes; pyramid faces, so diagonal forces reach mu*sqrt(2) ~ 0.57
    fz_min: float = 2.0  # N, least normal force of a stance foot
    fz_max: float = 200.0  # N, largest normal force of a stance foot
    foot_k_v: float = 0.08  # s, Raibert velocity-feedback gain
    max_reach: float = 0.18  # m, largest horizontal touchdown offset from the hip
    hip_offset_y: float = 0.12675  # m, lateral nominal foot position from the centre line (hip + thigh offset)
    kp_pos: tuple[float, float, float] = (40.0, 40.0, 200.0)  # 1/s², base position (world)
    kd_pos: tuple[float, float, float] = (15.0, 15.0, 25.0)  # 1/s, base velocity (world)
    kp_ori: tuple[float, float, float] = (250.0, 250.0, 120.0)  # 1/s², base orientation (body)
    kd_ori: tuple[float, float, float] = (25.0, 25.0, 20.0)  # 1/s, base angular velocity (body)
    kp_swing: float = 500.0  # 1/s², swing foot position
    kd_swing: float = 40.0  # 1/s, swing foot velocity
    max_pos_error: float = 0.05  # m, horizontal lag of the integrated position target before it is dragged along
    max_yaw_error: float = 0.3  # rad, same for the yaw target
    cmd_slew_lin: float = 4.0  # m/s², slew limit on the commanded linear velocity
    cmd_slew_ang: float = 8.0  # rad/s², slew limit on the commanded yaw rate
    srb_weights: tuple[float, ...] = (1.0, 1.0, 1.0, 20.0, 20.0, 10.0)  # wrench error weights (force, moment)
    srb_regularisation: float = 1e-4
    wbic_w_base: tuple[float, ...] = (0.1, 0.1, 0.1, 0.1, 0.1, 0.1)  # weight of the base-acceleration relaxation
    wbic_w_force: float = 1.0  # weight of the deviation from the planned forces
    tau_max: tuple[float, float, float] = (23.7, 23.7, 35.55)  # N·m, hip, thigh, calf
    hip_xy: tuple[tuple[float, float], ...] = field(
        default=((0.1881, -1.0), (0.1881, 1.0), (-0.1881, -1.0), (-0.1881, 1.0))
    )  # x, sign of y, FR FL RR RL
    force_planner: str = "srb"  # "srb": instantaneous rigid-body fit of the PD accelerations; "mpc": convex MPC
    hold_xy_position: bool = True  # track an integrated xy position target (integral action on velocity)
    mpc_horizon: int = 10  # MPC steps
    mpc_dt: float = 0.03  # s, one MPC step; the plan is re-solved once per step
    # MPC force regularisation; None: Cheetah-Software's 4e-5 scaled to the model's mass (mpc.mass_scaled_alpha)
    mpc_alpha: float | None = None
    armature: tuple[float, float, float] = (0.0, 0.0, 0.0)  # kg·m² hip, thigh, calf the controller's model knows

    def __post_init__(self) -> None:
        vectors = {"kp_pos": 3, "kd_pos": 3, "kp_ori": 3, "kd_ori": 3, "srb_weights": 6, "wbic_w_base": 6, "tau_max": 3}
        if self.force_planner not in ("srb", "mpc"):
            raise ConfigError(f"controller config force_planner must be 'srb' or 'mpc', got {self.force_planner!r}")
        if not isinstance(self.hold_xy_position, bool):
            raise ConfigError(
                f"controller config hold_xy_position must be true or false, got {self.hold_xy_position!r}"
            )
        horizon = self.mpc_horizon
        if isinstance(horizon, bool) or not isinstance(horizon, int) or not 1 <= horizon <= 40:
            raise ConfigError(f"controller config mpc_horizon must be an integer in 1..40, got {horizon!r}")
        alpha = self.mpc_alpha
        if alpha is not None and (
            isinstance(alpha, bool) or not isinstance(alpha, int | float) or not math.isfinite(alpha) or alpha <= 0
        ):
            raise ConfigError(f"controller config mpc_alpha must be a positive number or null, got {alpha!r}")
        try:
            arm = np.asarray(self.armature, dtype=float)
        except (TypeError, ValueError):
            arm = np.zeros(0)
        if arm.shape != (3,) or not np.all(np.isfinite(arm)) or np.any(arm < 0) or np.any(arm > 1):
            raise ConfigError(f"controller config armature must be 3 numbers in [0, 1] kg·m², got {self.armature!r}")
        for f in fields(self):
            if f.name in vectors or f.name in (
                "hip_xy",
                "force_planner",
                "hold_xy_position",
                "mpc_horizon",
                "mpc_alpha",
                "armature",
            ):
                continue
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
                raise ConfigError(f"controller config {f.name} must be a finite number, got {value!r}")
        positive = (
            "gait_period",
            "step_height",
            "foot_radius",
            "mu",
            "fz_max",
            "kp_swing",
            "kd_swing",
            "max_pos_error",
            "max_yaw_error",
            "cmd_slew_lin",
            "cmd_slew_ang",
            "wbic_w_force",
            "max_reach",
            "srb_regularisation",
            "mpc_dt",
        )
        for name in positive:
            if getattr(self, name) <= 0:
                raise ConfigError(f"controller config {name} must be a positive number, got {getattr(self, name)!r}")
        checks = {
            "duty": 0.3 <= self.duty <= 0.8,
            "body_height": 0.22 <= self.body_height <= 0.32,
            "settle_time": 0.0 <= self.settle_time <= 10.0,
            "touchdown_depth": 0.0 <= self.touchdown_depth <= 0.05,
            "swing_xy_end": 0.5 <= self.swing_xy_end <= 1.0,
            "fz_min": 0.0 <= self.fz_min < self.fz_max,
            "foot_k_v": 0.0 <= self.foot_k_v <= 1.0,
            "hip_offset_y": 0.0 < self.hip_offset_y < 0.3,
        }
        for name, ok in checks.items():
            if not ok:
                raise ConfigError(f"controller config {name} is out of range, got {getattr(self, name)!r}")
        for name, n in vectors.items():
            try:
                arr = np.asarray(getattr(self, name), dtype=float)
            except (TypeError, ValueError):
                arr = np.zeros(0)
            if arr.shape != (n,) or not np.all(np.isfinite(arr)) or np.any(arr <= 0):
                raise ConfigError(f"controller config {name} must be {n} positive numbers, got {getattr(self, name)!r}")
        try:
            hips = np.asarray(self.hip_xy, dtype=float)
        except (TypeError, ValueError):
            hips = np.zeros(0)
        if hips.shape != (4, 2) or not np.all(np.isfinite(hips)) or not np.all(np.abs(hips[:, 1]) == 1.0):
            raise ConfigError(f"controller config hip_xy must be 4 pairs (x, ±1), got {self.hip_xy!r}")

    def as_dict(self) -> dict[str, object]:
        """Return the configuration as plain values (for run metadata)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}
