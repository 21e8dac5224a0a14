"""The registry of physical effects the nominal model may lack, each a regressor linear in its coefficients.

An effect adds the generalized force ``e = −Φ θ`` to the model side of ``M v̇ + h = Sᵀ τ + J_cᵀ f``, so the
contact-free residual of the nominal model is ``r = P Φ θ`` (see :mod:`rina_logs.diagnose.regressors`).
Each :class:`Effect` says how to build Φ, how to turn the coefficients θ into physical parameters, what is
physically plausible, which torque it adds at the motors (for the compensator) and how to write it into an
MJCF. Adding an effect means adding one entry to :data:`EFFECTS`.
"""

from __future__ import annotations

import dataclasses
import xml.etree.ElementTree as ET
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from rina_logs.diagnose.regressors import DynamicsTerms
from rina_logs.effect_names import check_registry, effect_name
from rina_logs.robots import mjcf
from rina_logs.run import JOINT_NAMES, LEGS, model_joint_name

FloatArray = npt.NDArray[np.float64]
JOINT_TYPES: tuple[str, ...] = ("hip", "thigh", "calf")
#: Coulomb friction is fitted as c·tanh(dq / v_c): real joints (and MuJoCo's soft frictionloss constraint) reach
#: their full dry friction only above some speed. v_c is searched on this grid like a delay.
COULOMB_VELOCITIES_RAD_S: tuple[float, ...] = (0.02, 0.1, 0.3)
COULOMB_SMOOTHING_RAD_S = COULOMB_VELOCITIES_RAD_S[0]  # the synthetic plant's law
MAX_DELAY_S = 0.02  # command delays searched up to 20 ms


@dataclass(frozen=True)
class Candidate:
    """One concrete instance of an effect: where it acts and, for a searched effect, the searched value."""

    effect: str
    target: str  # e.g. "FR_hip", "FR leg", "calf joints", "trunk", "FR_calf link"
    joints: tuple[int, ...]  # our joint indices it acts on (for a link: the joint that moves it)
    option: float = 0.0  # the searched scalar (command delay in s); 0 when the effect is linear
    at: tuple[float, ...] = ()  # linearization point of a nonlinear part (a point payload's COM), () = none

    @property
    def label(self) -> str:
        """Return a short name such as ``joint_friction[FR leg]``."""
        return f"{self.effect}[{self.target}]"


Physical = dict[str, FloatArray]  # parameter name -> values (one per bootstrap sample, or one)
TorqueModel = Callable[[Mapping[str, float], Candidate, FloatArray, FloatArray, FloatArray], FloatArray]


@dataclass(frozen=True)
class Effect:
    """A registry entry: what the effect is, its regressor, its parameters and how it enters the model."""

    name: str
    description: str
    parameters: tuple[tuple[str, str], ...]  # (physical parameter, unit)
    n_coefficients: int
    candidates: Callable[[float], list[Candidate]]  # sample period -> candidates
    regressor: Callable[[DynamicsTerms, Candidate], FloatArray]  # Φ (N, nv, n_coefficients)
    physical: Callable[[FloatArray, Candidate], Physical]  # θ (B, n_coefficients) -> parameters
    implausible: Callable[[Mapping[str, float]], str | None]  # reason, or None when plausible
    write_mjcf: Callable[[ET.Element, Candidate, Mapping[str, float]], str]  # edits the tree, returns what it did
    exclusive: str  # candidates of one exclusive group conflict when their joints overlap
    motor_torque: TorqueModel | None = None
    """Torque (N, 12) the effect adds at the joints given (params, candidate, q, dq, τ_cmd); None: inertial."""
    fixed: tuple[float, ...] = ()
    """Fixed values of the coefficients of a searched effect (its parameter is the searched value); () = fitted."""


# --- joint sets ------------------------------------------------------------------------------------------


def _per_joint(effect: str) -> list[Candidate]:
    return [Candidate(effect, j, (i,)) for i, j in enumerate(JOINT_NAMES)]


def _joint_groups(effect: str) -> list[Candidate]:
    out = _per_joint(effect)
    out += [
        Candidate(effect, f"{leg} leg", tuple(i for i, j in enumerate(JOINT_NAMES) if j.startswith(leg)))
        for leg in LEGS
    ]
    out += [
        Candidate(effect, f"{kind} joints", tuple(i for i, j in enumerate(JOINT_NAMES) if j.endswith(kind)))
        for kind in JOINT_TYPES
    ]
    out.append(Candidate(effect, "all joints", tuple(range(len(JOINT_NAMES)))))
    return out


def _on_joints(terms: DynamicsTerms, cand: Candidate, per_joint: FloatArray) -> FloatArray:
    """Return Sᵀ applied to a per-joint signal (N, 12) restricted to the candidate's joints, as (N, nv, 1)."""
    mask = np.zeros(per_joint.shape[1])
    mask[list(cand.joints)] = 1.0
    return terms.joint_torques(per_joint * mask)[..., None]


def _each_joint(terms: DynamicsTerms, cand: Candidate, per_joint: FloatArray) -> FloatArray:
    """Return one column per candidate joint (N, nv, len(joints)): Sᵀ of that joint's signal alone."""
    cols = []
    for j in cand.joints:
        sig = np.zeros_like(per_joint)
        sig[:, j] = per_joint[:, j]
        cols.append(terms.joint_torques(sig))
    return np.stack(cols, axis=-1)


def _joint_mask(cand: Candidate, values: FloatArray) -> FloatArray:
    out = np.zeros((values.shape[0], len(JOINT_NAMES)))
    out[:, list(cand.joints)] = values
    return out


def _ok(values: Mapping[str, float], rules: Sequence[tuple[str, float, float]]) -> str | None:
    for key, low, high in rules:
        v = float(values[key])
        if not low <= v <= high:
            return f"{key} = {v:.4g} outside the plausible range [{low:g}, {high:g}]"
    return None


# --- inertial effects ------------------------------------------------------------------------------------


def point_mass_inertia_jacobian(com: FloatArray) -> FloatArray:
    """Return J (6, 4): a point mass's inertia about the origin (Pinocchio order) ≈ J (m, m·c) near COM ``com``.

    The inertia m (|c|² I − c cᵀ) is homogeneous of degree one in (m, m·c), so J θ is exact at c = ``com``.
    """
    x, y, z = (float(v) for v in com)
    quad = np.array([y * y + z * z, -x * y, x * x + z * z, -x * z, -y * z, x * x + y * y])
    grad = np.array([[0, 2 * y, 2 * z], [-y, -x, 0], [2 * x, 0, 2 * z], [-z, 0, -x], [0, -z, -y], [2 * x, 2 * y, 0]])
    return np.hstack([-quad[:, None], grad])


def _payload_regressor(terms: DynamicsTerms, cand: Candidate) -> FloatArray:
    phi = -terms.regressor_trunk[:, :, :4]
    if cand.at:  # the point mass's own inertia about the trunk origin, linearized at the last COM found
        phi = phi - terms.regressor_trunk[:, :, 4:10] @ point_mass_inertia_jacobian(np.asarray(cand.at))
    return phi


def _mass_physical(theta: FloatArray, cand: Candidate) -> Physical:
    m = theta[:, 0]
    safe = np.where(np.abs(m) > 1e-9, m, np.nan)
    return {"mass": m, "com_x": theta[:, 1] / safe, "com_y": theta[:, 2] / safe, "com_z": theta[:, 3] / safe}


def _payload_plausible(p: Mapping[str, float]) -> str | None:
    return _ok(p, [("mass", 0.05, 40.0), ("com_x", -0.5, 0.5), ("com_y", -0.3, 0.3), ("com_z", -0.3, 0.5)])


def _payload_mjcf(root: ET.Element, cand: Candidate, p: Mapping[str, float]) -> str:
    com = (p["com_x"], p["com_y"], p["com_z"])
    mjcf.add_point_mass(root, "trunk", "diagnosed_payload", p["mass"], com)
    return f"body 'diagnosed_payload' on the trunk: {p['mass']:.3f} kg at ({com[0]:.3f}, {com[1]:.3f}, {com[2]:.3f}) m"


def _rigid_regressor(terms: DynamicsTerms, cand: Candidate) -> FloatArray:
    return -terms.regressor_trunk


_INERTIA_KEYS = ("ixx", "iyy", "izz", "ixy", "ixz", "iyz")


def _rigid_physical(theta: FloatArray, cand: Candidate) -> Physical:
    out = _mass_physical(theta[:, :4], cand)
    m = theta[:, 0]
    c = np.stack([out["com_x"], out["com_y"], out["com_z"]], axis=1)
    # Pinocchio's dynamic parameters hold the inertia about the trunk origin: move it to the COM
    xx, xy, yy, xz, yz, zz = (theta[:, k] for k in range(4, 10))
    shift = m[:, None, None] * (np.einsum("ni,ni->n", c, c)[:, None, None] * np.eye(3) - np.einsum("ni,nj->nij", c, c))
    i_com = np.stack([np.stack([xx, xy, xz], -1), np.stack([xy, yy, yz], -1), np.stack([xz, yz, zz], -1)], 1) - shift
    out.update(
        ixx=i_com[:, 0, 0],
        iyy=i_com[:, 1, 1],
        izz=i_com[:, 2, 2],
        ixy=i_com[:, 0, 1],
        ixz=i_com[:, 0, 2],
        iyz=i_com[:, 1, 2],
    )
    return out


def inertia_matrix(p: Mapping[str, float]) -> FloatArray:
    """Return the 3x3 inertia about the COM of a rigid payload's parameters."""
    return np.array([[p["ixx"], p["ixy"], p["ixz"]], [p["ixy"], p["iyy"], p["iyz"]], [p["ixz"], p["iyz"], p["izz"]]])


def _rigid_plausible(p: Mapping[str, float]) -> str | None:
    reason = _payload_plausible(p)
    if reason is not None:
        return reason
    eig = np.linalg.eigvalsh(inertia_matrix(p))
    if eig[0] < 0 or eig[2] > 2.0 or eig[2] > eig[0] + eig[1] + 1e-9:
        return f"inertia about the COM (eigenvalues {np.round(eig, 5).tolist()} kg*m^2) is not physically consistent"
    return None


def _rigid_mjcf(root: ET.Element, cand: Candidate, p: Mapping[str, float]) -> str:
    com = (p["com_x"], p["com_y"], p["com_z"])
    i = inertia_matrix(p)
    mjcf.add_rigid_body(root, "trunk", "diagnosed_payload", p["mass"], com, i.tolist())
    return (
        f"body 'diagnosed_payload' on the trunk: {p['mass']:.3f} kg at "
        f"({com[0]:.3f}, {com[1]:.3f}, {com[2]:.3f}) m, "
        f"inertia diag ({i[0, 0]:.4g}, {i[1, 1]:.4g}, {i[2, 2]:.4g}) kg*m^2"
    )


def _link_candidates(dt: float) -> list[Candidate]:
    return [Candidate("link_mass", f"{j} link", (i,)) for i, j in enumerate(JOINT_NAMES)]


def _link_regressor(terms: DynamicsTerms, cand: Candidate) -> FloatArray:
    return -terms.regressor_links[:, :, cand.joints[0], :]


def _link_plausible(p: Mapping[str, float]) -> str | None:
    return _ok(p, [("mass", 0.02, 10.0), ("com_x", -0.3, 0.3), ("com_y", -0.3, 0.3), ("com_z", -0.35, 0.3)])


def _link_mjcf(root: ET.Element, cand: Candidate, p: Mapping[str, float]) -> str:
    link = JOINT_NAMES[cand.joints[0]]
    com = (p["com_x"], p["com_y"], p["com_z"])
    mjcf.add_point_mass(root, link, f"diagnosed_mass_{link}", p["mass"], com)
    return f"body 'diagnosed_mass_{link}' on {link}: {p['mass']:.3f} kg at ({com[0]:.3f}, {com[1]:.3f}, {com[2]:.3f}) m"


# --- joint-torque effects --------------------------------------------------------------------------------


def _friction_candidates(dt: float) -> list[Candidate]:
    return [dataclasses.replace(c, option=v) for c in _joint_groups("joint_friction") for v in COULOMB_VELOCITIES_RAD_S]


def _friction_regressor(terms: DynamicsTerms, cand: Candidate) -> FloatArray:
    dq = terms.motion.dq
    return -np.concatenate([_on_joints(terms, cand, dq), _on_joints(terms, cand, np.tanh(dq / cand.option))], axis=-1)


def _friction_physical(theta: FloatArray, cand: Candidate) -> Physical:
    return {"viscous": theta[:, 0], "coulomb": theta[:, 1], "coulomb_velocity": np.full(len(theta), cand.option)}


def _friction_plausible(p: Mapping[str, float]) -> str | None:
    return _ok(p, [("viscous", 0.0, 20.0), ("coulomb", 0.0, 20.0)])


def _friction_mjcf(root: ET.Element, cand: Candidate, p: Mapping[str, float]) -> str:
    for j in cand.joints:
        mjcf.add_to_joint(root, model_joint_name(JOINT_NAMES[j]), "damping", p["viscous"])
        mjcf.add_to_joint(root, model_joint_name(JOINT_NAMES[j]), "frictionloss", p["coulomb"])
    return f"damping += {p['viscous']:.4g}, frictionloss += {p['coulomb']:.4g} on {cand.target}"


def _friction_torque(
    p: Mapping[str, float], cand: Candidate, q: FloatArray, dq: FloatArray, tau: FloatArray
) -> FloatArray:
    f = p["viscous"] * dq + p["coulomb"] * np.tanh(dq / p["coulomb_velocity"])
    return -_joint_mask(cand, f[:, list(cand.joints)])


def _scale_regressor(terms: DynamicsTerms, cand: Candidate) -> FloatArray:
    return _on_joints(terms, cand, terms.applied_tau_cmd())


def _scale_physical(theta: FloatArray, cand: Candidate) -> Physical:
    return {"scale": 1.0 + theta[:, 0]}


def _scale_plausible(p: Mapping[str, float]) -> str | None:
    return _ok(p, [("scale", 0.2, 3.0)])


def _scale_mjcf(root: ET.Element, cand: Candidate, p: Mapping[str, float]) -> str:
    for j in cand.joints:
        mjcf.scale_motor(root, model_joint_name(JOINT_NAMES[j]), p["scale"])
    return f"motor gear x {p['scale']:.4g} on {cand.target}"


def _scale_torque(
    p: Mapping[str, float], cand: Candidate, q: FloatArray, dq: FloatArray, tau: FloatArray
) -> FloatArray:
    return _joint_mask(cand, (p["scale"] - 1.0) * tau[:, list(cand.joints)])


def _bias_regressor(terms: DynamicsTerms, cand: Candidate) -> FloatArray:
    return _on_joints(terms, cand, np.ones_like(terms.motion.q))


def _bias_physical(theta: FloatArray, cand: Candidate) -> Physical:
    return {"bias": theta[:, 0]}


def _bias_plausible(p: Mapping[str, float]) -> str | None:
    return _ok(p, [("bias", -20.0, 20.0)])


def _bias_mjcf(root: ET.Element, cand: Candidate, p: Mapping[str, float]) -> str:
    return f"torque bias {p['bias']:.4g} N*m on {cand.target}: MJCF has no motor offset, kept in the params JSON"


def _bias_torque(p: Mapping[str, float], cand: Candidate, q: FloatArray, dq: FloatArray, tau: FloatArray) -> FloatArray:
    return _joint_mask(cand, np.full((len(q), len(cand.joints)), p["bias"]))


def _spring_regressor(terms: DynamicsTerms, cand: Candidate) -> FloatArray:
    q = terms.motion.q
    return np.concatenate([-_on_joints(terms, cand, q), _on_joints(terms, cand, np.ones_like(q))], axis=-1)


def _spring_physical(theta: FloatArray, cand: Candidate) -> Physical:
    k = theta[:, 0]
    return {"stiffness": k, "rest": theta[:, 1] / np.where(np.abs(k) > 1e-9, k, np.nan)}


def _spring_plausible(p: Mapping[str, float]) -> str | None:
    return _ok(p, [("stiffness", 0.05, 500.0), ("rest", -2 * np.pi, 2 * np.pi)])


def _spring_mjcf(root: ET.Element, cand: Candidate, p: Mapping[str, float]) -> str:
    for j in cand.joints:
        mjcf.add_to_joint(root, model_joint_name(JOINT_NAMES[j]), "stiffness", p["stiffness"])
        mjcf.set_joint(root, model_joint_name(JOINT_NAMES[j]), "springref", p["rest"])
    return f"stiffness {p['stiffness']:.4g} N*m/rad about {p['rest']:.4g} rad on {cand.target}"


def _spring_torque(
    p: Mapping[str, float], cand: Candidate, q: FloatArray, dq: FloatArray, tau: FloatArray
) -> FloatArray:
    return _joint_mask(cand, -p["stiffness"] * (q[:, list(cand.joints)] - p["rest"]))


def _delay_candidates(dt: float) -> list[Candidate]:
    step = dt / 2.0  # finer than half a sample is left to the parabolic refinement of the fit
    grid = np.arange(1, int(MAX_DELAY_S / step) + 1) * step
    return [Candidate("command_delay", "all motors", tuple(range(len(JOINT_NAMES))), float(d)) for d in grid]


def _delay_regressor(terms: DynamicsTerms, cand: Candidate) -> FloatArray:
    shifted = terms.delayed_tau_cmd(cand.option) - terms.applied_tau_cmd()
    return _on_joints(terms, cand, shifted)


def _delay_physical(theta: FloatArray, cand: Candidate) -> Physical:
    return {"delay_ms": np.full(len(theta), cand.option * 1e3)}


def _delay_plausible(p: Mapping[str, float]) -> str | None:
    return _ok(p, [("delay_ms", 0.0, MAX_DELAY_S * 1e3)])


def _delay_mjcf(root: ET.Element, cand: Candidate, p: Mapping[str, float]) -> str:
    return f"command delay {p['delay_ms']:.3g} ms: MJCF has no actuator delay, kept in the params JSON"


EFFECTS: dict[str, Effect] = {
    e.name: e
    for e in (
        Effect(
            "payload",
            "unmodelled point payload on the trunk: mass and centre of mass (trunk frame)",
            (("mass", "kg"), ("com_x", "m"), ("com_y", "m"), ("com_z", "m")),
            4,
            lambda dt: [Candidate("payload", "trunk", ())],
            _payload_regressor,
            _mass_physical,
            _payload_plausible,
            _payload_mjcf,
            "trunk_inertia",
        ),
        Effect(
            "payload_rigid",
            "unmodelled rigid payload on the trunk: mass, centre of mass and inertia about it",
            (("mass", "kg"), ("com_x", "m"), ("com_y", "m"), ("com_z", "m"), *((k, "kg*m^2") for k in _INERTIA_KEYS)),
            10,
            lambda dt: [Candidate("payload_rigid", "trunk", ())],
            _rigid_regressor,
            _rigid_physical,
            _rigid_plausible,
            _rigid_mjcf,
            "trunk_inertia",
        ),
        Effect(
            "joint_friction",
            "viscous + Coulomb joint friction, per joint, per leg, per joint type or all",
            (("viscous", "N*m*s/rad"), ("coulomb", "N*m"), ("coulomb_velocity", "rad/s")),
            2,
            _friction_candidates,
            _friction_regressor,
            _friction_physical,
            _friction_plausible,
            _friction_mjcf,
            "joint_friction",
            _friction_torque,
        ),
        Effect(
            "motor_scale",
            "motor torque scale per joint (weak or strong motor): applied = scale x command",
            (("scale", "1"),),
            1,
            lambda dt: _per_joint("motor_scale"),
            _scale_regressor,
            _scale_physical,
            _scale_plausible,
            _scale_mjcf,
            "motor_scale",
            _scale_torque,
        ),
        Effect(
            "torque_bias",
            "constant torque offset per joint",
            (("bias", "N*m"),),
            1,
            lambda dt: _per_joint("torque_bias"),
            _bias_regressor,
            _bias_physical,
            _bias_plausible,
            _bias_mjcf,
            "joint_offset",
            _bias_torque,
        ),
        Effect(
            "joint_spring",
            "joint spring about a rest angle, per joint",
            (("stiffness", "N*m/rad"), ("rest", "rad")),
            2,
            lambda dt: _per_joint("joint_spring"),
            _spring_regressor,
            _spring_physical,
            _spring_plausible,
            _spring_mjcf,
            "joint_offset",
            _spring_torque,
        ),
        Effect(
            "command_delay",
            "the motors apply the command of `delay` ago (searched on a grid of dt/2, refined)",
            (("delay_ms", "ms"),),
            1,
            _delay_candidates,
            _delay_regressor,
            _delay_physical,
            _delay_plausible,
            _delay_mjcf,
            "command_delay",
            fixed=(1.0,),
        ),
        Effect(
            "link_mass",
            "extra mass on one leg link: mass and its position in the link frame",
            (("mass", "kg"), ("com_x", "m"), ("com_y", "m"), ("com_z", "m")),
            4,
            _link_candidates,
            _link_regressor,
            _mass_physical,
            _link_plausible,
            _link_mjcf,
            "link_mass",
        ),
    )
}


check_registry(EFFECTS, "rina_logs.diagnose.effects", "diagnose", "dynamic")


def get_effect(name: str) -> Effect:
    """Return the registry entry ``name`` (an old name warns) or raise ConfigError listing the known effects."""
    return EFFECTS[effect_name(name, "diagnose", "dynamic", stacklevel=3)]


def conflicts(a: Candidate, b: Candidate) -> bool:
    """Return whether two candidates cannot be fitted together (same exclusive group, overlapping joints)."""
    ea, eb = EFFECTS[a.effect], EFFECTS[b.effect]
    if ea.exclusive != eb.exclusive:
        return False
    return not a.joints or not b.joints or bool(set(a.joints) & set(b.joints)) or a.effect == "command_delay"


def candidate_key(c: Candidate) -> tuple[str, str]:
    """Return what identifies a candidate apart from its searched value (all delays share one key)."""
    return (c.effect, c.target)
