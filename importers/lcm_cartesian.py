"""Return the cartesian part of a Cheetah-software leg command: the foot force and its joint torque Jᵀ f.

MIT Cheetah-software's LegController applies, per leg,
``tau = tau_ff + Jᵀ (f_ff + Kp_cart (p_des − p) + Kd_cart (v_des − v)) + Kp_joint (q_des − q) + Kd_joint (qd_des − qd)``
with ``p, v`` the foot position and velocity it measured in the same control tick, in the leg frame (axes
aligned with the body). The importer keeps the foot force ``f_cart`` (N, per leg x, y, z) and its joint
torque ``tau_cart = Jᵀ f_cart`` as parts of a_ex, beside the joint PD parts.

``f_cart`` needs the measured ``p, v`` of the command's own tick: Cheetah-software publishes the command just
before the data of the same tick, so each command is paired with the leg-data event nearest in time (a few
commands are held until the next data event arrives; memory does not grow with the log). ``tau_cart`` is
computed on the Run's clock from the joint positions there, with the robot model's foot Jacobians
(Pinocchio, base at identity so that world-aligned axes are body axes).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from rina_logs.importers.topicmap import TopicMap
from rina_logs.run import LEGS

FloatArray = npt.NDArray[np.float64]
CART_GROUP = "f_cart"
_PARTS = ("f_ff", "p_des", "v_des", "kp_cartesian", "kd_cartesian")
Routed = tuple[str, int, Any]  # (channel, t_ns, message) as MapExtractor.add takes it


def foot_force(cmd: dict[str, Any], data: dict[str, Any] | None) -> list[float]:
    """Return f_ff + Kp_cart (p_des − p) + Kd_cart (v_des − v) (12 values, leg-major); a zero gain adds nothing."""
    f = [float(x) for x in cmd["f_ff"]]
    nan = [math.nan] * len(f)
    for gain, des, meas in (("kp_cartesian", "p_des", "p"), ("kd_cartesian", "v_des", "v")):
        k = cmd[gain]
        if not any(k):
            continue  # the common case (a pure joint-space or torque command): no term, even before any leg data
        m = data[meas] if data is not None and meas in data else nan
        # a zero gain means no term even where the measurement is missing (NaN)
        f = [fi + (ki * (di - mi) if ki else 0.0) for fi, ki, di, mi in zip(f, k, cmd[des], m, strict=True)]
    return f


class CommandPairing:
    """Adds ``f_cart`` to Cheetah leg commands from the leg data of the same tick, then passes messages on."""

    def __init__(self, command_topics: set[str], data_topic: str | None) -> None:
        self.commands = command_topics
        self.data_topic = data_topic
        self.pending: list[tuple[str, int, dict[str, Any]]] = []
        self.prev: tuple[int, dict[str, Any]] | None = None

    @classmethod
    def for_map(cls, tmap: TopicMap) -> CommandPairing:
        """Return the pairing for a topic map: commands are the topics mapping f_cart, data the clock topic."""
        commands = {s.topic for s in tmap.topics if CART_GROUP in s.fields}
        clock = next((s.topic for s in tmap.topics if s.label == tmap.clock), None)
        return cls(commands, clock if commands else None)

    def route(self, channel: str, t_ns: int, msg: Any) -> Iterator[Routed]:
        """Yield the messages ready for the extractor after this one arrived (commands wait for their data)."""
        if channel in self.commands and isinstance(msg, dict) and all(k in msg for k in _PARTS):
            if self.data_topic is None:
                yield channel, t_ns, {**msg, CART_GROUP: foot_force(msg, None)}
            else:
                self.pending.append((channel, t_ns, msg))
            return
        if channel == self.data_topic and isinstance(msg, dict):
            for ch, tc, cmd in self.pending:
                near = msg
                if self.prev is not None and abs(tc - self.prev[0]) < abs(t_ns - tc):
                    near = self.prev[1]
                yield ch, tc, {**cmd, CART_GROUP: foot_force(cmd, near)}
            self.pending.clear()
            self.prev = (t_ns, msg)
        yield channel, t_ns, msg

    def flush(self) -> Iterator[Routed]:
        """Yield the commands still waiting at the end of the log (paired with the last leg data)."""
        last = self.prev[1] if self.prev is not None else None
        for ch, tc, cmd in self.pending:
            yield ch, tc, {**cmd, CART_GROUP: foot_force(cmd, last)}
        self.pending.clear()


@functools.lru_cache(maxsize=4)
def _robot(model_path: str) -> Any:
    from rina_logs.robots.model import load_robot

    return load_robot(model_path or None)


def cartesian_torque(model_path: str, q: FloatArray, f_cart: FloatArray) -> FloatArray:
    """Return Jᵀ f_cart per sample (n, 12 joints, our order); 0 where the force is 0, NaN where q or f is NaN."""
    out = np.zeros_like(q, dtype=np.float64)
    bad = ~(np.isfinite(q).all(axis=1) & np.isfinite(f_cart).all(axis=1))
    out[bad] = np.nan
    rows = np.flatnonzero(~bad & np.any(f_cart != 0.0, axis=1))
    if not len(rows):
        return out
    # pinocchio only here: importing it at module top made every `inspect` of a raw log load it (issue 15)
    import pinocchio as pin

    robot = _robot(str(Path(model_path)) if model_path else "")
    model, data = robot.model, robot.new_data()
    frames = [robot.foot_frames[leg] for leg in LEGS]
    zeros = np.zeros(3)
    for k in rows:  # one Jacobian per sample that has a force; most Cheetah gaits set it only in stance
        pin.computeJointJacobians(model, data, robot.configuration(zeros, (1.0, 0.0, 0.0, 0.0), q[k]))
        pin.updateFramePlacements(model, data)
        tau = np.zeros(model.nv)
        for i, fid in enumerate(frames):
            jac = pin.getFrameJacobian(model, data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
            tau += jac[:3].T @ f_cart[k, 3 * i : 3 * i + 3]
        out[k] = tau[robot.v_index]
    return out
