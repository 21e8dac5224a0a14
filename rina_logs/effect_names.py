"""The names of physical effects: one table for the twin (what it injects) and diagnose (what it fits).

A log's ground truth (the twin's metadata), ``twin run --effect``, twin presets and scenarios, ``diagnose
--effects`` and a diagnosis's results all use these names, so that the effect a twin log hides and the effect
diagnose finds in it are called the same. The names are diagnose's (what the residual shows: ``joint_friction``,
``command_delay``); the twin's earlier short names still work, with a :class:`DeprecationWarning`.

Each registry (``replay/twin/effects.py``, ``rina_logs/diagnose/effects.py``, ``rina_logs/diagnose/kinematic.py``)
checks at import that it implements exactly the names this table gives it (:func:`check_registry`).
"""

from __future__ import annotations

import warnings
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Literal

from rina_logs.errors import ConfigError

Tool = Literal["twin", "diagnose"]
Fit = Literal["", "dynamic", "kinematic"]


@dataclass(frozen=True)
class EffectName:
    """One effect name: what it is, which tool knows it, and the names it had before."""

    name: str
    summary: str
    twin: bool  # `twin run --effect` can inject it
    diagnose: Fit  # how `diagnose` fits it: from the torque residual, from leg odometry and the IMU, or not at all
    old_names: tuple[str, ...] = ()


TABLE: tuple[EffectName, ...] = (  # name, summary, twin, diagnose, old names
    EffectName("payload", "extra point payload on the trunk", True, "dynamic"),
    EffectName("payload_rigid", "rigid payload on the trunk (mass, COM, inertia)", False, "dynamic"),
    EffectName("joint_friction", "Coulomb + viscous joint friction", True, "dynamic", ("friction",)),
    EffectName("joint_spring", "joint spring about a rest angle", True, "dynamic", ("spring",)),
    EffectName("command_delay", "the motors apply an older command", True, "dynamic", ("delay",)),
    EffectName("motor_scale", "motor torque scale", True, "dynamic"),
    EffectName("torque_bias", "constant motor torque offset", True, "dynamic"),
    EffectName("link_mass", "extra mass on a leg link", True, "dynamic"),
    EffectName("foot_friction", "foot-ground friction coefficient", True, ""),
    EffectName("foot_contact", "foot-ground contact softness", True, ""),
    EffectName("foot_radius", "foot sphere radius", True, "kinematic"),
    EffectName("calf_scale", "calf length scale", True, ""),
    EffectName("joint_armature", "reflected rotor inertia of the geared joint motors", False, ""),
    EffectName("leg_odometry_scale", "leg odometry reads long or short", False, "kinematic"),
    EffectName("accelerometer_bias", "constant accelerometer offset", True, "kinematic"),
    EffectName("accelerometer_scale", "accelerometer gain per axis (z: from gravity)", True, "kinematic"),
    EffectName("imu_mount_tilt", "IMU frame tilted against the trunk (roll, pitch)", True, "kinematic"),
)  # fmt: skip
EFFECT_NAMES: dict[str, EffectName] = {e.name: e for e in TABLE}
OLD_NAMES: dict[str, str] = {old: e.name for e in TABLE for old in e.old_names}


def names_for(tool: Tool, fit: Fit = "") -> tuple[str, ...]:
    """Return the names ``tool`` knows (for diagnose, only those it fits by ``fit`` when given), in table order."""
    return tuple(e.name for e in TABLE if getattr(e, tool) and (not fit or e.diagnose == fit))


def effect_name(name: str, tool: Tool, fit: Fit = "", *, stacklevel: int = 2) -> str:
    """Return the canonical name of effect ``name`` for ``tool`` (and ``fit``); an old name warns (DeprecationWarning).

    Raises :class:`ConfigError` listing the names :func:`names_for` ``(tool, fit)`` gives when ``name`` is none.
    """
    new = OLD_NAMES.get(name)
    if new is not None:
        warnings.warn(f"effect name {name!r} is deprecated: use {new!r}", DeprecationWarning, stacklevel=stacklevel + 1)
        name = new
    known = names_for(tool, fit)
    if name not in known:
        raise ConfigError(f"unknown effect {name!r}; known: {', '.join(known)}")
    return name


def canonical(name: str) -> str:
    """Return ``name`` with an old effect name replaced by its new one, silently (for reading recorded logs)."""
    return OLD_NAMES.get(name, name)


def check_registry(names: Iterable[str], where: str, tool: Tool, fit: Fit = "") -> None:
    """Raise RuntimeError unless ``names`` (a registry's keys) are exactly :func:`names_for` ``(tool, fit)``.

    A registry that adds or renames an effect without this table fails at import, not in a user's run.
    """
    have, want = set(names), set(names_for(tool, fit))
    if have != want:
        raise RuntimeError(
            f"{where}: effect names differ from rina_logs.effect_names ({tool} {fit}): "
            f"not in the table {sorted(have - want)}, missing {sorted(want - have)}"
        )
