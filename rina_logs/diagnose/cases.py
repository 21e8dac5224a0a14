"""Twin logs with undeclared effects for checking a diagnosis (issue 7 §5 and more), with their ground truth.

A case is a list of twin ``--effect`` specs on a twin scenario (``realistic`` brings its own small friction, delay
and sensor noise, which count as truth too), optionally an off-centre payload (written into a plant MJCF as a
rigid body on the trunk), and the truth: (effect, target) -> parameters. Used by the tests and by
``benchmarks/diagnose_acceptance.py``.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

from rina_logs.errors import ConfigError
from rina_logs.robots import mjcf
from rina_logs.robots.model import default_model_path
from rina_logs.run import Run

TWIN_SECONDS = 6.0


@dataclass(frozen=True)
class TwinCase:
    """One twin log to diagnose: its effects (none declared) and what the diagnosis should find."""

    name: str
    effects: tuple[str, ...] = ()
    payload: tuple[float, tuple[float, float, float]] | None = None  # (mass, COM in the trunk frame)
    truth: dict[str, dict[str, float]] = field(default_factory=dict)  # label -> parameters
    scenario: str = "mount"  # the twin scenario the effects are added to


CASES: dict[str, TwinCase] = {c.name: c for c in (
    TwinCase("clean"),
    TwinCase("payload", payload=(2.0, (0.06, 0.0, 0.09)),
             truth={"payload[trunk]": {"mass": 2.0, "com_x": 0.06}}),
    TwinCase("friction_FR", ("friction:joints=FR_*,coulomb=0.3,viscous=0.05",),
             truth={"joint_friction[FR leg]": {"coulomb": 0.3, "viscous": 0.05}}),
    TwinCase("motor_RL_thigh", ("motor_scale:joints=RL_thigh,scale=0.8",),
             truth={"motor_scale[RL_thigh]": {"scale": 0.8}}),
    TwinCase("delay_4ms", ("delay:steps=2",), truth={"command_delay[all motors]": {"delay_ms": 4.0}}),
    TwinCase("combo_fric_motor", ("friction:joints=RL_calf,coulomb=0.5,viscous=0.1",
                                  "motor_scale:joints=FL_hip,scale=1.2"),
             truth={"joint_friction[RL_calf]": {"coulomb": 0.5, "viscous": 0.1},
                    "motor_scale[FL_hip]": {"scale": 1.2}}),
    TwinCase("combo_payload_delay", ("delay:steps=1",), payload=(3.0, (-0.05, 0.03, 0.08)),
             truth={"payload[trunk]": {"mass": 3.0, "com_x": -0.05, "com_y": 0.03},
                    "command_delay[all motors]": {"delay_ms": 2.0}}),
    TwinCase("spring", ("spring:joints=FR_thigh,stiffness=10,rest=0.6",),
             truth={"joint_spring[FR_thigh]": {"stiffness": 10.0, "rest": 0.6}}),
    TwinCase("realistic_motor", ("motor_scale:joints=RL_thigh,scale=0.8",), scenario="realistic",
             truth={"motor_scale[RL_thigh]": {"scale": 0.8}, "command_delay[all motors]": {"delay_ms": 2.0},
                    "joint_friction[all joints]": {"coulomb": 0.05, "viscous": 0.01}}),
    TwinCase("bias_linkmass", ("torque_bias:joints=RR_calf,bias=0.8", "link_mass:link=FL_thigh,mass=0.5"),
             truth={"torque_bias[RR_calf]": {"bias": 0.8}, "link_mass[FL_thigh link]": {"mass": 0.5}}),
)}  # fmt: skip
ACCEPTANCE = ("payload", "friction_FR", "motor_RL_thigh", "delay_4ms", "clean")


def payload_plant(folder: Path, mass: float, com: tuple[float, float, float]) -> Path:
    """Write the nominal Go1 MJCF plus a rigid payload body on the trunk into ``folder``; return its path."""
    root = mjcf.parse_mjcf(default_model_path())
    mjcf.add_point_mass(root, "trunk", "undeclared_payload", mass, com)
    path = folder / f"plant_payload_{mass:g}kg.xml"
    path.write_text(ET.tostring(root, encoding="unicode"))
    return path


def twin_run(
    folder: Path,
    name: str,
    effects: tuple[str, ...] | list[str] = (),
    *,
    plant: Path | None = None,
    duration: float = TWIN_SECONDS,
    profile: str = "indoor",
    seed: int = 0,
    scenario: str = "mount",
    twin: str = "legacy",
) -> Run:
    """Return the Run of a twin log with these undeclared effects (simulated, written as .mcap, imported).

    The default ``legacy`` twin's plant is the nominal model plus only these effects (the ``go1`` preset adds
    armature and friction of its own, which a diagnosis rightly finds too).
    """
    from rina_logs.importers.pipeline import import_log
    from rina_logs.importers.presets import get_preset
    from rina_logs.replay.twin.effects import parse_effect
    from rina_logs.replay.twin.scenarios import get_scenario
    from rina_logs.replay.twin.sim import simulate

    base = get_scenario(scenario)
    sc = base.with_overrides(
        profile=profile, twin=twin, effects=tuple(parse_effect(e, declared=False) for e in effects)
    )
    log = simulate(sc, duration=duration, plant=plant, seed=seed)
    if log.fell:
        raise ConfigError(f"twin run {name} fell: {log.summary()}")
    path = log.write(folder / f"{name}.mcap", overwrite=True)
    run: Run = import_log(path, get_preset("ros2-standard"))
    return run


def case_run(case: TwinCase, folder: Path, **kw: object) -> Run:
    """Return the Run of a case (its payload plant written into ``folder`` first)."""
    plant = payload_plant(folder, *case.payload) if case.payload else None
    return twin_run(folder, case.name, case.effects, plant=plant, scenario=case.scenario, **kw)  # type: ignore[arg-type]
