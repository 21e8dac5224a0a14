"""Twin presets: which controller, plant and state estimate a twin run uses, by name (``go1`` is the default).

``go1-calibrated`` is go1 with two values fitted to the real robot's Table I (see its entry). ``legacy`` is the twin
as it was before the go1 preset (SRB force fit, integrated xy position target, ideal motors,
true base velocity), kept so that earlier results reproduce. ``go1`` aims at the real Go1 under the MIT-style
stack (paper Table I, WBIC column): a velocity loop without xy integral action and real-robot-like gains, stance
forces from a convex MPC over the gait schedule (the real controller's weights and force regularisation, the
latter scaled from the Mini Cheetah's mass to the Go1's: ``mpc.mass_scaled_alpha``), a 1 kHz joint PD on the
whole-body step's joint targets, a plant with the geared motors' reflected rotor inertia (armature), joint
friction and a torque-speed limit, and a controller that runs on a base-velocity estimate with lag, correlated
noise and yaw drift. The controller's model knows the armature (Pinocchio ``model.armature``), as the real
controller's model does; it never knows the payload.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from rina_logs.errors import ConfigError

if TYPE_CHECKING:
    from rina_logs.replay.twin.controller import ControllerConfig


RESIDUAL_BASE_ACC: tuple[str, ...] = ("imu", "diff")


@dataclass(frozen=True)
class EstimateError:
    """Error model of the robot's base-velocity estimate: lag, correlated (AR(1)) noise and yaw drift."""

    lag_s: float = 0.0  # s, the estimate is the true velocity this long ago
    sigma: float = 0.0  # m/s, stationary standard deviation of the correlated noise per world axis (x, y)
    sigma_z: float = 0.0  # m/s, same for z
    tau_s: float = 0.1  # s, correlation time of the noise
    yaw_drift: float = 0.0  # rad/s, drift of the estimated heading

    @property
    def active(self) -> bool:
        """Return whether the estimate differs from the truth at all."""
        return self.lag_s > 0 or self.sigma > 0 or self.sigma_z > 0 or self.yaw_drift != 0


@dataclass(frozen=True)
class TwinPreset:
    """Controller settings, plant additions and state-estimate error of one twin preset."""

    name: str
    description: str
    controller: dict[str, object] = field(default_factory=dict)  # ControllerConfig overrides
    armature: tuple[float, float, float] = (0.0, 0.0, 0.0)  # kg·m², hip, thigh, calf (plant and controller model)
    coulomb: float = 0.0  # N·m, joint Coulomb friction of the plant
    viscous: float = 0.0  # N·m·s/rad
    no_load_speed: tuple[float, float, float] | None = None  # rad/s, hip, thigh, calf: torque-speed limit
    full_torque_speed: float = 0.4  # fraction of the no-load speed up to which the motor gives full torque
    joint_kp: float = 0.0  # N·m/rad, 1 kHz joint PD on the controller's joint targets (0: torque only)
    joint_kd: float = 0.0  # N·m·s/rad
    estimate: EstimateError = field(default_factory=EstimateError)
    # how the loop's residual probe gets the base's linear acceleration for a_act: "imu" (the accelerometer, as the
    # real robot measures it) or "diff" (the step difference of the controller's base-velocity estimate)
    residual_base_acc: str = "diff"
    # the feet's contact on named terrains, MuJoCo solref (time constant s, damping ratio), instead of the terrain's:
    # a rubber foot rebounds on hard ground, while soft ground damps the contact whatever the foot
    ground_solref: tuple[tuple[str, tuple[float, float]], ...] = ()
    # rad: the controller's orientation safety check. When the estimated |roll| or |pitch| reaches it the
    # controller stops (goes passive) and the run has failed, as on the real robot, whose MIT-style stack does so at
    # 0.5 rad (Cheetah-Software, SafetyChecker::checkSafeOrientation); None: only a physical fall ends a run
    safety_tilt: float | None = None

    def __post_init__(self) -> None:
        if self.residual_base_acc not in RESIDUAL_BASE_ACC:
            raise ConfigError(f"twin preset {self.name!r}: residual_base_acc {self.residual_base_acc!r} unknown; "
                              f"known: {', '.join(RESIDUAL_BASE_ACC)}")  # fmt: skip
        tilt = self.safety_tilt
        if tilt is not None and (isinstance(tilt, bool) or not isinstance(tilt, int | float) or not 0 < tilt <= 1.0):
            raise ConfigError(f"twin preset {self.name!r}: safety_tilt must be a number in (0, 1] rad or None, "
                              f"got {tilt!r}")  # fmt: skip
        for terrain, solref in self.ground_solref:
            if len(solref) != 2 or not all(v > 0 for v in solref):
                raise ConfigError(f"twin preset {self.name!r}: ground_solref for {terrain!r} must be two positive "
                                  f"numbers (time constant s, damping ratio), got {solref!r}")  # fmt: skip

    def ground_contact(self, terrain: str) -> tuple[float, float] | None:
        """Return the feet's contact solref this preset sets on ``terrain``, None to keep the terrain's."""
        return dict(self.ground_solref).get(terrain)

    def as_dict(self) -> dict[str, object]:
        """Return the preset as plain values (for run metadata)."""
        est = self.estimate
        return {
            "name": self.name,
            "controller": dict(self.controller),
            "armature": list(self.armature),
            "coulomb": self.coulomb,
            "viscous": self.viscous,
            "no_load_speed": None if self.no_load_speed is None else list(self.no_load_speed),
            "full_torque_speed": self.full_torque_speed,
            "joint_kp": self.joint_kp,
            "joint_kd": self.joint_kd,
            "residual_base_acc": self.residual_base_acc,
            "ground_solref": {terrain: list(solref) for terrain, solref in self.ground_solref},
            "safety_tilt": self.safety_tilt,
            "estimate": {
                "lag_s": est.lag_s,
                "sigma": est.sigma,
                "sigma_z": est.sigma_z,
                "tau_s": est.tau_s,
                "yaw_drift": est.yaw_drift,
            },
        }


TWIN_PRESETS: dict[str, TwinPreset] = {
    "legacy": TwinPreset(
        "legacy",
        "the twin before the go1 preset: SRB force fit, xy position integral, ideal motors, true base velocity",
        controller={"force_planner": "srb", "hold_xy_position": True},
    ),
    "go1": TwinPreset(
        "go1",
        "MPC forces (Cheetah-Software's regularisation scaled to the Go1's mass) + WBIC, no xy integral, "
        "armature 0.01/0.01/0.02 kg·m², friction, torque-speed limit, joint PD, velocity estimate with 20 ms lag, "
        "0.04 m/s correlated noise, yaw drift",
        controller={
            "force_planner": "mpc",
            "hold_xy_position": False,
            "kd_pos": (7.0, 7.0, 25.0),
            "kp_ori": (100.0, 100.0, 120.0),
            "kd_ori": (10.0, 10.0, 20.0),
        },
        armature=(0.01, 0.01, 0.02),
        coulomb=0.1,
        viscous=0.02,
        # Go1 joint motors: 30.1 rad/s (hip, thigh) and 20.1 rad/s (calf, 1.5x gearing) no-load joint speed
        no_load_speed=(30.1, 30.1, 20.1),
        joint_kp=3.0,
        joint_kd=0.3,
        estimate=EstimateError(lag_s=0.02, sigma=0.04, sigma_z=0.02, tau_s=0.1, yaw_drift=0.005),
        # the step difference of that estimate put 3.5-6 N·m rms of noise on every joint's residual; the
        # accelerometer 1-2.4 (0 lb, 6 s, README issue 16)
        residual_base_acc="imu",
        safety_tilt=0.5,
    ),
}
# go1 calibrated to Table I's WBIC column (README, "The go1 twin against the real Go1"): the whole-body step's
# base-acceleration relaxation weight at 0.001 instead of Cheetah-Software's 0.1 (the paper's controller weights
# are not published; this is the value fitted), so the MPC's forces pass through with its soft roll and pitch
# weights, and the rubber feet rebounding on concrete (damping ratio 0.35 instead of 1: about 30 % of the speed)
TWIN_PRESETS["go1-calibrated"] = dataclasses.replace(
    TWIN_PRESETS["go1"],
    name="go1-calibrated",
    description="go1 with the WBIC base relaxation weight at 0.001 (fitted to Table I) and rubber feet that "
    "rebound on concrete (contact damping ratio 0.35)",
    controller={**TWIN_PRESETS["go1"].controller, "wbic_w_base": (0.001,) * 6},
    ground_solref=(("concrete", (0.02, 0.35)),),
)
DEFAULT_PRESET = "go1"


def get_preset(name: str) -> TwinPreset:
    """Return the twin preset called ``name``; an unknown name lists the known ones."""
    if name not in TWIN_PRESETS:
        raise ConfigError(f"unknown twin preset {name!r}; known: {', '.join(TWIN_PRESETS)}")
    return TWIN_PRESETS[name]


def controller_config(name: str) -> ControllerConfig:
    """Return the controller configuration of the twin preset ``name`` (its model knows the preset's armature)."""
    from rina_logs.replay.twin.controller import ControllerConfig

    preset = get_preset(name)
    # the preset keeps its overrides as dict[str, object]: a wrong key fails here with a TypeError at run time
    return ControllerConfig(**{**preset.controller, "armature": preset.armature})  # type: ignore[arg-type]
