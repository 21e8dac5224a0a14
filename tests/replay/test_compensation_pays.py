"""Compensation in the go1 twin's loop: the default residual reference cancels a known torque offset in full.

Algorithm 2 as the paper writes it learns y = a_act − a_ex. In the loop the motors already got a_ex − ŷ, so
y = p − ŷ and the fixed point of ŷ = fit(y) is p / 2: half the offset stays. ``residual="command"`` (the default)
learns y + ŷ = p instead. A torque bias on two joints (a known, constant p) shows both in a real closed loop.

What the loop can see of p is less than p on a stance leg: a calf torque that pushes a planted foot into the
ground changes the contact force more than the motion, and the residual probe reads part of it as load (FR calf:
ŷ settles near 0.7 p in the legacy twin too; a thigh bias is seen in full). So the property judged is the one that
decides whether compensation pays: with "command" the residual left in the loop goes to zero; with "nominal" as
much is left as is compensated.

The legacy preset runs it: in the go1 preset the controller runs on the estimated base velocity, and a constant
basis integrates what is left of its error in the residual on all 12 joints. (Before the go1 probe read the IMU's
acceleration it differenced that estimate, several N·m of residual noise per joint: with no Frobenius bound the
robot fell within 0.3 s; test_residual_probe.py.)
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from safetensors.numpy import load as st_load
from safetensors.numpy import save as st_save

from rina_logs.models import load_model
from rina_logs.models.adaptation import AdaptationConfig
from rina_logs.replay.closed_loop import RecordingCompensator, RinaCompensator
from rina_logs.replay.twin.effects import parse_effect
from rina_logs.replay.twin.scenarios import Scenario
from rina_logs.replay.twin.sim import simulate
from rina_logs.run import JOINT_NAMES

BIAS = {"FR_calf": 2.0, "RL_thigh": -1.5}  # N·m the motors add on top of every command


def _constant_basis_model(src: Path, dst: Path) -> Path:
    """Return a copy of the fixture's RINA model whose Ψ is zero: only the constant basis is left (z = (0…0, 1)).

    With it ŷ is M's last row, so the adaptation law alone decides where ŷ settles: the test judges the residual
    reference, not how well a random Ψ happens to span a constant.
    """
    dst.mkdir()
    for name in ("config.json", "mixing.safetensors"):
        (dst / name).write_bytes((src / name).read_bytes())
    tensors = st_load((src / "model.safetensors").read_bytes())
    last = max(int(k.split(".")[2]) for k in tensors)
    for key in (f"psi.net.{last}.weight", f"psi.net.{last}.bias"):
        tensors[key] = np.zeros_like(tensors[key])
    (dst / "model.safetensors").write_bytes(st_save(tensors))
    return dst


def _biased_run(model_dir: Path, residual: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return the mean ŷ and the mean residual y left in the loop on the biased joints over the last 1.5 s, and p."""
    effects = tuple(parse_effect(f"torque_bias:joints={j},bias={b}") for j, b in BIAS.items())
    # the legacy preset: the probe sees the true state, so y holds p and the loop's dynamics, not estimate noise
    # (in the go1 preset the estimate error in a_act makes y noisy on every joint, see the module docstring)
    scenario = Scenario("bias", payload="mount", profile="stand", effects=effects, twin="legacy")
    config = AdaptationConfig(ridge=0.01)  # ρ is in units of ‖z‖² = 1 here (a trained Ψ's is ~400²)
    rec = RecordingCompensator(RinaCompensator(load_model(model_dir), "rina", config, residual=residual))
    log = simulate(scenario, duration=3.0, compensator=rec, seed=0)
    assert not log.fell
    cols = [JOINT_NAMES.index(j) for j in BIAS]
    t = np.array([r[0] for r in rec.rows[1:]])
    y_left = np.array([r[1][-12:] for r in rec.rows[1:]])  # y(t−1) = a_act − a_ex as the loop measured it
    last = t >= 1.5
    return log.yhat[log.t >= 1.5][:, cols].mean(axis=0), y_left[last][:, cols].mean(axis=0), np.array([*BIAS.values()])


@pytest.fixture(scope="module")
def runs(replay_files: dict[str, Path], tmp_path_factory: pytest.TempPathFactory) -> dict[str, tuple[np.ndarray, ...]]:
    """Return the biased run's (ŷ, y left, p) per residual reference, with a constant-basis model."""
    model = _constant_basis_model(replay_files["rina"], tmp_path_factory.mktemp("const") / "m")
    return {ref: _biased_run(model, ref) for ref in ("command", "nominal")}


def test_command_residual_leaves_no_residual_and_cancels_a_thigh_offset_in_full(
    runs: dict[str, tuple[np.ndarray, ...]],
) -> None:
    yhat, y_left, p = runs["command"]
    assert np.abs(y_left).max() < 0.15 * np.abs(p).min()  # nothing the loop can see is left
    assert yhat[1] == pytest.approx(p[1], rel=0.15)  # thigh: ŷ → p, not p / 2
    assert 0.6 * p[0] < yhat[0] <= 1.1 * p[0]  # calf: what a stance foot lets the probe see of it


def test_paper_literal_residual_compensates_only_half(runs: dict[str, tuple[np.ndarray, ...]]) -> None:
    yhat, y_left, _ = runs["nominal"]
    yhat_cmd = runs["command"][0]
    assert yhat == pytest.approx(yhat_cmd / 2, rel=0.25)  # half of what the command reference reaches
    assert y_left == pytest.approx(yhat, rel=0.25)  # the fixed point of ŷ = fit(y): y = p − ŷ = ŷ
