"""Compensators for the twin's closed loop: RINA (Algorithm 2 per control step), RINA-Kalman, MLP, recording.

Each implements ``rina_logs.replay.twin.compensator.Compensator``: every control step the loop calls
``update(obs, a_ex, y_prev)`` and sends a_ex − ŷ to the motors. The features are built from the
controller's observation exactly as ``rina_logs.models.build_features`` builds them from a Run
(``paper``: base velocity and gravity in the base frame, angular velocity, q, q̇, a_ex(t−1);
``qdq_tau``: q, q̇, a_ex(t)), Ψ runs on the model's numpy fast path, and M is re-solved every K
steps (K = 5 at 500 Hz: 100 Hz, as in the paper) by the one ``OnlineAdapter``.

The loop's ``y_prev`` is a_act(t−1) − a_ex(t−1), measured against the NOMINAL command, and RINA
adapts to it as Algorithm 2 line 4 writes with ``residual="nominal"`` (the compensator ``rina-eq5``). Once ŷ is
applied that is p − ŷ (p: the payload torque), so with the β blend M settles near ŷ ≈ p/2: the literal algorithm
compensates about half of the residual. The default, ``residual="command"``, learns
a_act − (a_ex − ŷ) = y_prev + ŷ(t−1) ≈ p, the residual left after the command actually sent. It needs an
a_act whose load split between stance feet is observable: with the minimum-norm split the part of ŷ that
only shifts internal foot forces was fed back as residual and the robot fell within 1–2 s; with the feet's
force sensors in a_act (the twin's probe passes them) it stays up. Measured on 7.5 lb F, indoor, 12 s, LS
law: rms(p − ŷ) 1.98 (none) / 1.23 (nominal) / 0.90 N·m (command), linear tracking 0.038 / 0.036 / 0.036
m/s, yaw 0.023 / 0.007 / 0.011 rad/s; the Kalman law's defaults were tuned for "nominal" and do worse on
"command".
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from rina_logs.errors import ConfigError
from rina_logs.models.adaptation import AdaptationConfig, FloatArray, OnlineAdapter
from rina_logs.replay.open_loop import ResidualModel
from rina_logs.replay.twin.compensator import WrenchFeed
from rina_logs.replay.twin.presets import DEFAULT_PRESET
from rina_logs.run import JSONValue, Run, RunMeta, StageInfo, columns, make_run
from rina_logs.spatial import quat_to_matrix

if TYPE_CHECKING:
    from rina_logs.replay.twin.compensator import Compensator
    from rina_logs.replay.twin.controller import ControllerObs

CLOSED_LOOP_FEATURES: tuple[str, ...] = ("paper", "qdq_tau")
# "command": learn a_act − (a_ex − ŷ), the residual left after the command actually sent;
# "nominal": learn a_act − a_ex as Algorithm 2 line 4 writes it.
RESIDUAL_REFERENCES: tuple[str, ...] = ("command", "nominal")


def features_from_obs(spec: str, obs: ControllerObs, a_ex: FloatArray, a_ex_prev: FloatArray) -> FloatArray:
    """Return one feature vector of ``spec`` from a controller observation (same layout as build_features)."""
    if spec == "paper":
        rot = quat_to_matrix(obs.base_quat_wxyz)
        parts = [rot.T @ obs.base_linvel_world, -rot[2, :], obs.base_angvel_body, obs.q, obs.dq, a_ex_prev]
    elif spec == "qdq_tau":
        parts = [obs.q, obs.dq, a_ex]
    else:
        raise ConfigError(f"closed loop cannot build features {spec!r}; known: {', '.join(CLOSED_LOOP_FEATURES)}")
    return np.concatenate([np.asarray(p, dtype=np.float64) for p in parts])


class _ModelCompensator(WrenchFeed):
    """Shared state of the learned compensators: previous a_ex and previous ŷ; ŷ fed as a trunk wrench by default."""

    name: str

    def __init__(self, model: ResidualModel, name: str) -> None:
        if model.features not in CLOSED_LOOP_FEATURES:
            raise ConfigError(f"model {name!r} uses features {model.features!r}; the closed loop supports "
                              f"{', '.join(CLOSED_LOOP_FEATURES)}")  # fmt: skip
        self.model = model
        self.name = name
        self._a_ex_prev: FloatArray | None = None
        self._yhat_prev = np.zeros(12)

    def reset(self) -> None:
        """Forget the previous step."""
        self._a_ex_prev = None
        self._yhat_prev = np.zeros(12)

    def _features(self, obs: ControllerObs, a_ex: FloatArray) -> FloatArray:
        prev = a_ex if self._a_ex_prev is None else self._a_ex_prev  # a_ex(−1) := a_ex(0), as build_features
        self._a_ex_prev = np.array(a_ex, dtype=np.float64)
        return features_from_obs(self.model.features, obs, a_ex, prev)


class MlpCompensator(_ModelCompensator):
    """Eq. (1) baseline: ŷ_t = MLP(x_t), no adaptation."""

    def update(self, obs: ControllerObs, a_ex: FloatArray, y_prev: FloatArray | None) -> FloatArray:
        """Return ŷ_t = MLP(x_t)."""
        return np.asarray(self.model.predict_one(self._features(obs, a_ex)), dtype=np.float64)


class RinaCompensator(_ModelCompensator):
    """RINA in the loop: z_t = Ψ(x_t) per step, M from Algorithm 2 (or the Kalman law), ŷ_t = z_t M."""

    def __init__(self, model: ResidualModel, name: str, config: AdaptationConfig | None = None,
                 *, init_from_training: bool = False, residual: str = "command") -> None:  # fmt: skip
        super().__init__(model, name)
        if residual not in RESIDUAL_REFERENCES:
            raise ConfigError(f"residual reference {residual!r} unknown; known: {', '.join(RESIDUAL_REFERENCES)}")
        self.residual = residual
        self.config = config or AdaptationConfig()
        m0 = model.mixing.get("M_all") if init_from_training else None
        n_basis = len(model.basis_one(np.zeros(len(model.feature_names))))
        self.adapter = OnlineAdapter(self.config, n_basis, 12, m0)

    def reset(self) -> None:
        """Forget the previous step and all adaptation (M = ∅)."""
        super().reset()
        self.adapter.reset()

    def update(self, obs: ControllerObs, a_ex: FloatArray, y_prev: FloatArray | None) -> FloatArray:
        """Return ŷ_t after learning from the residual left at t−1."""
        z = self.model.basis_one(self._features(obs, a_ex))
        y_left = None if y_prev is None else np.asarray(y_prev, dtype=np.float64)
        if y_left is not None and self.residual == "command":
            y_left = y_left + self._yhat_prev
        yhat = self.adapter.step(z, y_left)
        self._yhat_prev = yhat
        return yhat

    def applied(self, yhat: FloatArray) -> None:
        """Note the ŷ the loop sent as torque (feed "mpc": the swing legs' share), which the next residual is left by.

        The stance legs' share went into the controller's force plan, so the command a_ex it returned holds it
        already: y = a_act − a_ex is then the residual left after it, with nothing to add back.
        """
        self._yhat_prev = np.asarray(yhat, dtype=np.float64)


@dataclass
class RecordingCompensator:
    """Wraps a compensator (or none) and records what the loop saw: obs, a_ex, ŷ and y = a_act − a_ex."""

    inner: Compensator | None = None
    name: str = "record"
    rows: list[tuple[float, FloatArray]] = field(default_factory=list)
    twin: str = DEFAULT_PRESET  # the twin preset of the loop it records (its twin_version goes into the Run)

    def reset(self) -> None:
        """Clear the record and reset the wrapped compensator."""
        self.rows = []
        if self.inner is not None:
            self.inner.reset()

    def update(self, obs: ControllerObs, a_ex: FloatArray, y_prev: FloatArray | None) -> FloatArray:
        """Record this step and return the wrapped compensator's ŷ (zeros without one)."""
        yhat = np.zeros(12) if self.inner is None else self.inner.update(obs, a_ex, y_prev)
        y_left = np.full(12, np.nan) if y_prev is None else np.asarray(y_prev, dtype=np.float64)
        rec = np.concatenate([obs.base_pos, obs.base_quat_wxyz, obs.base_linvel_world, obs.base_angvel_body,
                              obs.q, obs.dq, a_ex, yhat, y_left])  # fmt: skip
        self.rows.append((obs.t, rec))
        return np.asarray(yhat, dtype=np.float64)

    @property
    def feed(self) -> str:
        """Return how the wrapped compensator's ŷ reaches the robot ("torque", or "mpc": as a wrench)."""
        return str(getattr(self.inner, "feed", "torque"))

    @property
    def feed_smoothing_s(self) -> float:
        """Return the wrapped compensator's low-pass time constant of its wrench (feed "mpc"), 0 for none."""
        return float(getattr(self.inner, "feed_smoothing_s", 0.0) or 0.0)

    @property
    def feed_wrench_axes(self) -> tuple[float, ...] | None:
        """Return the wrapped compensator's wrench axes (feed "mpc"), None for all six."""
        return getattr(self.inner, "feed_wrench_axes", None)

    @property
    def feed_swing_torque(self) -> bool:
        """Return whether the wrapped compensator's swing legs get their ŷ as torque (feed "mpc")."""
        return bool(getattr(self.inner, "feed_swing_torque", True))

    def applied(self, yhat: FloatArray) -> None:
        """Pass on the ŷ the loop actually sent as torque to the wrapped compensator."""
        hook = getattr(self.inner, "applied", None)
        if hook is not None:
            hook(yhat)

    def to_run(self, meta: RunMeta | None = None) -> Run:
        """Return the record as a residual Run: res_t = y(t) (the row the loop reported at t+1), last row dropped."""
        if len(self.rows) < 3:
            raise ConfigError("the recording holds fewer than 3 control steps")
        t = np.array([r[0] for r in self.rows])
        a = np.stack([r[1] for r in self.rows])
        sl = np.cumsum([0, 3, 4, 3, 3, 12, 12, 12, 12, 12])
        pos, quat, vel, ang, q, dq, a_ex, yhat, y_left = (a[:, sl[i] : sl[i + 1]] for i in range(9))
        res = y_left[1:]  # y(t) arrives with step t+1
        n = len(res)
        values: dict[str, FloatArray] = {}
        for prefix, arr in (
            ("q", q),
            ("dq", dq),
            ("tau_cmd", a_ex),
            ("yhat", yhat),
            ("res", res),
            ("est_pos", pos),
            ("est_quat", quat),
            ("est_linvel", vel),
            ("est_angvel", ang),
        ):
            values.update({c: arr[:n, i] for i, c in enumerate(columns(prefix))})
        meta = meta or RunMeta()
        from rina_logs.replay.twin.twinlog import twin_version

        meta.stages.append(StageInfo("twin-record", {"note": "features and residual as the closed loop saw them",
                                                     "twin_version": twin_version(self.twin)}))  # fmt: skip
        meta.sample_rate_hz = 1.0 / float(np.median(np.diff(t)))
        return make_run(np.round(t[:n] * 1e9).astype(np.int64), values, meta)


def run_meta_from_twin(metadata: dict[str, JSONValue]) -> RunMeta:
    """Return RunMeta (robot, declared payload, terrain) for a recording of a twin run."""
    from rina_logs.robots.model import load_robot
    from rina_logs.run import PayloadInfo

    meta = RunMeta(robot=load_robot().info())
    pay: Any = metadata.get("payload")
    if isinstance(pay, dict):
        offset = pay.get("offset_m")
        meta.payload = PayloadInfo(
            str(pay.get("label")),
            float(pay.get("mass_kg", 0.0)),
            [float(v) for v in offset] if isinstance(offset, list) else None,
        )
    terrain = metadata.get("terrain")
    meta.terrain = str(terrain) if terrain is not None else None
    return meta
