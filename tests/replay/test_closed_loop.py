"""Closed-loop compensators: feature layout, the residual the adaptation sees, the registry, one short twin run."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from rina_logs.errors import ConfigError
from rina_logs.models import build_features, load_model
from rina_logs.models.adaptation import AdaptationConfig
from rina_logs.plugins import compensator_factories
from rina_logs.replay.closed_loop import RecordingCompensator, RinaCompensator, features_from_obs
from rina_logs.replay.twin.compensator import make_compensator


@dataclass
class Obs:
    """Stand-in for ControllerObs (same fields)."""

    t: float
    base_pos: np.ndarray
    base_quat_wxyz: np.ndarray
    base_linvel_world: np.ndarray
    base_angvel_body: np.ndarray
    q: np.ndarray
    dq: np.ndarray


def _obs_stream(n: int, seed: int = 0) -> list[Obs]:
    """Return a smooth 500 Hz stream of observations (a slow gait-like oscillation), as a control loop sees."""
    rng = np.random.default_rng(seed)
    phase = rng.uniform(0, 2 * np.pi, 40)
    out = []
    for k in range(n):
        s = np.sin(2 * np.pi * 0.5 * 0.002 * k + phase)
        quat = np.array([1.0, 0.05 * s[0], 0.03 * s[1], 0.2 * s[2]])
        out.append(Obs(0.002 * k, s[3:6], quat / np.linalg.norm(quat), 0.3 * s[6:9], 0.2 * s[9:12],
                       0.8 + 0.3 * s[12:24], 2.0 * s[24:36]))  # fmt: skip
    return out


def test_closed_loop_features_equal_build_features_on_the_recording(replay_files: dict[str, Path]) -> None:
    rng = np.random.default_rng(1)
    rec = RecordingCompensator()
    rec.reset()
    obs = _obs_stream(40)
    a_ex = rng.normal(size=(40, 12))
    for k, o in enumerate(obs):
        rec.update(o, a_ex[k], None if k == 0 else rng.normal(size=12))
    run = rec.to_run()
    X = build_features(run, "paper")
    for k in range(len(run)):
        prev = a_ex[max(k - 1, 0)]
        np.testing.assert_allclose(features_from_obs("paper", obs[k], a_ex[k], prev), X[k], atol=1e-12)
    Xq = build_features(run, "qdq_tau")
    np.testing.assert_allclose(features_from_obs("qdq_tau", obs[3], a_ex[3], a_ex[2]), Xq[3], atol=1e-12)


def test_rina_adapts_to_the_residual_left_after_its_own_compensation(replay_files: dict[str, Path]) -> None:
    model = load_model(replay_files["rina"])
    comp = RinaCompensator(model, "rina:tiny", AdaptationConfig(beta=0.5, ridge=0.01), residual="command")
    comp.reset()
    c = np.linspace(-3, 3, 12)  # the payload's true residual, constant
    yhat = np.zeros(12)
    a_ex = np.zeros(12)
    for k, o in enumerate(_obs_stream(400)):
        # what the loop reports: a_act − a_ex with a_act = (a_ex − ŷ) + c, i.e. y_prev = c − ŷ(t−1)
        y_prev = None if k == 0 else c - yhat
        yhat = comp.update(o, a_ex, y_prev)
    assert np.abs(yhat - c).max() < 0.1 * np.abs(c).max()
    assert comp.adapter.updates == 399 // 5
    with pytest.raises(ConfigError, match="residual reference 'x' unknown; known: command, nominal"):
        RinaCompensator(model, "rina:tiny", residual="x")


@pytest.mark.parametrize("told", [True, False])
def test_wrench_feed_learns_from_the_torque_it_sent_only(replay_files: dict[str, Path], told: bool) -> None:
    """Fed as a wrench, the stance legs' ŷ is inside the controller's a_ex: only the swing legs' ŷ is added back.

    The loop then reports y = a_act − a_ex = c − ŷ_swing (a_act = the command sent + c, the command = a_ex − ŷ_swing)
    and calls ``applied(ŷ_swing)``; RINA learns y + ŷ_swing = c. Adding back all of ŷ, as a torque feed would,
    learns c + ŷ_stance on the stance legs, a target that runs away from its own output (the earlier rina-mpc, which
    fell within 2.3 s).
    """
    model = load_model(replay_files["rina"])
    comp = RinaCompensator(model, "rina:tiny", AdaptationConfig(beta=0.5, ridge=0.01, gamma=1e6), residual="command")
    assert comp.feed == "mpc" and RecordingCompensator(comp).feed == "mpc"
    comp.reset()
    c = np.linspace(-3, 3, 12)
    swing = np.repeat([False, True, True, False], 3)  # FL and RR swing: one diagonal of the trot
    yhat, a_ex = np.zeros(12), np.zeros(12)
    for k, o in enumerate(_obs_stream(400)):
        y_prev = None if k == 0 else c - np.where(swing, yhat, 0.0)
        yhat = comp.update(o, a_ex, y_prev)
        if told:
            comp.applied(np.where(swing, yhat, 0.0))
    if told:
        assert np.abs(yhat - c).max() < 0.1 * np.abs(c).max()
    else:
        assert np.abs(yhat[~swing]).max() > 3 * np.abs(c).max()  # the stance legs' estimate ran away


def test_registry_builds_replay_compensators(replay_files: dict[str, Path]) -> None:
    comp = make_compensator(f"rina:{replay_files['rina']}", compensator_factories())
    assert isinstance(comp, RinaCompensator) and comp.name == "rina:rina_tiny" and comp.config.law == "ls"
    kf = make_compensator(f"rina-kalman:{replay_files['rina']}", compensator_factories())
    assert isinstance(kf, RinaCompensator) and kf.config.law == "kalman"
    assert comp.feed_swing_torque and not kf.feed_swing_torque  # the Kalman law's ŷ on swing legs rocked the trunk
    with pytest.raises(ConfigError, match="needs a rina model"):
        make_compensator(f"rina:{replay_files['mlp']}", compensator_factories())
    with pytest.raises(ConfigError, match="needs a model"):
        make_compensator("mlp", compensator_factories())


def test_short_twin_run_with_rina_in_the_loop(replay_files: dict[str, Path]) -> None:
    from rina_logs.replay.twin.scenarios import Scenario
    from rina_logs.replay.twin.sim import simulate

    model = load_model(replay_files["rina"])
    rec = RecordingCompensator(inner=RinaCompensator(model, "rina:tiny", AdaptationConfig(gamma=1.0)))
    log = simulate(Scenario("t", payload="5lb-F"), duration=0.6, compensator=rec, seed=0)
    assert not log.fell and len(rec.rows) == len(log.t) == 300
    assert not log.yhat[:5].any() and np.abs(log.yhat[10:]).max() > 0  # M = ∅ until the first update at t = K
    run = rec.to_run()
    assert np.isfinite(run.array("res")).all()
    np.testing.assert_allclose(run.array("yhat"), log.yhat[: len(run)])
