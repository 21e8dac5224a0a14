"""Rough-ground start (the robot starts clear of the stones) and the fall detector (height, tilt, body contact)."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from rina_logs.replay.twin.controller import ControllerObs, ControlOutput
from rina_logs.replay.twin.plant import STAND_HEIGHT, build_plant
from rina_logs.replay.twin.scenarios import get_scenario
from rina_logs.replay.twin.sim import FALL_HEIGHT, FALL_TILT, FallDetector, simulate
from rina_logs.spatial import quat_to_rpy


def _floor_contacts(m: mujoco.MjModel, d: mujoco.MjData, floor: int) -> list[float]:
    return [float(c.dist) for c in d.contact[: d.ncon] if floor in (int(c.geom[0]), int(c.geom[1]))]


@pytest.mark.parametrize("terrain", ["gravel", "grass"])
def test_reset_on_rough_ground_starts_clear_of_the_ground(terrain: str) -> None:
    plant = build_plant(get_scenario(f"outdoor-{terrain}"), seed=1)
    m, d, floor = plant.model, plant.data, plant.index.floor_geom
    assert _floor_contacts(m, d, floor) == []  # no foot or calf inside a stone
    feet = d.geom_xpos[plant.index.foot_geom]
    radius = m.geom_size[plant.index.foot_geom, 0]
    gaps = [z - r - plant.ground_height(x, y) for (x, y, z), r in zip(feet, radius, strict=True)]
    assert min(gaps) == pytest.approx(0.001, abs=0.002)  # lifted just enough: the lowest foot ~1 mm above ground
    assert d.qpos[2] > STAND_HEIGHT
    flat = build_plant(get_scenario("mount"))
    assert flat.data.qpos[2] == STAND_HEIGHT  # a flat floor keeps the keyframe
    assert flat.ground_height(0.3, -0.2) == 0.0


def test_ground_height_follows_the_heightfield() -> None:
    plant = build_plant(get_scenario("outdoor-gravel"), seed=2)
    m = plant.model
    hid = int(m.geom_dataid[plant.index.floor_geom])
    nrow, ncol = int(m.hfield_nrow[hid]), int(m.hfield_ncol[hid])
    sx, sy, top = (float(v) for v in m.hfield_size[hid][:3])
    heights = m.hfield_data[m.hfield_adr[hid] : m.hfield_adr[hid] + nrow * ncol].reshape(nrow, ncol) * top
    row, col = 310, 290  # a vertex: row runs along y, column along x
    x, y = -sx + 2 * sx * col / (ncol - 1), -sy + 2 * sy * row / (nrow - 1)
    expected = heights[row, col] + plant.data.geom_xpos[plant.index.floor_geom, 2]
    assert plant.ground_height(x, y) == pytest.approx(expected, abs=1e-6)


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("terrain", ["gravel", "grass"])
def test_outdoor_walk_starts_without_falling(terrain: str, seed: int) -> None:
    log = simulate(get_scenario(f"outdoor-{terrain}"), duration=3.0, seed=seed)
    assert not log.fell, log.summary()
    assert log.gt_pos[:, 2].min() > 0.25


class _FrontLegsLimp:
    """Rear legs held stiff, front legs unpowered: the robot tips forward onto its nose."""

    dt = 0.002

    def reset(self, obs: ControllerObs) -> None:
        self.q0 = np.asarray(obs.q, dtype=float).copy()

    def step(self, obs: ControllerObs, b_ex: np.ndarray) -> ControlOutput:
        gain = np.r_[np.zeros(6), np.ones(6)]
        tau = gain * (60.0 * (self.q0 - obs.q) - 2.0 * obs.dq)
        return ControlOutput(tau=tau, contact_plan=np.ones(4, dtype=bool), foot_forces=np.zeros((4, 3)))


def test_nose_down_fall_is_detected_by_the_trunk_on_the_ground() -> None:
    # legacy: a preset without the controller's safety stop, which would end the run at 0.5 rad of pitch first
    scenario = get_scenario("mount").with_overrides(profile="stand", twin="legacy")
    log = simulate(scenario, duration=3.0, controller=_FrontLegsLimp())
    assert log.fell and log.fell_at is not None and log.fell_at < 1.0
    assert log.fall_reason == "trunk touches the ground"
    assert log.metadata["scenario"]["fall_reason"] == log.fall_reason  # type: ignore[index]
    assert "trunk touches the ground" in log.summary()
    roll, pitch, _ = quat_to_rpy(log.gt_quat[-1])
    # height and tilt alone would have missed it: the trunk centre stays above 0.15 m, pitch under 1 rad
    assert log.gt_pos[-1, 2] > FALL_HEIGHT and 0.4 < pitch < FALL_TILT and abs(roll) < 0.1


def test_fall_detector_height_tilt_and_hold() -> None:
    det = FallDetector(dt=0.002)
    assert det.check(0.28, 0.0, 0.0, None) is None
    assert det.check(0.12, 0.0, 0.0, None) == "trunk 0.120 m above the ground (< 0.15 m)"
    assert det.check(math.nan, 0.0, 0.0, None) is not None
    assert det.check(0.28, 0.0, 0.0, "FR_thigh") == "FR_thigh touches the ground"
    assert det.check(0.28, -1.2, 0.1, None) == "roll -1.20 rad"  # past 1 rad: at once
    det = FallDetector(dt=0.002)
    answers = [det.check(0.25, 0.05, 0.86, None) for _ in range(50)]  # nose down at 0.86 rad for 0.1 s
    assert answers[:49] == [None] * 49 and answers[49] == "pitch +0.86 rad"
    det = FallDetector(dt=0.002)
    brief = [det.check(0.25, 0.0, 0.9 if k % 40 < 20 else 0.0, None) for k in range(200)]  # 40 ms spikes
    assert brief == [None] * 200


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(5))
@pytest.mark.parametrize("terrain", ["gravel", "grass"])
def test_outdoor_straight_line_on_rough_ground_without_falling(terrain: str, seed: int) -> None:
    log = simulate(get_scenario(f"outdoor-{terrain}"), seed=seed)  # the whole 17.5 s outdoor profile
    assert not log.fell, log.summary()
    assert log.tracking_rmse().linear < 0.10


def test_safety_stop_acts_on_the_estimated_attitude() -> None:
    det = FallDetector(dt=0.002, safety_tilt=0.5)
    assert det.check(0.28, 0.45, 0.1, None) is None
    # the truth is upright but the controller sees 0.52 rad of roll: it stops, as the real controller would
    assert det.check(0.28, 0.0, 0.0, None, estimated=(0.52, 0.1)) == (
        "safety stop: estimated roll +0.52 rad (the controller stops at 0.5 rad)"
    )
    assert (
        det.check(0.28, 0.1, -0.5, None) == "safety stop: estimated pitch -0.50 rad (the controller stops at 0.5 rad)"
    )
    assert FallDetector(dt=0.002).check(0.28, 0.6, 0.0, None) is None  # no safety stop: 0.6 rad is not a fall


def test_a_preset_with_a_safety_stop_ends_the_run_there(monkeypatch: pytest.MonkeyPatch) -> None:
    import dataclasses

    from rina_logs.errors import ConfigError
    from rina_logs.replay.twin.presets import TWIN_PRESETS, TwinPreset, get_preset
    from rina_logs.replay.twin.scenarios import Scenario

    assert get_preset("go1").safety_tilt == 0.5 and get_preset("legacy").safety_tilt is None
    with pytest.raises(ConfigError, match="safety_tilt must be a number in"):
        TwinPreset("bad", "", safety_tilt=1.5)
    # a stop at 0.03 rad: the trot's own rocking reaches it within the first seconds
    monkeypatch.setitem(TWIN_PRESETS, "go1-touchy", dataclasses.replace(get_preset("go1"), safety_tilt=0.03))
    log = simulate(Scenario("touchy", payload="0lb", twin="go1-touchy"), duration=3.0)
    assert log.fell and log.fall_reason is not None and log.fall_reason.startswith("safety stop: estimated ")
    assert log.fell_at is not None and log.fell_at < 3.0 and len(log.t) < 1500
