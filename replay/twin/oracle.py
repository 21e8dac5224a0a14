"""The payload-aware reference ("Oracle"): the twin's WBIC controller given a model that carries the true payload.

Every compensator in the comparison tries to make up, in joint torque, for a payload the controller does not know.
The Oracle shows what knowing it exactly does for this controller: same gait, gains and QPs, but the mount and plates
(mass, centre of mass, inertia; ``PayloadSpec.combined``) added to the trunk of the nominal model, so the
single-rigid-body force plan and the whole-body dynamics both include them. It is a reference, not a strict bound: its
force plan shifts the load between the legs, which changes the gait (with lateral payloads its linear tracking is
worse than the nominal controller's), and a compensator can beat it on some axes. It knows nothing else: realism
effects (friction, delay, noise) stay unknown to it, as to the nominal controller. A payload that is dropped or
attached mid-run is not followed.
"""

from __future__ import annotations

import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

from rina_logs.errors import ModelError
from rina_logs.replay.twin.controller import WBICController
from rina_logs.replay.twin.plant import absolute_asset_dirs, trunk_body
from rina_logs.replay.twin.scenarios import PayloadSpec, Scenario
from rina_logs.robots.mjcf import add_rigid_body, parse_mjcf
from rina_logs.robots.model import RobotModel, default_model_path, load_robot

ORACLE_BODY = "oracle_payload"
_CACHE: dict[tuple[str, PayloadSpec], RobotModel] = {}


def payload_aware_robot(payload: PayloadSpec, base_model: str | Path | None = None) -> RobotModel:
    """Return the robot model ``base_model`` (default Go1) with ``payload`` (mount + plates) fixed to its trunk."""
    path = default_model_path() if base_model is None else Path(base_model)
    key = (str(path.resolve()), payload)
    if key in _CACHE:
        return _CACHE[key]
    if path.suffix.lower() not in (".xml", ".mjcf"):
        raise ModelError(f"the payload-aware model needs an MJCF robot model, got {path.suffix!r}", path=path)
    root = parse_mjcf(path)
    absolute_asset_dirs(root, path.parent.resolve())
    mass, com, inertia = payload.combined()
    world = root.find("worldbody")
    trunk = trunk_body(world if world is not None else root, path).get("name")
    if not trunk:
        raise ModelError("the robot MJCF's trunk (the body with a free joint) has no name", path=path)
    add_rigid_body(root, trunk, ORACLE_BODY, mass, com.tolist(), inertia.tolist())
    with tempfile.TemporaryDirectory(prefix="rina-oracle-") as tmp:
        aware = Path(tmp) / path.name
        ET.ElementTree(root).write(aware, encoding="unicode")
        robot = load_robot(aware)
    _CACHE[key] = robot
    return robot


def oracle_controller(scenario: Scenario, base_model: str | Path | None = None) -> WBICController:
    """Return a fresh WBIC controller whose model holds ``scenario``'s payload (see the module docstring)."""
    from rina_logs.replay.twin.presets import controller_config

    return WBICController(
        robot=payload_aware_robot(scenario.payload_spec, base_model), config=controller_config(scenario.twin)
    )
