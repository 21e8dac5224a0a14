"""The identified model as a feed-forward compensator for the twin and replay: ``physics:PARAMS.json``.

With the effects of a diagnosis, the joints receive ``s ⊙ u + b + τ_passive(q, dq)`` for a command ``u``
(motor scale s, bias b, friction and springs τ_passive), and the motion the controller planned needs
``a_ex + Δ`` where Δ is what the extra inertia (payload, link masses) adds to a_act. The compensator
returns ŷ so that the motors, given ``a_ex − ŷ``, deliver exactly that:
``ŷ = a_ex − (a_ex + Δ − b − τ_passive) / s``. A command delay cannot be undone by a causal
feed-forward and is left out (the report still names it). Δ puts the extra load on the legs in stance:
those the foot-force sensors report (``ControllerObs.foot_force``, with the estimator's on/off
hysteresis), or without sensors the feet nearest the ground.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from rina_logs.diagnose.augment import ModelEffect, load_params
from rina_logs.diagnose.effects import EFFECTS
from rina_logs.errors import ConfigError
from rina_logs.estimation.config import EstimateConfig
from rina_logs.replay.twin.compensator import WrenchFeed
from rina_logs.robots.model import RobotModel, load_robot
from rina_logs.run import LEGS

if TYPE_CHECKING:
    from rina_logs.replay.twin.controller import ControllerObs

FloatArray = npt.NDArray[np.float64]
INERTIAL = ("payload", "link_mass")
STANCE_HEIGHT_M = 0.015  # without foot sensors: a foot within this height of the lowest foot is taken to be in stance


class PhysicsCompensator(WrenchFeed):
    """Feed-forward from a diagnosis' params JSON (see the module docstring); in the twin's loop fed as a wrench."""

    name = "physics"

    def __init__(self, params_path: str | Path) -> None:
        p = Path(params_path)
        doc, self.effects = load_params(p)
        self.scale = np.ones(12)
        for e in self.effects:
            if e.candidate.effect == "motor_scale":
                self.scale[list(e.candidate.joints)] *= e.params["scale"]
        self.torque_effects: list[ModelEffect] = [
            e for e in self.effects if e.candidate.effect in ("joint_friction", "joint_spring", "torque_bias")
        ]
        self.nominal: RobotModel | None = None
        self.augmented: RobotModel | None = None
        if any(e.candidate.effect in INERTIAL for e in self.effects):
            self.nominal = load_robot(doc.get("base_model"))
            self.augmented = load_robot(p.parent / str(doc.get("augmented_model", "augmented.xml")))
            self._data_nom, self._data_aug = self.nominal.new_data(), self.augmented.new_data()
        self._prev_v: FloatArray | None = None
        self._prev_t = 0.0
        est = EstimateConfig()
        self._force_on, self._force_off = est.force_on_n, est.force_off_n  # the estimator's contact hysteresis
        self._contact = np.ones(4, dtype=bool)

    def reset(self) -> None:
        """Forget the previous velocity (used for the acceleration of the inertial part) and the stance flags."""
        self._prev_v, self._prev_t = None, 0.0
        self._contact = np.ones(4, dtype=bool)

    def update(self, obs: ControllerObs, a_ex: np.ndarray, y_prev: np.ndarray | None) -> np.ndarray:
        """Return ŷ_t (12,) for the command ``a_ex``."""
        q, dq = np.asarray(obs.q, dtype=float)[None], np.asarray(obs.dq, dtype=float)[None]
        tau = np.asarray(a_ex, dtype=float)[None]
        passive = np.zeros((1, 12))
        for e in self.torque_effects:
            torque = EFFECTS[e.candidate.effect].motor_torque
            if torque is not None:
                passive += torque(e.params, e.candidate, q, dq, tau)
        extra = self._inertial_extra(obs) if self.augmented is not None else np.zeros(12)
        command = (a_ex + extra - passive[0]) / self.scale
        return np.asarray(a_ex - command, dtype=np.float64)

    def _stance(self, obs: ControllerObs, q_pin: FloatArray) -> npt.NDArray[np.bool_]:
        """Return the legs that carry load: foot-force sensors with hysteresis, else the feet nearest the ground.

        The load the payload adds goes to the stance legs only, so a swing leg taken for stance gets a torque
        that kicks it; foot heights alone mistake a swing foot near lift-off or touchdown for stance, and in the
        loop that doubled the tracking error (7.5 lb F: 0.068 against 0.038 m/s uncompensated; 0.033 with the
        sensors).
        """
        if obs.foot_force is not None and np.all(np.isfinite(obs.foot_force)):
            f = np.asarray(obs.foot_force, dtype=np.float64)
            self._contact = (f > self._force_on) | (self._contact & (f >= self._force_off))
            return self._contact.copy()
        robot = self.nominal
        assert robot is not None
        pin.framesForwardKinematics(robot.model, self._data_nom, q_pin)
        heights = np.array([self._data_nom.oMf[robot.foot_frames[leg]].translation[2] for leg in LEGS])
        return np.asarray(heights < heights.min() + STANCE_HEIGHT_M)

    def _inertial_extra(self, obs: ControllerObs) -> FloatArray:
        """Return a_act(augmented) − a_act(nominal) (12,) at this state, over the legs :meth:`_stance` names."""
        from rina_logs.dynamics import actual_torque_sample

        assert self.nominal is not None and self.augmented is not None
        robot = self.nominal
        rot = pin.Quaternion(*np.asarray(obs.base_quat_wxyz, dtype=float)).toRotationMatrix()
        q_pin = robot.configuration(obs.base_pos, obs.base_quat_wxyz, obs.q)
        v_pin = robot.velocity(rot.T @ np.asarray(obs.base_linvel_world), obs.base_angvel_body, obs.dq)
        vdot = np.zeros_like(v_pin)
        if self._prev_v is not None and obs.t > self._prev_t:
            vdot = (v_pin - self._prev_v) / (obs.t - self._prev_t)
        self._prev_v, self._prev_t = v_pin, float(obs.t)
        contact = self._stance(obs, q_pin)
        nominal = actual_torque_sample(robot, self._data_nom, q_pin, v_pin, vdot, contact)
        augmented = actual_torque_sample(self.augmented, self._data_aug, q_pin, v_pin, vdot, contact)
        return np.asarray(augmented - nominal, dtype=np.float64)


def _factory(arg: str | None) -> PhysicsCompensator:
    """Return the physics compensator of the diagnosis params JSON ``arg``."""
    if not arg:
        raise ConfigError("compensator 'physics' needs the params JSON of a diagnosis: physics:PATH/params.json")
    return PhysicsCompensator(arg)


#: the twin's ``physics:PARAMS.json`` compensator; the caller passes it in (see ``rina_logs.plugins``)
FACTORIES = {"physics": _factory}
