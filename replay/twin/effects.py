"""Effects the nominal model lacks, injected into the twin's plant: registry, parsing, application.

An effect is plain data (:class:`EffectSpec`: kind, parameters, whether the log declares it). Kinds that change the
physics live in the compiled MjModel (friction, springs, link mass, extra payload, foot friction); kinds that act on
the motor command act in the loop (:class:`MotorModel`: torque scale, torque bias, command delay); sensor kinds act
on the recorded readings (:func:`imu_mount_rotation`: a tilted IMU). Every effect
applied is written to the log's metadata as ground truth, with ``declared`` saying whether the log admits to it.
"""

from __future__ import annotations

import fnmatch
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from rina_logs._optional import requires_extra
from rina_logs.effect_names import check_registry, effect_name
from rina_logs.errors import ConfigError
from rina_logs.orientation import mount_rotation
from rina_logs.run import JOINT_NAMES, LEGS, JSONValue

with requires_extra("twin"):
    import mujoco

ParamValue = float | str


@dataclass(frozen=True)
class ParamSpec:
    """One parameter of an effect kind: its default, its allowed range and what it means."""

    default: ParamValue
    help: str
    low: float | None = None
    high: float | None = None


# kind -> (description, parameters). Adding an effect kind = one entry here plus its application below.
EFFECT_KINDS: dict[str, tuple[str, dict[str, ParamSpec]]] = {
    "joint_friction": (
        "joint Coulomb + viscous friction (MuJoCo frictionloss, damping)",
        {
            "joints": ParamSpec("*", "joint glob(s) joined by '+', e.g. FR_* or *_calf"),
            "coulomb": ParamSpec(0.0, "Coulomb friction torque, N*m", 0.0, 20.0),
            "viscous": ParamSpec(0.0, "viscous friction, N*m*s/rad", 0.0, 20.0),
        },
    ),
    "motor_scale": (
        "motor torque scale: applied = scale * command",
        {
            "joints": ParamSpec("*", "joint glob(s)"),
            "scale": ParamSpec(1.0, "torque scale", 0.0, 3.0),
        },
    ),
    "torque_bias": (
        "constant torque added by the motor",
        {
            "joints": ParamSpec("*", "joint glob(s)"),
            "bias": ParamSpec(0.0, "bias torque, N*m", -20.0, 20.0),
        },
    ),
    "joint_spring": (
        "joint spring about a rest angle (MuJoCo stiffness, springref)",
        {
            "joints": ParamSpec("*", "joint glob(s)"),
            "stiffness": ParamSpec(0.0, "stiffness, N*m/rad", 0.0, 500.0),
            "rest": ParamSpec(0.0, "rest angle, rad", -5.0, 5.0),
        },
    ),
    "command_delay": (
        "command delay: the motors apply the command of `steps` control steps ago (2 ms each)",
        {
            "steps": ParamSpec(0.0, "delay in control steps (integer)", 0.0, 50.0),
        },
    ),
    "foot_friction": (
        "foot-ground friction coefficient, overriding the terrain's",
        {
            "legs": ParamSpec("*", "leg glob(s) among FR FL RR RL"),
            "mu": ParamSpec(0.8, "sliding friction coefficient", 0.01, 5.0),
        },
    ),
    "link_mass": (
        "extra point mass on one leg link, at the link's centre of mass",
        {
            "link": ParamSpec("FR_calf", "link name, e.g. FR_calf or RL_thigh"),
            "mass": ParamSpec(0.0, "added mass, kg", 0.0, 10.0),
        },
    ),
    "payload": (
        "extra payload on the trunk (a box), beyond the scenario's payload",
        {
            "mass": ParamSpec(0.0, "mass, kg", 0.0, 30.0),
            "x": ParamSpec(0.0, "COM offset forward from the trunk origin, m", -0.4, 0.4),
            "y": ParamSpec(0.0, "COM offset left, m", -0.3, 0.3),
            "z": ParamSpec(0.09, "COM offset up, m", -0.2, 0.4),
            "size": ParamSpec(0.10, "edge of the cube used for its inertia, m", 0.0, 0.5),
        },
    ),
    # kinematic and contact effects (issue 15): what makes leg odometry on a real robot under- or over-read
    "calf_scale": (
        "calves longer (or shorter) than the nominal model: knee-to-foot distance times `scale`",
        {
            "legs": ParamSpec("*", "leg glob(s) among FR FL RR RL"),
            "scale": ParamSpec(1.0, "calf length scale", 0.7, 1.3),
        },
    ),
    "foot_radius": (
        "foot spheres of another radius (the foot centre stays; the sole moves)",
        {
            "legs": ParamSpec("*", "leg glob(s) among FR FL RR RL"),
            "radius": ParamSpec(0.02, "foot sphere radius, m", 0.005, 0.06),
        },
    ),
    "foot_contact": (
        "softer (or stiffer) foot-ground contact: MuJoCo solref / solimp of the feet",
        {
            "legs": ParamSpec("*", "leg glob(s) among FR FL RR RL"),
            "timeconst": ParamSpec(0.02, "solref time constant, s (larger = softer)", 0.002, 0.2),
            "dampratio": ParamSpec(1.0, "solref damping ratio", 0.1, 5.0),
            "dmin": ParamSpec(0.9, "solimp impedance at zero penetration", 0.0, 0.9999),
            "dmax": ParamSpec(0.95, "solimp impedance at `width` penetration", 0.0, 0.9999),
            "width": ParamSpec(0.001, "solimp width, m", 0.0, 0.1),
        },
    ),
    # sensor effects: act on what the log records, not on the physics
    "imu_mount_tilt": (
        "IMU frame tilted against the trunk: gyro, accelerometer and IMU orientation read in the tilted frame",
        {
            "roll": ParamSpec(0.0, "tilt about the trunk's x axis, degrees", -15.0, 15.0),
            "pitch": ParamSpec(0.0, "tilt about the trunk's y axis (after roll), degrees", -15.0, 15.0),
        },
    ),
    "accelerometer_scale": (
        "accelerometer gain per IMU axis: the recorded specific force is `x`, `y`, `z` times the true one",
        {axis: ParamSpec(1.0, f"scale of the IMU's {axis} axis", 0.8, 1.2) for axis in "xyz"},
    ),
    "accelerometer_bias": (
        "constant accelerometer offset per IMU axis, m/s², added to the recorded specific force (after any scale)",
        {axis: ParamSpec(0.0, f"offset of the IMU's {axis} axis, m/s²", -2.0, 2.0) for axis in "xyz"},
    ),
}
MODEL_KINDS = (
    "joint_friction",
    "joint_spring",
    "foot_friction",
    "link_mass",
    "payload",
    "calf_scale",
    "foot_radius",
    "foot_contact",
)
MOTOR_KINDS = ("motor_scale", "torque_bias", "command_delay")
SENSOR_KINDS = ("imu_mount_tilt", "accelerometer_scale", "accelerometer_bias")
check_registry(EFFECT_KINDS, "rina_logs.replay.twin.effects", "twin")


def _known_kinds() -> str:
    return ", ".join(EFFECT_KINDS)


@dataclass(frozen=True)
class EffectSpec:
    """One injected effect: ``kind`` from EFFECT_KINDS, its parameters, and whether the log declares it."""

    kind: str
    params: Mapping[str, ParamValue] = field(default_factory=dict)
    declared: bool = True

    def __post_init__(self) -> None:
        # one set of names with diagnose (rina_logs.effect_names); an old twin name warns and is renamed
        object.__setattr__(self, "kind", effect_name(self.kind, "twin", stacklevel=3))
        schema = EFFECT_KINDS[self.kind][1]
        full: dict[str, ParamValue] = {k: s.default for k, s in schema.items()}
        for key, value in self.params.items():
            if key not in schema:
                raise ConfigError(f"effect {self.kind!r} has no parameter {key!r}; it has {', '.join(schema)}")
            spec = schema[key]
            if isinstance(spec.default, str):
                full[key] = str(value)
                continue
            try:
                number = float(value)
            except (TypeError, ValueError) as err:
                raise ConfigError(f"effect {self.kind!r}: {key}={value!r} is not a number") from err
            if (
                not np.isfinite(number)
                or (spec.low is not None and number < spec.low)
                or (spec.high is not None and number > spec.high)
            ):
                raise ConfigError(f"effect {self.kind!r}: {key}={value!r} outside [{spec.low}, {spec.high}]")
            full[key] = number
        if self.kind == "command_delay" and float(full["steps"]) != int(float(full["steps"])):
            raise ConfigError(f"effect 'command_delay': steps={full['steps']!r} must be a whole number of steps")
        if "joints" in full:
            match_joints(str(full["joints"]))
        if "legs" in full:
            match_legs(str(full["legs"]))
        if self.kind == "link_mass" and full["link"] not in _LINKS:
            raise ConfigError(f"effect 'link_mass': unknown link {full['link']!r}; known: {', '.join(_LINKS)}")
        object.__setattr__(self, "params", full)

    def number(self, key: str) -> float:
        """Return a numeric parameter."""
        return float(self.params[key])

    def to_json(self) -> dict[str, JSONValue]:
        """Return the metadata record {name, params} of this effect, ``declared`` among the params."""
        params: dict[str, JSONValue] = dict(self.params)
        params["declared"] = self.declared
        return {"name": self.kind, "params": params}


_LINKS = tuple(f"{leg}_{part}" for leg in LEGS for part in ("hip", "thigh", "calf"))


def _globs(text: str) -> list[str]:
    return [g.strip() for g in text.replace("|", "+").split("+") if g.strip()]


def match_joints(pattern: str) -> list[int]:
    """Return the indices (Unitree order) of the joints matching the '+'-joined globs in ``pattern``."""
    globs = _globs(pattern)
    hits = [i for i, j in enumerate(JOINT_NAMES) if any(fnmatch.fnmatchcase(j, g) for g in globs)]
    if not hits:
        raise ConfigError(f"joints={pattern!r} matches no joint; joints are {', '.join(JOINT_NAMES)}")
    return hits


def match_legs(pattern: str) -> list[int]:
    """Return the indices of the legs (FR FL RR RL) matching the '+'-joined globs in ``pattern``."""
    globs = _globs(pattern)
    hits = [i for i, leg in enumerate(LEGS) if any(fnmatch.fnmatchcase(leg, g) for g in globs)]
    if not hits:
        raise ConfigError(f"legs={pattern!r} matches no leg; legs are {', '.join(LEGS)}")
    return hits


def parse_effect(text: str, *, declared: bool = True) -> EffectSpec:
    """Return the effect written as ``kind:key=value,key=value`` (also the CLI's ``--effect`` syntax)."""
    kind, _, rest = text.partition(":")
    kind = kind.strip()
    params: dict[str, ParamValue] = {}
    for item in filter(None, (p.strip() for p in rest.split(","))):
        key, eq, value = item.partition("=")
        if not eq:
            raise ConfigError(f"effect {text!r}: {item!r} is not key=value", parameter="effect")
        params[key.strip()] = value.strip()
    return EffectSpec(kind, params, declared=declared)


def effects_from_toml(items: Sequence[Mapping[str, object]], where: str) -> tuple[EffectSpec, ...]:
    """Return effects from TOML tables ``{kind = ..., declared = ..., <params>...}``."""
    out = []
    for i, item in enumerate(items):
        if not isinstance(item, Mapping) or "kind" not in item:
            raise ConfigError(f"{where}.effects[{i}]: each effect needs a 'kind' ({_known_kinds()})")
        params = {str(k): v for k, v in item.items() if k not in ("kind", "declared")}
        out.append(EffectSpec(str(item["kind"]), params, declared=bool(item.get("declared", True))))  # type: ignore[arg-type]
    return tuple(out)


# --- application ---------------------------------------------------------------------------------------------


@dataclass
class PlantIndex:
    """Where each of our joints, legs and links lives in a compiled MjModel."""

    qadr: np.ndarray  # (12,) qpos address per joint, Unitree order
    dofadr: np.ndarray  # (12,) qvel address per joint
    jnt_id: np.ndarray  # (12,) joint ids
    actuator: np.ndarray  # (12,) actuator id driving each joint
    foot_geom: np.ndarray  # (4,) geom id of each foot
    link_body: dict[str, int]  # link name -> body id
    floor_geom: int


def box_inertia(mass: float, size: Sequence[float]) -> np.ndarray:
    """Return the principal inertia (3,) of a solid box of this mass and full edge lengths."""
    a, b, c = (float(s) for s in size)
    return mass / 12.0 * np.array([b * b + c * c, a * a + c * c, a * a + b * b])


def apply_model_effects(m: mujoco.MjModel, index: PlantIndex, effects: Sequence[EffectSpec], extra_body: int) -> None:
    """Write the model-level effects into ``m`` (in place); ``extra_body`` receives the extra payloads."""
    extra_mass, extra_moment = 0.0, np.zeros(3)
    extra_inertia = np.zeros((3, 3))
    extras: list[tuple[float, np.ndarray, float]] = []
    for e in effects:
        apply = _MODEL_APPLY.get(e.kind)
        if apply is not None:
            apply(m, index, e)
        elif e.kind == "payload" and e.number("mass") > 0:
            pos = np.array([e.number("x"), e.number("y"), e.number("z")])
            extras.append((e.number("mass"), pos, e.number("size")))
            extra_mass += e.number("mass")
            extra_moment += e.number("mass") * pos
    if extra_mass > 0:
        com = extra_moment / extra_mass
        for mass, pos, size in extras:
            d = pos - com
            shift = mass * (d @ d * np.eye(3) - np.outer(d, d))  # parallel axis
            extra_inertia += np.diag(box_inertia(mass, (size, size, size))) + shift
        set_body_inertia(m, extra_body, extra_mass, com - m.body_pos[extra_body], extra_inertia)


def set_body_inertia(m: mujoco.MjModel, body: int, mass: float, ipos: np.ndarray, inertia: np.ndarray) -> None:
    """Set a body's mass, COM (body frame) and full 3x3 inertia about that COM, in place."""
    evals, evecs = np.linalg.eigh(inertia)
    if np.linalg.det(evecs) < 0:
        evecs[:, 0] *= -1
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, evecs.flatten())
    m.body_mass[body] = mass
    m.body_ipos[body] = ipos
    m.body_iquat[body] = quat
    m.body_inertia[body] = np.maximum(evals, 0.0)
    # MuJoCo decides at compile time whether a body's inertial frame equals its body frame and then skips
    # body_ipos/body_iquat; a body compiled massless at its origin would ignore the COM set here.
    m.body_sameframe[body] = 0


FRICTION_SOLREF = (0.002, 1.0)  # the stiffest MuJoCo allows at a 1 ms step (time constant >= 2 steps)
FRICTION_SOLIMP = (0.99, 0.999, 0.001)


def _friction(m: mujoco.MjModel, index: PlantIndex, e: EffectSpec) -> None:
    dofs = index.dofadr[match_joints(str(e.params["joints"]))]
    m.dof_frictionloss[dofs] += e.number("coulomb")
    m.dof_damping[dofs] += e.number("viscous")  # integrated implicitly by MuJoCo's Euler step
    # MuJoCo's frictionloss is a soft constraint; with the default softness (solref 0.02 s, solimp 0.9) a moving
    # joint feels only ~1/3 of the Coulomb torque. Stiffen it so the torque is close to the declared value while
    # the joint slides (a fit of tau_meas - nominal ID on swing legs gives ~0.27 for coulomb=0.3, see tests).
    m.dof_solref[dofs] = FRICTION_SOLREF
    m.dof_solimp[dofs, :3] = FRICTION_SOLIMP


def _spring(m: mujoco.MjModel, index: PlantIndex, e: EffectSpec) -> None:
    sel = match_joints(str(e.params["joints"]))
    m.jnt_stiffness[index.jnt_id[sel]] = e.number("stiffness")
    m.qpos_spring[index.qadr[sel]] = e.number("rest")


def _foot_friction(m: mujoco.MjModel, index: PlantIndex, e: EffectSpec) -> None:
    geoms = index.foot_geom[match_legs(str(e.params["legs"]))]
    _outrank_floor(m, index, geoms)
    m.geom_friction[geoms, 0] = e.number("mu")


def _outrank_floor(m: mujoco.MjModel, index: PlantIndex, geoms: np.ndarray) -> None:
    """Give feet priority over the floor (the contact then takes the feet's friction and softness), copying the
    floor's sliding friction and softness into feet that did not outrank it yet, so one foot effect keeps another's."""
    fresh = geoms[m.geom_priority[geoms] <= m.geom_priority[index.floor_geom]]
    m.geom_friction[fresh, 0] = m.geom_friction[index.floor_geom, 0]
    m.geom_solref[fresh] = m.geom_solref[index.floor_geom]
    m.geom_solimp[fresh] = m.geom_solimp[index.floor_geom]
    m.geom_priority[geoms] = m.geom_priority[index.floor_geom] + 1


def _foot_contact(m: mujoco.MjModel, index: PlantIndex, e: EffectSpec) -> None:
    geoms = index.foot_geom[match_legs(str(e.params["legs"]))]
    _outrank_floor(m, index, geoms)
    m.geom_solref[geoms] = (e.number("timeconst"), e.number("dampratio"))
    m.geom_solimp[geoms, :3] = (e.number("dmin"), e.number("dmax"), e.number("width"))


def _keep_stance_depth(m: mujoco.MjModel, index: PlantIndex, edit: Callable[[], None]) -> None:
    """Run ``edit`` (which moves the soles) and raise the 'stand' keyframe by however much lower the lowest sole
    went, so the plant starts as deep in the floor as the nominal one (not dropped onto, or popped out of, it)."""
    key = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, "stand")

    def lowest_sole() -> float:
        d = mujoco.MjData(m)
        if key >= 0:
            mujoco.mj_resetDataKeyframe(m, d, key)
        mujoco.mj_kinematics(m, d)
        return float(np.min(d.geom_xpos[index.foot_geom, 2] - m.geom_size[index.foot_geom, 0]))

    before = lowest_sole()
    edit()
    if key >= 0:
        m.key_qpos[key, 2] += before - lowest_sole()


def _calf_scale(m: mujoco.MjModel, index: PlantIndex, e: EffectSpec) -> None:
    legs = match_legs(str(e.params["legs"]))
    scale = e.number("scale")

    def edit() -> None:
        for leg in legs:
            calf = index.link_body[f"{LEGS[leg]}_calf"]
            # everything the calf body carries (foot sphere and site, the calf capsule, its COM) stretches along it
            for g in np.flatnonzero(m.geom_bodyid == calf):
                m.geom_pos[g] *= scale
                if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE:
                    m.geom_size[g, 1] *= scale
            m.site_pos[m.site_bodyid == calf] *= scale
            m.body_ipos[calf] *= scale

    _keep_stance_depth(m, index, edit)


def _foot_radius(m: mujoco.MjModel, index: PlantIndex, e: EffectSpec) -> None:
    geoms = index.foot_geom[match_legs(str(e.params["legs"]))]

    def edit() -> None:
        m.geom_size[geoms, 0] = e.number("radius")
        m.geom_rbound[geoms] = e.number("radius")

    _keep_stance_depth(m, index, edit)


def _link_mass(m: mujoco.MjModel, index: PlantIndex, e: EffectSpec) -> None:
    # a point mass at the link's COM: the COM and the inertia about it stay, the mass (and so the first moment about
    # the joint and the inertia about the joint) grows
    m.body_mass[index.link_body[str(e.params["link"])]] += e.number("mass")


_MODEL_APPLY: dict[str, Callable[[mujoco.MjModel, PlantIndex, EffectSpec], None]] = {
    "joint_friction": _friction, "joint_spring": _spring, "foot_friction": _foot_friction, "link_mass": _link_mass,
    "calf_scale": _calf_scale, "foot_radius": _foot_radius, "foot_contact": _foot_contact,
}  # fmt: skip


class MotorModel:
    """The motors between command and joint: delay (control steps), then per-joint scale and bias."""

    def __init__(self, effects: Sequence[EffectSpec]) -> None:
        self.scale = np.ones(len(JOINT_NAMES))
        self.bias = np.zeros(len(JOINT_NAMES))
        self.delay = 0
        for e in effects:
            if e.kind == "motor_scale":
                self.scale[match_joints(str(e.params["joints"]))] *= e.number("scale")
            elif e.kind == "torque_bias":
                self.bias[match_joints(str(e.params["joints"]))] += e.number("bias")
            elif e.kind == "command_delay":
                self.delay += int(e.number("steps"))
        self._buffer = np.zeros((self.delay + 1, len(JOINT_NAMES)))
        self._k = 0

    def reset(self, first_command: np.ndarray) -> None:
        """Fill the delay line with the first command (the motors held it before the run)."""
        self._buffer[:] = first_command
        self._k = 0

    def apply(self, command: np.ndarray) -> np.ndarray:
        """Return the torque the motors produce this step for ``command`` (before the actuator limits)."""
        if self.delay:
            self._buffer[self._k % (self.delay + 1)] = command
            self._k += 1
            command = self._buffer[self._k % (self.delay + 1)]
        out: np.ndarray = self.scale * command + self.bias
        return out


def imu_mount_rotation(effects: Sequence[EffectSpec]) -> np.ndarray | None:
    """Return the rotation (3, 3) from the IMU's frame to the trunk's of the ``imu_mount_tilt`` effects, or None.

    Roll about the trunk's x axis, then pitch about the rolled y axis (``R = R_x(roll) R_y(pitch)``); several tilts
    compose in order. A vector ``v`` in the trunk frame reads ``Rᵀ v`` in the IMU's.
    """
    out: np.ndarray | None = None
    for e in effects:
        if e.kind != "imu_mount_tilt":
            continue
        tilt = mount_rotation(math.radians(e.number("roll")), math.radians(e.number("pitch")))
        out = tilt if out is None else out @ tilt
    return out


def accelerometer_gain(effects: Sequence[EffectSpec]) -> tuple[np.ndarray, np.ndarray] | None:
    """Return the per-axis scale (3,) and offset (3,) of the ``accelerometer_scale`` / ``_bias`` effects, or None.

    The recorded reading is ``scale * f + offset`` in the IMU's frame (after any mounting tilt); several effects of
    one kind compose (scales multiply, offsets add).
    """
    scale, offset, any_effect = np.ones(3), np.zeros(3), False
    for e in effects:
        if e.kind == "accelerometer_scale":
            scale *= [e.number(a) for a in "xyz"]
        elif e.kind == "accelerometer_bias":
            offset += [e.number(a) for a in "xyz"]
        else:
            continue
        any_effect = True
    return (scale, offset) if any_effect else None
