"""In a real twin closed loop, the features a compensator builds online equal build_features() on the recording."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from rina_logs.models import build_features, load_model
from rina_logs.models.adaptation import AdaptationConfig
from rina_logs.replay.closed_loop import MlpCompensator, RecordingCompensator, RinaCompensator, run_meta_from_twin


class _Tap:
    """Wraps a loaded model and keeps every raw feature vector the compensator passes to it."""

    def __init__(self, model: Any, scale: float = 1.0) -> None:
        self._model, self.scale = model, scale  # scale tames the random tiny MLP so the robot stays up
        self.xs: list[np.ndarray] = []

    def __getattr__(self, name: str) -> Any:
        return getattr(self._model, name)

    def predict_one(self, x: np.ndarray) -> np.ndarray:
        self.xs.append(np.array(x))
        return self.scale * np.asarray(self._model.predict_one(x))

    def basis_one(self, x: np.ndarray) -> np.ndarray:
        self.xs.append(np.array(x))
        return np.asarray(self._model.basis_one(x))


@pytest.mark.parametrize("kind", ["mlp", "rina"])
def test_online_features_equal_build_features_of_the_logged_run(replay_files: dict[str, Path], kind: str) -> None:
    from rina_logs.replay.twin.scenarios import Scenario
    from rina_logs.replay.twin.sim import simulate

    model = load_model(replay_files[kind])
    tap = _Tap(model, 0.05 if kind == "mlp" else 1.0)
    inner = (MlpCompensator(tap, "mlp:tiny") if kind == "mlp"  # type: ignore[arg-type]
             else RinaCompensator(tap, "rina:tiny", AdaptationConfig(gamma=1.0)))  # type: ignore[arg-type]  # fmt: skip
    if kind == "rina":
        tap.xs.clear()  # the constructor probes Ψ once with zeros
    # ŷ as torque after the controller, so that a_ex is the uncompensated controller's output (fed as a wrench, the
    # stance legs' share is inside a_ex)
    inner.feed = "torque"
    rec = RecordingCompensator(inner=inner)
    log = simulate(Scenario("t", payload="5lb"), duration=0.4, compensator=rec, seed=0)
    assert not log.fell
    run = rec.to_run(run_meta_from_twin(log.metadata))
    online = np.stack(tap.xs)[: len(run)]
    offline = build_features(run, model.features)
    assert online.shape == offline.shape == (199, 45)
    np.testing.assert_allclose(online, offline, rtol=0, atol=1e-12)
    # a_ex(t−1) in the features is the NOMINAL command (as tau_cmd in the uncompensated training logs),
    # not the compensated one the motors got
    assert np.abs(log.yhat[10:]).max() > 1e-3
    np.testing.assert_allclose(online[1:, 33:], log.a_ex[: len(run) - 1], atol=1e-12)
    assert np.abs(online[1:, 33:] - log.tau_cmd[: len(run) - 1]).max() > 1e-3
    if kind == "mlp":  # the per-step fast path is the batch model, normalisation included
        np.testing.assert_allclose(log.yhat[: len(run)], 0.05 * model.predict(offline), rtol=0, atol=1e-9)
