"""The payload-aware reference controller (Oracle): its model carries the payload, and it holds the body up with it."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from rina_logs.cli import main
from rina_logs.errors import ConfigError
from rina_logs.replay.compare import MethodSpec
from rina_logs.replay.twin.oracle import oracle_controller, payload_aware_robot
from rina_logs.replay.twin.scenarios import PAYLOADS, Scenario
from rina_logs.replay.twin.sim import simulate
from rina_logs.robots.model import load_robot


def _mass_and_com(robot: object) -> tuple[float, np.ndarray]:
    model = robot.model  # type: ignore[attr-defined]
    data = model.createData()
    q = robot.configuration([0.0, 0.0, 0.3], [1.0, 0.0, 0.0, 0.0], np.tile([0.0, 0.8, -1.6], 4))  # type: ignore[attr-defined]
    com = pin.centerOfMass(model, data, q)
    return float(sum(i.mass for i in model.inertias)), np.array(com) - np.array([0.0, 0.0, 0.3])


def test_aware_model_adds_the_payload_mass_and_moves_the_com() -> None:
    nominal = load_robot()
    m0, c0 = _mass_and_com(nominal)
    spec = PAYLOADS["7.5lb-FL"]
    mass, com, _ = spec.combined()
    m1, c1 = _mass_and_com(payload_aware_robot(spec))
    assert m1 - m0 == pytest.approx(mass, abs=1e-9)
    assert mass == pytest.approx(1.50 + 7.5 * 0.45359237, abs=1e-9)
    # the whole-body COM moves to the mass-weighted mean of the nominal COM and the payload's
    assert c1 == pytest.approx((m0 * c0 + mass * com) / m1, abs=1e-9)
    assert c1[0] > c0[0] + 0.01 and c1[1] > c0[1]  # 3.5 in forward, 1 in left
    assert payload_aware_robot(spec) is payload_aware_robot(spec)  # cached per payload


def test_oracle_holds_the_body_height_a_nominal_controller_loses() -> None:
    scenario = Scenario("stand-10lb", payload="10lb", profile="stand")
    unloaded = simulate(Scenario("stand-mount", payload="mount", profile="stand"), duration=2.0)
    nominal = simulate(scenario, duration=2.0)
    aware = simulate(scenario, duration=2.0, controller=oracle_controller(scenario))
    keep = nominal.t > 1.5
    # the height the controller holds without a payload: its MPC's force regularisation (go1 preset) stands the
    # body a little off ControllerConfig.body_height, with or without a payload it knows of
    target = float(np.mean(unloaded.gt_pos[keep, 2]))
    sag_nominal = target - float(np.mean(nominal.gt_pos[keep, 2]))
    sag_aware = target - float(np.mean(aware.gt_pos[keep, 2]))
    # 4.5 kg the controller does not know pull the body centimetres down; knowing them removes most of it
    assert sag_nominal > 0.01
    assert abs(sag_aware) < 0.3 * sag_nominal


def test_oracle_method_spec() -> None:
    spec = MethodSpec("oracle")
    assert spec.label == "Oracle" and spec.build(None) is None  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="takes no argument"):
        MethodSpec("oracle:x").build(None)  # type: ignore[arg-type]


def test_oracle_is_refused_with_open_loop(tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    run = tmp_path / "r.parquet"
    run.write_bytes(b"")
    assert main(["compare", "--open-loop", str(run), "--oracle", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "--oracle needs the twin's closed loop" in err and "Traceback" not in err
