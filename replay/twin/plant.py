"""The simulated robot: MjModel from the nominal Go1 MJCF (or a user's ``--plant``) + payload + terrain + effects.

The payload bodies (mount, plates, extra effect payloads) are added to the MJCF tree with xml.etree before compiling,
welded to the trunk; attaching or dropping the plates mid-run only rewrites their body's mass and inertia, which MuJoCo
reads every step (no mj_setConst needed). The controller never sees this model: it keeps the nominal one.
"""

from __future__ import annotations

import dataclasses
import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rina_logs._optional import requires_extra
from rina_logs.errors import ModelError
from rina_logs.replay.twin.effects import MODEL_KINDS, PlantIndex, apply_model_effects, box_inertia, set_body_inertia
from rina_logs.replay.twin.presets import get_preset
from rina_logs.replay.twin.scenarios import PayloadSpec, Scenario
from rina_logs.replay.twin.terrain import apply_terrain_xml, fill_heightfield, get_terrain
from rina_logs.robots.model import default_model_path
from rina_logs.run import JOINT_NAMES, LEGS, model_joint_name

with requires_extra("twin"):
    import mujoco

MOUNT_BODY, PLATES_BODY, EXTRA_BODY = "rina_mount", "rina_plates", "rina_extra"
STAND_Q = np.array([0.0, 0.8, -1.6] * 4)  # the MJCF's "stand" keyframe, used when a plant has none
STAND_HEIGHT = 0.30
START_CLEARANCE_M = 0.001  # gap left under the lowest leg geom at reset on rough ground (the robot drops onto it)
_DOWN = np.array([0.0, 0.0, -1.0])
_COMMENT = re.compile(r"<!--.*?-->", re.DOTALL)


@dataclass
class Plant:
    """A compiled plant with the maps from our names to its indices and the payload's two states."""

    model: mujoco.MjModel
    data: mujoco.MjData
    index: PlantIndex
    path: Path
    plates_body: int
    plates_inertial: tuple[float, np.ndarray, np.ndarray]  # mass, COM (body frame), 3x3 inertia when attached
    _flat_height: float | None = None  # the floor's height when it is a plane fixed to the world (set by reset)

    def set_plates(self, attached: bool) -> None:
        """Attach (full mass) or drop (zero mass) the payload plates; the mount stays."""
        mass, com, inertia = self.plates_inertial
        if attached and mass > 0:
            set_body_inertia(self.model, self.plates_body, mass, com, inertia)
        else:
            self.model.body_mass[self.plates_body] = 0.0
            self.model.body_inertia[self.plates_body] = 0.0

    def reset(self) -> None:
        """Put the robot in the standing pose (the MJCF's 'stand' keyframe if it has one) at rest.

        On a heightfield the keyframe's height (meant for a flat floor) would start feet and calves inside
        the stones, so the base is lifted until no robot geom touches the ground (``lift_clear_of_ground``).
        """
        key = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_KEY, "stand")
        if key >= 0:
            mujoco.mj_resetDataKeyframe(self.model, self.data, key)
        else:
            mujoco.mj_resetData(self.model, self.data)
            self.data.qpos[2] = STAND_HEIGHT
            self.data.qpos[self.index.qadr] = STAND_Q
        mujoco.mj_forward(self.model, self.data)
        floor = self.index.floor_geom
        self._flat_height = None
        if floor >= 0 and self.model.geom_type[floor] == mujoco.mjtGeom.mjGEOM_HFIELD:
            self.lift_clear_of_ground()
        elif floor >= 0 and self.model.geom_bodyid[floor] == 0:  # on the world body: it cannot move
            self._flat_height = float(self.data.geom_xpos[floor, 2])

    def ground_height(self, x: float, y: float) -> float:
        """Return the height of the ground (floor plane or heightfield) under the world point (x, y)."""
        m, d, floor = self.model, self.data, self.index.floor_geom
        if floor < 0:
            return 0.0
        if self._flat_height is not None:  # a static plane: its height never changes (checked every control step)
            return self._flat_height
        base = float(d.geom_xpos[floor, 2])
        if m.geom_type[floor] != mujoco.mjtGeom.mjGEOM_HFIELD:
            return base
        top = base + float(m.hfield_size[m.geom_dataid[floor]][2]) + 1.0
        dist = mujoco.mj_rayHfield(m, d, floor, np.array([x, y, top]), _DOWN)
        return top - dist if dist >= 0 else base

    def lift_clear_of_ground(self, clearance: float = START_CLEARANCE_M) -> float:
        """Return how far the base was raised so that every robot geom is ``clearance`` above the ground."""
        m, d, floor = self.model, self.data, self.index.floor_geom
        lifted = 0.0
        for _ in range(20):  # each pass clears the deepest contact; a new one can appear only on a higher stone
            depth = [-float(c.dist) for c in d.contact[: d.ncon] if floor in (int(c.geom[0]), int(c.geom[1]))]
            if not depth:
                break
            step = max(depth) + clearance
            d.qpos[2] += step
            lifted += step
            mujoco.mj_forward(m, d)
        return lifted


def trunk_body(world: ET.Element, path: Path) -> ET.Element:
    """Return the floating base body (the one with a free joint) under ``world``; ModelError naming ``path`` if none."""
    for body in world.iter("body"):
        if body.find("freejoint") is not None or any(j.get("type") == "free" for j in body.findall("joint")):
            return body
    raise ModelError("the plant MJCF has no body with a free joint (the trunk)", path=path)


def _add_body(
    trunk: ET.Element,
    name: str,
    mass: float,
    com: np.ndarray,
    inertia: np.ndarray,
    size: tuple[float, float, float] | None,
) -> None:
    body = ET.SubElement(trunk, "body", {"name": name, "pos": "0 0 0"})
    full = " ".join(
        f"{v:.10g}" for v in (inertia[0, 0], inertia[1, 1], inertia[2, 2], inertia[0, 1], inertia[0, 2], inertia[1, 2])
    )
    if mass > 0:
        ET.SubElement(
            body, "inertial", {"pos": " ".join(f"{v:.10g}" for v in com), "mass": f"{mass:.10g}", "fullinertia": full}
        )
    else:
        ET.SubElement(body, "inertial", {"pos": "0 0 0", "mass": "0", "diaginertia": "0 0 0"})
    if size is not None:  # drawn only: the payload does not collide
        ET.SubElement(
            body,
            "geom",
            {
                "type": "box",
                "size": " ".join(f"{s / 2:.6g}" for s in size),
                "pos": " ".join(f"{v:.6g}" for v in com),
                "contype": "0",
                "conaffinity": "0",
                "mass": "0",
                "rgba": "0.8 0.5 0.2 1",
            },
        )


def absolute_asset_dirs(root: ET.Element, folder: Path) -> None:
    """Make the compiler's asset folders of an MJCF tree absolute (relative to ``folder``) so it loads anywhere."""
    compiler = root.find("compiler")
    if compiler is None:
        compiler = ET.SubElement(root, "compiler")
    for key in ("meshdir", "texturedir", "assetdir"):
        value = compiler.get(key)
        if value is not None and not Path(value).is_absolute():
            compiler.set(key, str(folder / value))
    if compiler.get("meshdir") is None and compiler.get("assetdir") is None:
        compiler.set("meshdir", str(folder))


def _index(m: mujoco.MjModel, path: Path) -> PlantIndex:
    jnt, qadr, dofadr, act = [], [], [], []
    for j in JOINT_NAMES:
        jid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, model_joint_name(j))
        if jid < 0:
            raise ModelError(f"plant has no joint {model_joint_name(j)!r}", path=path)
        drivers = [
            a
            for a in range(m.nu)
            if m.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT and m.actuator_trnid[a, 0] == jid
        ]
        if len(drivers) != 1:
            raise ModelError(
                f"plant joint {model_joint_name(j)!r} needs exactly one motor, has {len(drivers)}", path=path
            )
        a = drivers[0]
        if m.actuator_dyntype[a] != mujoco.mjtDyn.mjDYN_NONE or m.actuator_biastype[a] != mujoco.mjtBias.mjBIAS_NONE:
            # a position/velocity servo would read our torque command as a set point
            raise ModelError(
                f"plant actuator {mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_ACTUATOR, a)!r} on "
                f"{model_joint_name(j)!r} is not a torque motor (<motor>); the twin commands torques",
                path=path,
            )
        jnt.append(jid)
        qadr.append(m.jnt_qposadr[jid])
        dofadr.append(m.jnt_dofadr[jid])
        act.append(drivers[0])
    feet = []
    for leg in LEGS:
        gid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"{leg}_foot")
        if gid < 0:
            raise ModelError(f"plant has no foot geom {leg + '_foot'!r}", path=path)
        feet.append(gid)
    links = {}
    for leg in LEGS:
        for part in ("hip", "thigh", "calf"):
            bid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"{leg}_{part}")
            if bid < 0:
                raise ModelError(f"plant has no body '{leg}_{part}'", path=path)
            links[f"{leg}_{part}"] = bid
    return PlantIndex(
        qadr=np.array(qadr),
        dofadr=np.array(dofadr),
        jnt_id=np.array(jnt),
        actuator=np.array(act),
        foot_geom=np.array(feet),
        link_body=links,
        floor_geom=mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "floor"),
    )


def build_plant(scenario: Scenario, plant_path: str | Path | None = None, *, seed: int | None = None) -> Plant:
    """Return the compiled plant for ``scenario`` (nominal Go1 unless ``plant_path``) with payload, terrain, effects."""
    path = default_model_path() if plant_path is None else Path(plant_path)
    if not path.is_file():
        raise ModelError("plant model file not found", path=path)
    if path.suffix.lower() not in (".xml", ".mjcf"):
        raise ModelError(f"the plant must be an MJCF .xml file, got {path.suffix!r}", path=path)
    try:
        # MuJoCo's parser accepts '--' inside comments, which strict XML does not: drop comments first.
        root = ET.fromstring(_COMMENT.sub("", path.read_text()))
    except (ET.ParseError, OSError, UnicodeDecodeError) as err:
        raise ModelError(f"plant MJCF is not valid XML: {err}", path=path) from err
    absolute_asset_dirs(root, path.parent.resolve())
    world = root.find("worldbody")
    if world is None:
        raise ModelError("plant MJCF has no <worldbody>", path=path)
    trunk = trunk_body(world, path)
    payload: PayloadSpec = scenario.payload_spec
    mount_mass, mount_com, mount_inertia = payload.combined(include_plates=False)
    _add_body(trunk, MOUNT_BODY, mount_mass, mount_com, mount_inertia, payload.bodies()[0][2])
    plates = payload.bodies()[1:]
    plates_state: tuple[float, np.ndarray, np.ndarray] = (0.0, np.zeros(3), np.zeros((3, 3)))
    if plates:
        mass, com, size = plates[0]
        plates_state = (mass, com, np.diag(box_inertia(mass, size)))
        _add_body(trunk, PLATES_BODY, mass, com, plates_state[2], size)
    else:
        _add_body(trunk, PLATES_BODY, 0.0, np.zeros(3), np.zeros((3, 3)), None)
    _add_body(trunk, EXTRA_BODY, 0.0, np.zeros(3), np.zeros((3, 3)), None)
    terrain = get_terrain(scenario.terrain)
    feet = get_preset(scenario.twin).ground_contact(terrain.name)
    if feet is not None:  # the preset's feet on this ground (e.g. rubber rebounding on concrete)
        terrain = dataclasses.replace(terrain, solref=feet)
    apply_terrain_xml(root, terrain)
    try:
        model = mujoco.MjModel.from_xml_string(ET.tostring(root, encoding="unicode"))
    except ValueError as err:
        message = "; ".join(line.strip() for line in str(err).splitlines() if line.strip())
        raise ModelError(f"MuJoCo could not compile the plant: {message}", path=path) from err
    index = _index(model, path)
    fill_heightfield(model, terrain, scenario.seed if seed is None else seed)
    model_effects = [e for e in scenario.all_effects() if e.kind in MODEL_KINDS]
    apply_model_effects(model, index, model_effects, mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, EXTRA_BODY))
    plant = Plant(
        model=model,
        data=mujoco.MjData(model),
        index=index,
        path=path,
        plates_body=mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, PLATES_BODY),
        plates_inertial=plates_state,
    )
    initially_attached = not any(e.action == "attach" for e in scenario.payload_events[:1])
    plant.set_plates(initially_attached)
    plant.reset()
    return plant
