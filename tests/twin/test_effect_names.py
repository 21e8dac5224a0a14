"""One set of effect names for the twin and diagnose; the twin's old names work with a deprecation note."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest

from rina_logs.cli import main
from rina_logs.diagnose.effects import EFFECTS
from rina_logs.diagnose.pipeline import DiagnoseConfig
from rina_logs.effect_names import OLD_NAMES, check_registry, effect_name, names_for
from rina_logs.errors import ConfigError
from rina_logs.importers.pipeline import import_log
from rina_logs.importers.presets import get_preset
from rina_logs.replay.twin.effects import EFFECT_KINDS, MotorModel, parse_effect
from rina_logs.replay.twin.plant import build_plant
from rina_logs.replay.twin.scenarios import get_scenario, load_scenarios

OLD_AND_NEW = [
    ("friction:joints=FR_*,coulomb=0.3,viscous=0.05", "joint_friction:joints=FR_*,coulomb=0.3,viscous=0.05"),
    ("spring:joints=RL_thigh,stiffness=5,rest=0.7", "joint_spring:joints=RL_thigh,stiffness=5,rest=0.7"),
    ("delay:steps=2", "command_delay:steps=2"),
]


def test_the_twin_and_diagnose_share_the_dynamic_names() -> None:
    assert set(EFFECT_KINDS) == set(names_for("twin"))
    assert set(EFFECTS) == set(names_for("diagnose", "dynamic"))
    # what the twin can hide in a log and diagnose can find in it is called the same on both sides
    shared = set(EFFECT_KINDS) & set(EFFECTS)
    assert {"joint_friction", "joint_spring", "command_delay", "payload", "motor_scale"} <= shared
    assert not set(OLD_NAMES) & (set(EFFECT_KINDS) | set(EFFECTS))


@pytest.mark.parametrize(("old", "new"), OLD_AND_NEW)
def test_an_old_name_warns_and_gives_the_same_effect(old: str, new: str) -> None:
    with pytest.warns(DeprecationWarning, match=rf"effect name '{old.split(':')[0]}' is deprecated: use "):
        before = parse_effect(old, declared=False)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the new name warns nothing
        after = parse_effect(new, declared=False)
    assert before == after
    assert before.to_json()["name"] == new.split(":")[0]  # the log's ground truth carries the new name


def test_old_names_build_the_same_plant_and_motors() -> None:
    with pytest.warns(DeprecationWarning):
        old = tuple(parse_effect(o) for o, _ in OLD_AND_NEW)
    new = tuple(parse_effect(n) for _, n in OLD_AND_NEW)
    m_old = build_plant(get_scenario("mount").with_overrides(effects=old)).model
    m_new = build_plant(get_scenario("mount").with_overrides(effects=new)).model
    for field in ("dof_frictionloss", "dof_damping", "jnt_stiffness", "qpos_spring", "body_mass"):
        np.testing.assert_array_equal(getattr(m_old, field), getattr(m_new, field), err_msg=field)
    assert m_new.dof_frictionloss.max() == 0.3  # the effects did land
    assert MotorModel(old).delay == MotorModel(new).delay == 2


def test_a_scenario_file_with_an_old_kind_still_loads(tmp_path: Path) -> None:
    path = tmp_path / "s.toml"
    path.write_text('[scenario.hidden]\npayload = "mount"\n[[scenario.hidden.effects]]\nkind = "delay"\nsteps = 1\n')
    with pytest.warns(DeprecationWarning, match="'delay' is deprecated: use 'command_delay'"):
        scenario = get_scenario("hidden", load_scenarios(path))
    assert [e.kind for e in scenario.effects] == ["command_delay"]


def test_unknown_effect_is_one_line_listing_the_valid_names(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "x.mcap"
    assert main(["twin", "run", "--scenario", "mount", "--effect", "warp:x=1", "--out", str(out)]) == 2
    err = capsys.readouterr().err.splitlines()
    assert err == [f"error: unknown effect 'warp'; known: {', '.join(names_for('twin'))}"]
    assert "joint_friction" in err[0] and "friction," not in err[0].replace("_friction,", "")
    assert not out.exists()
    with pytest.raises(ConfigError, match=r"unknown effect 'leg_odometry_scale'; known: payload, joint_friction,"):
        effect_name("leg_odometry_scale", "twin")  # a diagnose-only name is not the twin's


def test_twin_run_with_an_old_name_notes_it_and_writes_the_same_log(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    logs = {}
    for name in ("friction", "joint_friction"):
        out = tmp_path / f"{name}.mcap"
        argv = ["twin", "run", "--scenario", "mount", "--duration", "0.5", "--no-progress", "--out", str(out),
                "--effect", f"{name}:joints=FR_*,coulomb=0.3,viscous=0.05", "--undeclared"]  # fmt: skip
        assert main(argv) == 0
        err = capsys.readouterr().err.splitlines()
        notes = [line for line in err if line.startswith("note:")]
        expected = ["note: effect name 'friction' is deprecated: use 'joint_friction'"] if name == "friction" else []
        assert notes == expected
        logs[name] = import_log(out, get_preset("ros2-standard"))
    old, new = logs["friction"], logs["joint_friction"]
    names = ["payload", "joint_friction", "joint_friction", "joint_armature"]  # then the go1 preset's own two
    assert [e.name for e in old.meta.effects] == [e.name for e in new.meta.effects] == names
    assert old.table.equals(new.table)


def test_diagnose_accepts_an_old_name_under_its_new_one() -> None:
    with pytest.warns(DeprecationWarning, match="'friction' is deprecated"):
        config = DiagnoseConfig(effects=("friction", "payload"))
    assert config.effects == ("joint_friction", "payload")
    assert config.to_json()["effects"] == ["joint_friction", "payload"]
    with pytest.raises(ConfigError, match=r"unknown effect 'foot_radius'; known: payload, payload_rigid, joint_fri"):
        DiagnoseConfig(effects=("foot_radius",))  # the twin injects it; the torque residual cannot fit it


def test_a_registry_that_drifts_from_the_table_fails_at_import() -> None:
    with pytest.raises(RuntimeError, match=r"not in the table \['friction'\], missing \['joint_friction'\]"):
        check_registry([*(set(EFFECT_KINDS) - {"joint_friction"}), "friction"], "a twin registry", "twin")
