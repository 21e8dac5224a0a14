"""The augmented model, the params JSON, the physics compensator and the ``rina-logs diagnose`` command."""

from __future__ import annotations

import json
import re
from collections.abc import Callable
from pathlib import Path

import mujoco
import numpy as np
import pytest

from rina_logs.cli import main
from rina_logs.diagnose.augment import ModelEffect, load_params, write_augmented
from rina_logs.diagnose.compensator import PhysicsCompensator
from rina_logs.diagnose.effects import EFFECTS, Candidate
from rina_logs.diagnose.pipeline import RunDiagnosis
from rina_logs.errors import ConfigError
from rina_logs.robots.model import RobotModel, default_model_path, load_robot
from rina_logs.run import JOINT_NAMES, PayloadInfo, Run, write_run


def _effects() -> list[ModelEffect]:
    fr = tuple(i for i, j in enumerate(JOINT_NAMES) if j.startswith("FR"))
    return [
        ModelEffect(
            Candidate("payload", "trunk", ()), {"mass": 2.0, "com_x": 0.06, "com_y": 0.0, "com_z": 0.09}, {}, []
        ),
        ModelEffect(
            Candidate("joint_friction", "FR leg", fr, 0.02),
            {"viscous": 0.05, "coulomb": 0.3, "coulomb_velocity": 0.02},
            {},
            [],
        ),
        ModelEffect(Candidate("motor_scale", "RL_thigh", (10,)), {"scale": 0.8}, {}, []),
        ModelEffect(Candidate("torque_bias", "FL_calf", (5,)), {"bias": 0.4}, {}, []),
    ]


def test_augmented_mjcf_compiles_in_mujoco_and_pinocchio(tmp_path: Path, robot: RobotModel) -> None:
    xml, params, notes = write_augmented(
        tmp_path, _effects(), base_model=default_model_path(), command_shift_s=0.001, payload=PayloadInfo()
    )
    m = mujoco.MjModel.from_xml_path(str(xml))
    base = mujoco.MjModel.from_xml_path(str(default_model_path()))
    assert m.body_subtreemass[1] == pytest.approx(base.body_subtreemass[1] + 2.0)
    dof = m.jnt_dofadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "FR_thigh_joint")]
    assert m.dof_damping[dof] == pytest.approx(0.05) and m.dof_frictionloss[dof] == pytest.approx(0.3)
    act = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, "RL_thigh")
    assert m.actuator_gear[act, 0] == pytest.approx(0.8)
    aug = load_robot(xml)
    assert aug.total_mass == pytest.approx(robot.total_mass + 2.0)
    assert list(aug.v_index) == list(robot.v_index)
    assert any("bias" in n and "params JSON" in n for n in notes)
    doc, back = load_params(params)
    assert doc["command_shift_s"] == 0.001
    assert [(e.candidate, e.params) for e in back] == [(e.candidate, e.params) for e in _effects()]


def test_params_json_errors_name_the_field(tmp_path: Path) -> None:
    bad = tmp_path / "p.json"
    bad.write_text(json.dumps({"schema": "other"}))
    with pytest.raises(ConfigError, match=r"field 'schema' is 'other'"):
        load_params(bad)
    bad.write_text(json.dumps({"schema": "rina_logs.diagnose.params/1", "effects": [{"effect": "warp_drive"}]}))
    with pytest.raises(ConfigError, match=r"effects\[0\]: unknown effect 'warp_drive'"):
        load_params(bad)


def test_physics_compensator_inverts_the_motor_side_effects(tmp_path: Path) -> None:
    from rina_logs.plugins import compensator_factories
    from rina_logs.replay.twin.compensator import make_compensator
    from rina_logs.replay.twin.controller import ControllerObs

    effects = _effects()[1:]  # torque-side only: exact closed form
    _, params, _ = write_augmented(
        tmp_path, effects, base_model=default_model_path(), command_shift_s=0.0, payload=PayloadInfo()
    )
    comp = make_compensator(f"physics:{params}", compensator_factories())
    assert isinstance(comp, PhysicsCompensator)
    rng = np.random.default_rng(1)
    dq = rng.normal(0, 2.0, 12)
    obs = ControllerObs(
        t=0.0,
        base_pos=np.array([0, 0, 0.3]),
        base_quat_wxyz=np.array([1.0, 0, 0, 0]),
        base_linvel_world=np.zeros(3),
        base_angvel_body=np.zeros(3),
        q=np.zeros(12),
        dq=dq,
    )
    a_ex = rng.normal(0, 5.0, 12)
    yhat = comp.update(obs, a_ex, None)
    command = a_ex - yhat
    # what the plant applies with these effects: scale * command + bias - friction(dq)
    scale, bias, friction = np.ones(12), np.zeros(12), np.zeros(12)
    scale[10], bias[5] = 0.8, 0.4
    friction[:3] = 0.05 * dq[:3] + 0.3 * np.tanh(dq[:3] / 0.02)
    assert np.allclose(scale * command + bias - friction, a_ex, atol=1e-12)
    with pytest.raises(ConfigError, match="needs the params JSON"):
        make_compensator("physics", compensator_factories())


def test_physics_compensator_loads_only_the_legs_its_foot_sensors_see_in_stance(tmp_path: Path) -> None:
    from rina_logs.plugins import compensator_factories
    from rina_logs.replay.twin.compensator import make_compensator
    from rina_logs.replay.twin.controller import ControllerObs

    _, params, _ = write_augmented(
        tmp_path, _effects()[:1], base_model=default_model_path(), command_shift_s=0.0, payload=PayloadInfo()
    )
    comp = make_compensator(f"physics:{params}", compensator_factories())
    assert isinstance(comp, PhysicsCompensator)
    q = np.tile([0.0, 0.8, -1.6], 4)  # all four feet at the same height: heights cannot tell stance from swing
    legs = {leg: slice(3 * i, 3 * i + 3) for i, leg in enumerate(("FR", "FL", "RR", "RL"))}

    def yhat(t: float, force: list[float]) -> np.ndarray:
        obs = ControllerObs(t=t, base_pos=np.array([0, 0, 0.3]), base_quat_wxyz=np.array([1.0, 0, 0, 0]),
                            base_linvel_world=np.zeros(3), base_angvel_body=np.zeros(3), q=q, dq=np.zeros(12),
                            foot_force=np.array(force))  # fmt: skip
        return np.asarray(comp.update(obs, np.zeros(12), None))

    comp.reset()
    first = yhat(0.0, [60.0, 0.0, 0.0, 60.0])  # trot diagonal FR + RL on the ground
    assert np.allclose(first[legs["FL"]], 0.0, atol=1e-9) and np.allclose(first[legs["RR"]], 0.0, atol=1e-9)
    assert np.abs(first[legs["FR"]]).max() > 0.5 and np.abs(first[legs["RL"]]).max() > 0.5
    # hysteresis: 8 N keeps a stance foot in stance (off below 6 N) but does not put a swing foot down (on at 12 N)
    second = yhat(0.002, [8.0, 8.0, 0.0, 60.0])
    assert np.abs(second[legs["FR"]]).max() > 0.5 and np.allclose(second[legs["FL"]], 0.0, atol=1e-9)


def test_every_effect_lists_consistent_parameters(robot: RobotModel) -> None:
    for name, eff in EFFECTS.items():
        cands = eff.candidates(0.002)
        assert cands and all(c.effect == name for c in cands)
        theta = np.ones((3, eff.n_coefficients))
        phys = eff.physical(theta, cands[0])
        assert list(phys) == [p for p, _ in eff.parameters], name


def test_cli_list_effects(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["diagnose", "--list-effects"]) == 0
    out = capsys.readouterr().out
    assert all(name in out for name in EFFECTS)


def test_cli_writes_report_and_refuses_to_overwrite(
    tmp_path: Path, diagnose_twin: Callable[[str], tuple[Run, RunDiagnosis]], capsys: pytest.CaptureFixture[str]
) -> None:
    run, _ = diagnose_twin("motor_RL_thigh")
    src = write_run(run, tmp_path / "weak_motor.parquet")
    before = src.read_bytes()
    out = tmp_path / "diag"
    assert main(["diagnose", str(src), "--out", str(out), "--bootstrap", "20"]) == 0
    assert src.read_bytes() == before
    report = (out / "report.md").read_text()
    assert "motor_scale" in report and "RL_thigh" in report
    assert f"rina-logs diagnose {src} --out {out} --bootstrap 20 --force" in report
    # the suggested commands name files as seen from where diagnose ran; a dimensionless scale has no unit "1"
    assert f"--robot {out / 'weak_motor' / 'augmented.xml'} --out DIR" in report
    assert re.search(r"scale = \d\.\d+ ± \d\.\d+ \|", report), report
    results = json.loads((out / "results.json").read_text())
    eff = results["runs"][0]["effects"][0]
    assert eff["effect"] == "motor_scale" and abs(eff["params"]["scale"] - 0.8) < 0.12
    assert results["runs"][0]["heldout_joint_rmse_after"] < 0.5 * results["runs"][0]["heldout_joint_rmse_before"]
    for f in ("augmented.xml", "params.json", "rmse_per_row.png", "residual_heldout.png"):
        assert (out / "weak_motor" / f).stat().st_size > 0
    capsys.readouterr()
    assert main(["diagnose", str(src), "--out", str(out)]) == 2
    assert "already holds a diagnosis; pass --force" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--effects", "payload,warp_drive"], "unknown effect 'warp_drive'"),
        (["--blocks", "3"], "n_blocks=3 is too few"),
        (["--min-gain", "1.5"], r"min_gain=1.5 must be in \[0, 1\)"),
    ],
)
def test_cli_bad_options_are_one_line_errors(
    tmp_path: Path, argv: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["diagnose", str(tmp_path / "x.parquet"), "--out", str(tmp_path / "o"), *argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and len(err.strip().splitlines()) == 1
    assert __import__("re").search(message, err), err


def test_cli_missing_run_is_a_one_line_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["diagnose", str(tmp_path / "missing.parquet"), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "missing.parquet: no such" in err and len(err.strip().splitlines()) == 1


def test_physics_compensator_runs_in_the_twin_loop(tmp_path: Path) -> None:
    from rina_logs.plugins import compensator_factories
    from rina_logs.replay.twin.compensator import make_compensator
    from rina_logs.replay.twin.scenarios import get_scenario
    from rina_logs.replay.twin.sim import simulate

    _, params, _ = write_augmented(
        tmp_path, _effects(), base_model=default_model_path(), command_shift_s=0.001, payload=PayloadInfo()
    )
    log = simulate(
        get_scenario("mount").with_overrides(profile="forward", twin="legacy"),
        duration=1.5,
        compensator=make_compensator(f"physics:{params}", compensator_factories()),
    )
    assert not log.fell and np.all(np.isfinite(log.yhat))
    walking = log.t > 0.6
    # motor scale 0.8 on RL_thigh: ŷ = a_ex (1 - 1/0.8) there, so |ŷ| tracks |a_ex| at a quarter of it
    rl = JOINT_NAMES.index("RL_thigh")
    ratio = log.yhat[walking, rl] / np.where(np.abs(log.a_ex[walking, rl]) > 0.5, log.a_ex[walking, rl], np.nan)
    assert np.nanmedian(ratio) < -0.15
    # the 2 kg payload asks the stance legs for more support torque than the nominal controller gives
    assert np.mean(np.abs(log.yhat[walking][:, [2, 5, 8, 11]])) > 0.2


def test_cli_run_without_commanded_torque_or_base_state(
    tmp_path: Path, robot: RobotModel, capsys: pytest.CaptureFixture[str]
) -> None:
    from tests.fixtures.diagnose_synthetic import synthetic_run

    run = synthetic_run(duration=0.5, robot=robot)
    no_tau = write_run(
        run.__class__(run.table.drop(columns=[c for c in run.table if c.startswith("tau_cmd")]), run.meta),
        tmp_path / "no_tau.parquet",
    )
    no_base = write_run(
        run.__class__(run.table.drop(columns=[c for c in run.table if c.startswith("est_linvel")]), run.meta),
        tmp_path / "no_base.parquet",
    )
    assert main(["diagnose", str(no_tau), "--out", str(tmp_path / "a")]) == 2
    assert "needs the tau_cmd_* columns" in capsys.readouterr().err
    assert main(["diagnose", str(no_base), "--out", str(tmp_path / "b")]) == 2
    err = capsys.readouterr().err
    assert "run `rina-logs estimate` first" in err and len(err.strip().splitlines()) == 1
