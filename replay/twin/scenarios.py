"""Twin scenarios as plain data: payload conditions, command profiles, sensor noise, realism presets, scenarios.

The paper's protocol (ARCHITECTURE.md, "Paper protocol"): the 3.31 lb (1.50 kg) mounting hardware is always on; the
training payloads are 0, 5 and 10 lb centred; the out-of-distribution ones are 5 and 7.5 lb at F (3 in forward),
L (1.5 in left) and FL (3.5 in forward, 1 in left); we add 10 lb off-centre (at FL). Payload weights are steel
plates (7850 kg/m^3) on a 12 x 10 cm footprint stacked on the mount plate, so their height and inertia follow from
the mass. A scenario is a payload + terrain + command profile + realism preset + extra effects + seed; every part
is looked up by name, and an unknown name raises ConfigError listing the known ones. ``load_scenarios`` reads more
from TOML (``rina-logs twin run --scenarios FILE.toml --scenario NAME``)::

    [scenario.hidden-friction]
    payload = "7.5lb-FL"            # a name from PAYLOADS
    terrain = "gravel"              # concrete | dirt | grass | gravel
    profile = "outdoor"             # a name from PROFILES
    realism = "ideal"               # ideal | realistic
    twin = "go1"                    # go1 (default) | legacy: controller, plant and state-estimate preset
    seed = 4
    declare_payload = false         # leave the payload out of the log's metadata
    payload_events = [{t = 5.0, action = "drop"}]
    [[scenario.hidden-friction.effects]]
    kind = "joint_friction"         # a kind from effects.EFFECT_KINDS, then its parameters
    joints = "FR_*"
    coulomb = 0.3
    declared = false
"""

from __future__ import annotations

import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from rina_logs.errors import ConfigError
from rina_logs.replay.twin.effects import EffectSpec, box_inertia, effects_from_toml
from rina_logs.replay.twin.presets import DEFAULT_PRESET, TWIN_PRESETS
from rina_logs.replay.twin.terrain import TERRAINS, get_terrain

LB = 0.45359237  # kg per pound
INCH = 0.0254  # m per inch
TRUNK_TOP_Z = 0.057  # top face of the trunk box in go1.xml, m above the trunk origin
MOUNT_MASS = 1.50  # kg, the paper's mounting hardware (3.31 lb)
MOUNT_SIZE = (0.20, 0.12, 0.02)  # m, aluminium plate
PLATE_FOOTPRINT = (0.12, 0.10)  # m, steel payload plates
STEEL = 7850.0  # kg/m^3


@dataclass(frozen=True)
class PayloadSpec:
    """A payload condition: the mount (always) plus ``mass_kg`` of plates centred at (x, y) on top of it."""

    label: str
    mass_kg: float = 0.0
    x: float = 0.0
    y: float = 0.0

    def __post_init__(self) -> None:
        if not 0.0 <= self.mass_kg <= 30.0:
            raise ConfigError(f"payload {self.label!r}: mass_kg={self.mass_kg!r} outside [0, 30]")
        if abs(self.x) > 0.3 or abs(self.y) > 0.2:
            raise ConfigError(f"payload {self.label!r}: offset ({self.x}, {self.y}) m is off the trunk")

    def bodies(self) -> list[tuple[float, np.ndarray, tuple[float, float, float]]]:
        """Return (mass, COM in trunk frame, box size) of the mount and, if any, of the plates."""
        mount_z = TRUNK_TOP_Z + MOUNT_SIZE[2] / 2
        out = [(MOUNT_MASS, np.array([0.0, 0.0, mount_z]), MOUNT_SIZE)]
        if self.mass_kg > 0:
            height = self.mass_kg / (STEEL * PLATE_FOOTPRINT[0] * PLATE_FOOTPRINT[1])
            z = TRUNK_TOP_Z + MOUNT_SIZE[2] + height / 2
            out.append((self.mass_kg, np.array([self.x, self.y, z]), (*PLATE_FOOTPRINT, height)))
        return out

    def combined(self, include_plates: bool = True) -> tuple[float, np.ndarray, np.ndarray]:
        """Return total mass, COM (trunk frame) and 3x3 inertia about that COM of mount (+ plates)."""
        parts = self.bodies() if include_plates else self.bodies()[:1]
        mass = float(sum(p[0] for p in parts))
        com = np.sum([p[0] * p[1] for p in parts], axis=0) / mass
        inertia = np.zeros((3, 3))
        for mk, pos, size in parts:
            d = pos - com
            inertia += np.diag(box_inertia(mk, size)) + mk * (d @ d * np.eye(3) - np.outer(d, d))
        return mass, com, inertia


def _payloads() -> dict[str, PayloadSpec]:
    out = {"mount": PayloadSpec("mount")}
    out.update({f"{lb}lb": PayloadSpec(f"{lb}lb", lb * LB) for lb in (0, 5, 10)})
    places = {"F": (3.0 * INCH, 0.0), "L": (0.0, 1.5 * INCH), "FL": (3.5 * INCH, 1.0 * INCH)}
    # 10 lb off-centre: the paper's tests excluded it, as every method failed there (Sec. IV-B); the twin keeps all
    # three places so that its calibration can show how near it comes to that failure
    for lb in (5, 7.5, 10):
        for tag, (x, y) in places.items():
            out[f"{lb}lb-{tag}"] = PayloadSpec(f"{lb}lb-{tag}", lb * LB, x, y)
    return out


PAYLOADS: dict[str, PayloadSpec] = _payloads()


@dataclass(frozen=True)
class CommandProfile:
    """A command profile b_ex(t): held segments (seconds, vx, vy, wz) joined by linear ramps of ``ramp_s``."""

    name: str
    description: str
    segments: tuple[tuple[float, float, float, float], ...]
    ramp_s: float = 0.5

    def __post_init__(self) -> None:
        if not self.segments:
            raise ConfigError(f"profile {self.name!r} has no segments")
        for i, seg in enumerate(self.segments):
            if len(seg) != 4 or seg[0] <= 0:
                raise ConfigError(f"profile {self.name!r}: segment {i} {seg!r} must be (seconds > 0, vx, vy, wz)")
            if abs(seg[1]) > 2.0 or abs(seg[2]) > 1.0 or abs(seg[3]) > 3.0:
                raise ConfigError(f"profile {self.name!r}: segment {i} {seg!r} commands more than the Go1 can do")
        if self.ramp_s < 0:
            raise ConfigError(f"profile {self.name!r}: ramp_s={self.ramp_s!r} must be >= 0")

    @property
    def duration(self) -> float:
        """Return the profile's length in seconds."""
        return float(sum(s[0] for s in self.segments))

    def sample(self, t: np.ndarray) -> np.ndarray:
        """Return b_ex (N, 6) = (vx, vy, vz, wx, wy, wz) at times ``t``; after the end the last value holds."""
        knots_t, knots_v = [0.0], [np.array(self.segments[0][1:])]
        start = 0.0
        for dur, *values in self.segments:
            ramp = min(self.ramp_s, dur / 2)
            knots_t += [start + ramp, start + dur]
            knots_v += [np.array(values), np.array(values)]
            start += dur
        kt, kv = np.asarray(knots_t), np.asarray(knots_v)
        out = np.zeros((len(t), 6))
        for col, k in ((0, 0), (1, 1), (5, 2)):
            out[:, col] = np.interp(t, kt, kv[:, k])
        return out


SETTLE = (0.5, 0.0, 0.0, 0.0)  # every profile starts by standing 0.5 s
PROFILES: dict[str, CommandProfile] = {
    p.name: p
    for p in (
        CommandProfile(
            "indoor",
            "operator mix: forward, backward, lateral, rotation and blends, 63 s",
            (
                SETTLE,
                (8.0, 0.5, 0.0, 0.0),
                (2.0, 0.0, 0.0, 0.0),
                (6.0, -0.3, 0.0, 0.0),
                (6.0, 0.0, 0.3, 0.0),
                (6.0, 0.0, -0.3, 0.0),
                (6.0, 0.0, 0.0, 0.6),
                (6.0, 0.0, 0.0, -0.6),
                (8.0, 0.4, 0.0, 0.4),
                (6.0, 0.3, 0.2, 0.0),
                (6.0, -0.2, 0.0, -0.3),
                (2.5, 0.0, 0.0, 0.0),
            ),
        ),
        CommandProfile("outdoor", "straight line at 0.5 m/s, 17.5 s", (SETTLE, (17.0, 0.5, 0.0, 0.0)), ramp_s=1.0),
        CommandProfile("forward", "0.5 m/s forward, 10 s", (SETTLE, (9.5, 0.5, 0.0, 0.0))),
        CommandProfile("lateral", "0.3 m/s to the left, 10 s", (SETTLE, (9.5, 0.0, 0.3, 0.0))),
        CommandProfile("yaw", "0.6 rad/s turning on the spot, 10 s", (SETTLE, (9.5, 0.0, 0.0, 0.6))),
        CommandProfile("stand", "standing still, 5 s", (SETTLE, (4.5, 0.0, 0.0, 0.0))),
    )
}


@dataclass(frozen=True)
class NoiseSpec:
    """White sensor noise (standard deviations): encoders, joint velocity, torque sensing and the IMU."""

    q: float = 0.0  # rad
    dq: float = 0.0  # rad/s
    tau: float = 0.0  # N*m, on the measured torque only
    gyro: float = 0.0  # rad/s
    acc: float = 0.0  # m/s^2
    quat: float = 0.0  # rad, small rotation of the IMU orientation

    def __post_init__(self) -> None:
        for name in ("q", "dq", "tau", "gyro", "acc", "quat"):
            value = getattr(self, name)
            if not (np.isfinite(value) and 0.0 <= value <= 1.0):
                raise ConfigError(f"noise {name}={value!r} must be in [0, 1]")

    def to_json(self) -> dict[str, float]:
        """Return the noise levels for metadata."""
        return {k: float(getattr(self, k)) for k in ("q", "dq", "tau", "gyro", "acc", "quat")}


@dataclass(frozen=True)
class Realism:
    """A realism preset: sensor noise plus small effects a real robot has and the nominal model lacks."""

    name: str
    description: str
    noise: NoiseSpec = field(default_factory=NoiseSpec)
    effects: tuple[EffectSpec, ...] = ()


REALISM: dict[str, Realism] = {
    "ideal": Realism("ideal", "no noise, no effects besides the declared payload"),
    "realistic": Realism(
        "realistic",
        "encoder/IMU/torque noise, small joint friction, 1-step (2 ms) command delay",
        NoiseSpec(q=2e-4, dq=0.02, tau=0.05, gyro=0.005, acc=0.05, quat=0.002),
        # what a real robot has and nobody writes down: undeclared in the log's metadata
        (
            EffectSpec("joint_friction", {"joints": "*", "coulomb": 0.05, "viscous": 0.01}, declared=False),
            EffectSpec("command_delay", {"steps": 1}, declared=False),
        ),
    ),
}


@dataclass(frozen=True)
class PayloadEvent:
    """At ``t`` seconds the plates are attached (``attach``) or dropped (``drop``); the mount stays."""

    t: float
    action: str

    def __post_init__(self) -> None:
        if self.action not in ("attach", "drop") or self.t < 0:
            raise ConfigError(f"payload event ({self.t!r}, {self.action!r}): need t >= 0 and 'attach' or 'drop'")


def _lookup(kind: str, table: Mapping[str, object], name: str) -> None:
    if name not in table:
        raise ConfigError(f"unknown {kind} {name!r}; known: {', '.join(table)}")


@dataclass(frozen=True)
class Scenario:
    """One twin run: payload, terrain, command profile, realism, extra effects, seed (all by name)."""

    name: str
    payload: str = "mount"
    terrain: str = "concrete"
    profile: str = "indoor"
    realism: str = "ideal"
    effects: tuple[EffectSpec, ...] = ()
    seed: int = 0
    declare_payload: bool = True
    payload_events: tuple[PayloadEvent, ...] = ()
    description: str = ""
    twin: str = DEFAULT_PRESET  # controller + plant + state-estimate preset (rina_logs.replay.twin.presets)

    def __post_init__(self) -> None:
        _lookup("payload", PAYLOADS, self.payload)
        get_terrain(self.terrain)
        _lookup("profile", PROFILES, self.profile)
        _lookup("realism preset", REALISM, self.realism)
        _lookup("twin preset", TWIN_PRESETS, self.twin)
        if not isinstance(self.seed, int) or self.seed < 0:
            raise ConfigError(f"scenario {self.name!r}: seed={self.seed!r} must be a non-negative integer")

    @property
    def payload_spec(self) -> PayloadSpec:
        """Return the payload condition."""
        return PAYLOADS[self.payload]

    @property
    def command_profile(self) -> CommandProfile:
        """Return the command profile."""
        return PROFILES[self.profile]

    @property
    def noise(self) -> NoiseSpec:
        """Return the sensor noise of the realism preset."""
        return REALISM[self.realism].noise

    def all_effects(self) -> tuple[EffectSpec, ...]:
        """Return the realism preset's effects followed by the scenario's own."""
        return REALISM[self.realism].effects + self.effects

    def with_overrides(self, **changes: object) -> Scenario:
        """Return a copy with some fields changed (validated again)."""
        return replace(self, **changes)  # type: ignore[arg-type]


def _builtin() -> dict[str, Scenario]:
    out: dict[str, Scenario] = {}
    for name, p in PAYLOADS.items():
        out[name] = Scenario(name, payload=name, description=f"{p.label} on concrete, indoor operator mix")
    out["realistic"] = Scenario("realistic", realism="realistic", description="mount only with noise, friction, delay")
    out["outdoor"] = Scenario("outdoor", profile="outdoor", description="mount only, straight line on concrete")
    for terrain in TERRAINS:
        out[f"outdoor-{terrain}"] = Scenario(
            f"outdoor-{terrain}",
            terrain=terrain,
            profile="outdoor",
            description=f"mount only, straight line on {terrain}",
        )
    out["10lb-drop"] = Scenario(
        "10lb-drop",
        payload="10lb",
        payload_events=(PayloadEvent(30.0, "drop"),),
        description="10 lb centred, dropped at t = 30 s",
    )
    return out


SCENARIOS: dict[str, Scenario] = _builtin()


def get_scenario(name: str, extra: Mapping[str, Scenario] | None = None) -> Scenario:
    """Return the scenario called ``name`` (built in or from ``extra``); an unknown name lists the known ones."""
    table = {**SCENARIOS, **(extra or {})}
    if name not in table:
        raise ConfigError(f"unknown scenario {name!r}; known: {', '.join(table)}")
    return table[name]


_TOML_KEYS = {"payload", "terrain", "profile", "realism", "effects", "seed", "declare_payload", "payload_events",
              "description", "twin"}  # fmt: skip


def load_scenarios(path: str | Path) -> dict[str, Scenario]:
    """Return the scenarios of a TOML file with tables ``[scenario.NAME]`` (keys as Scenario's fields)."""
    p = Path(path)
    try:
        raw = tomllib.loads(p.read_text())
    except (OSError, tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise ConfigError(f"cannot read scenario TOML: {err}", path=p) from err
    tables = raw.get("scenario")
    if not isinstance(tables, dict) or not tables:
        raise ConfigError("no [scenario.NAME] tables", path=p)
    out: dict[str, Scenario] = {}
    for name, t in tables.items():
        where = f"scenario.{name}"
        unknown = sorted(set(t) - _TOML_KEYS)
        if unknown:
            raise ConfigError(f"{where}: unknown key(s) {unknown}; known: {sorted(_TOML_KEYS)}", path=p)
        try:
            events = tuple(PayloadEvent(float(e["t"]), str(e["action"])) for e in t.get("payload_events", []))
            kwargs = {k: v for k, v in t.items() if k not in ("effects", "payload_events")}
            out[name] = Scenario(
                name, effects=effects_from_toml(t.get("effects", []), where), payload_events=events, **kwargs
            )
        except ConfigError as err:
            raise ConfigError(f"{where}: {err.detail}", path=p) from err
        except (KeyError, TypeError, ValueError) as err:
            raise ConfigError(f"{where}: {err}", path=p) from err
    return out
