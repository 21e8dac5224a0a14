"""Write the found effects into the robot model (augmented MJCF + parameters JSON) and re-run dynamics with it.

Inertial effects (payload, link mass) and joint friction, springs and motor gears go into the MJCF; what an
MJCF cannot hold (torque bias, command delay, the speed at which Coulomb friction saturates) is in the JSON, which
is also what the ``physics:PARAMS.json`` compensator reads. :func:`augmented_residual` loads the written
MJCF back through Pinocchio and recomputes ``r`` with the JSON's motor-side effects applied, so the
"after" numbers come from the written model, not from the fit's own prediction.
"""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from rina_logs.diagnose.effects import EFFECTS, Candidate
from rina_logs.diagnose.fit import FoundEffect
from rina_logs.diagnose.motion import Motion
from rina_logs.diagnose.regressors import DynamicsTerms, compute_terms, with_declared_payload
from rina_logs.errors import ConfigError
from rina_logs.files import atomic_write_bytes, sha256_file
from rina_logs.robots import mjcf
from rina_logs.robots.model import RobotModel, load_robot
from rina_logs.run import JOINT_NAMES, PayloadInfo

FloatArray = npt.NDArray[np.float64]
PARAMS_SCHEMA = "rina_logs.diagnose.params/1"


@dataclass
class ModelEffect:
    """One effect as the params JSON stores it (what the compensator and the augmented dynamics apply)."""

    candidate: Candidate
    params: dict[str, float]
    stderr: dict[str, float]
    coefficients: list[float]

    def to_json(self) -> dict[str, Any]:
        """Return the JSON record of this effect."""
        c = self.candidate
        return {
            "effect": c.effect,
            "target": c.target,
            "joints": [JOINT_NAMES[j] for j in c.joints],
            "option": c.option,
            "at": list(c.at),
            "params": self.params,
            "stderr": self.stderr,
            "coefficients": self.coefficients,
        }

    @classmethod
    def from_json(cls, raw: Any, where: str) -> ModelEffect:
        """Parse one JSON record; errors name the record and the field."""
        try:
            name = str(raw["effect"])
            if name not in EFFECTS:
                raise ConfigError(f"{where}: unknown effect {name!r}; known: {', '.join(EFFECTS)}")
            joints = tuple(JOINT_NAMES.index(j) for j in raw["joints"])
            cand = Candidate(
                name,
                str(raw["target"]),
                joints,
                float(raw.get("option", 0.0)),
                tuple(float(x) for x in raw.get("at", ())),
            )
            params = {str(k): float(v) for k, v in raw["params"].items()}
            missing = [p for p, _ in EFFECTS[name].parameters if p not in params]
            if missing:
                raise ConfigError(f"{where}: effect {name!r} lacks parameter(s) {missing}")
            return cls(
                cand,
                params,
                {str(k): float(v) for k, v in raw.get("stderr", {}).items()},
                [float(x) for x in raw.get("coefficients", [])],
            )
        except (KeyError, TypeError, ValueError) as err:
            raise ConfigError(f"{where}: malformed effect record ({err!r})") from err


def model_effects(found: list[FoundEffect]) -> list[ModelEffect]:
    """Return the found effects as ModelEffects."""
    return [ModelEffect(f.candidate, dict(f.params), dict(f.stderr), list(f.coefficients)) for f in found]


def augmented_tree(base_model: Path, effects: list[ModelEffect]) -> tuple[ET.Element, list[str]]:
    """Return the MJCF tree of ``base_model`` with the effects written in, and one line per edit."""
    root = mjcf.parse_mjcf(base_model)
    notes = [EFFECTS[e.candidate.effect].write_mjcf(root, e.candidate, e.params) for e in effects]
    return root, notes


def params_document(
    effects: list[ModelEffect], *, base_model: Path, augmented_model: str, command_shift_s: float, payload: PayloadInfo
) -> dict[str, Any]:
    """Return the params JSON document (read back by :func:`load_params`)."""
    return {
        "schema": PARAMS_SCHEMA, "base_model": str(base_model), "base_model_sha256": sha256_file(base_model),
        "augmented_model": augmented_model, "command_shift_s": command_shift_s,
        "declared_payload": {"label": payload.label, "mass_kg": payload.mass_kg, "offset_m": payload.offset_m},
        "effects": [e.to_json() for e in effects],
    }  # fmt: skip


def write_augmented(
    out_dir: Path,
    effects: list[ModelEffect],
    *,
    base_model: Path,
    command_shift_s: float,
    payload: PayloadInfo,
    overwrite: bool = False,
) -> tuple[Path, Path, list[str]]:
    """Write ``augmented.xml`` and ``params.json`` into ``out_dir``; return both paths and the edit notes."""
    root, notes = augmented_tree(base_model, effects)
    xml_text = "<!-- written by rina-logs diagnose: the nominal model plus the effects found -->\n"
    xml_text += ET.tostring(root, encoding="unicode")
    xml_path = atomic_write_bytes(out_dir / "augmented.xml", xml_text.encode(), overwrite=overwrite)
    doc = params_document(
        effects, base_model=base_model, augmented_model=xml_path.name, command_shift_s=command_shift_s, payload=payload
    )
    json_path = atomic_write_bytes(out_dir / "params.json", json.dumps(doc, indent=2).encode(), overwrite=overwrite)
    return xml_path, json_path, notes


def load_params(path: str | Path) -> tuple[dict[str, Any], list[ModelEffect]]:
    """Return (document, effects) of a params JSON written by :func:`write_augmented`."""
    p = Path(path)
    try:
        doc = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ConfigError(f"cannot read diagnose params JSON: {err}", path=p) from err
    if not isinstance(doc, dict) or doc.get("schema") != PARAMS_SCHEMA:
        got = doc.get("schema") if isinstance(doc, dict) else type(doc).__name__
        raise ConfigError(f"field 'schema' is {got!r}, expected {PARAMS_SCHEMA!r}", path=p)
    raw = doc.get("effects")
    if not isinstance(raw, list):
        raise ConfigError("field 'effects' must be a list", path=p)
    return doc, [ModelEffect.from_json(r, f"{p}: effects[{i}]") for i, r in enumerate(raw)]


def motor_side_torque(
    effects: list[ModelEffect],
    q: FloatArray,
    dq: FloatArray,
    tau_applied: FloatArray,
    tau_delayed: dict[float, FloatArray],
) -> FloatArray:
    """Return the torque (N, 12) the motor-side effects add to the nominal applied command.

    ``tau_delayed`` maps each delay (s) to the command that long before the nominal one.
    """
    extra = np.zeros_like(tau_applied)
    for e in effects:
        eff = EFFECTS[e.candidate.effect]
        if e.candidate.effect == "command_delay":
            extra += e.params.get("gain", 1.0) * (tau_delayed[e.params["delay_ms"] * 1e-3] - tau_applied)
        elif eff.motor_torque is not None:
            extra += eff.motor_torque(e.params, e.candidate, q, dq, tau_applied)
    return extra


def augmented_residual(
    augmented_xml: Path,
    motion: Motion,
    effects: list[ModelEffect],
    *,
    payload: PayloadInfo,
    zero_order_hold: bool,
    joint_names: list[str],
    command_shift_s: float | None = None,
) -> tuple[DynamicsTerms, RobotModel]:
    """Return the DynamicsTerms of ``motion`` against the augmented model and the JSON's motor-side effects.

    ``command_shift_s`` is the command lag of the diagnosis (``RunDiagnosis.terms.command_shift_s``); None: dt/2.
    """
    robot = with_declared_payload(load_robot(augmented_xml, joint_names=tuple(joint_names)), payload)
    terms = compute_terms(robot, motion, zero_order_hold=zero_order_hold, command_shift_s=command_shift_s)
    applied = terms.applied_tau_cmd()
    delays = {
        e.params["delay_ms"] * 1e-3: terms.delayed_tau_cmd(e.params["delay_ms"] * 1e-3)
        for e in effects
        if e.candidate.effect == "command_delay"
    }
    extra = motor_side_torque(effects, terms.motion.q, terms.motion.dq, applied, delays)
    total = terms.tau_nominal - terms.joint_torques(applied + extra)
    terms.residual = terms.project(total)
    return terms, robot
