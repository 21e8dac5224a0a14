"""Edits of an MJCF tree that write a physical effect into the robot model (for the diagnosis and the twin)."""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from pathlib import Path

from rina_logs.errors import ModelError

POINT_MASS_EDGE_M = 0.05  # a fitted point mass is written as a 5 cm cube so that MuJoCo gets a positive inertia


_COMMENT = re.compile(r"<!--.*?-->", re.DOTALL)


def parse_mjcf(path: str | Path) -> ET.Element:
    """Return the root of an MJCF file; comments are dropped first (MuJoCo accepts ``--`` inside them, expat not)."""
    p = Path(path)
    try:
        return ET.fromstring(_COMMENT.sub("", p.read_text(encoding="utf-8")))
    except (OSError, ET.ParseError) as err:
        raise ModelError(f"cannot read the robot MJCF: {err}", path=p) from err


def _fmt(values: Sequence[float]) -> str:
    return " ".join(f"{v:.10g}" for v in values)


def find(root: ET.Element, tag: str, name: str) -> ET.Element:
    """Return the element ``<tag name=name>`` of the tree or raise ModelError naming it."""
    for el in root.iter(tag):
        if el.get("name") == name:
            return el
    raise ModelError(f"the robot MJCF has no <{tag} name={name!r}>")


def add_point_mass(root: ET.Element, parent_body: str, name: str, mass: float, com: Sequence[float]) -> None:
    """Add a fixed child body ``name`` with a point-like mass ``mass`` at ``com`` (parent body frame)."""
    parent = find(root, "body", parent_body)
    body = ET.SubElement(parent, "body", {"name": name, "pos": _fmt(com)})
    inertia = mass * 2.0 * POINT_MASS_EDGE_M**2 / 12.0
    ET.SubElement(body, "inertial", {"pos": "0 0 0", "mass": f"{mass:.10g}", "diaginertia": _fmt([inertia] * 3)})
    parent.remove(body)
    # a new child body goes before the parent's child bodies so the parent's kinematic chain keeps its order
    children = list(parent)
    first_body = next((i for i, c in enumerate(children) if c.tag == "body"), len(children))
    parent.insert(first_body, body)


def add_rigid_body(
    root: ET.Element, parent_body: str, name: str, mass: float, com: Sequence[float], inertia: Sequence[Sequence[float]]
) -> None:
    """Add a fixed child body ``name``: ``mass`` at ``com`` with the 3x3 ``inertia`` about its COM (parent axes)."""
    add_point_mass(root, parent_body, name, mass, com)
    body = find(root, "body", name)
    inertial = body.find("inertial")
    assert inertial is not None
    i = [[float(v) for v in row] for row in inertia]
    floor = mass * 1e-6  # MuJoCo needs a positive-definite inertia
    full = [max(i[0][0], floor), max(i[1][1], floor), max(i[2][2], floor), i[0][1], i[0][2], i[1][2]]
    del inertial.attrib["diaginertia"]
    inertial.set("fullinertia", _fmt(full))


def add_to_joint(root: ET.Element, joint: str, attribute: str, value: float) -> None:
    """Add ``value`` to a numeric joint attribute (damping, frictionloss, stiffness)."""
    el = find(root, "joint", joint)
    el.set(attribute, f"{float(el.get(attribute, '0')) + value:.10g}")


def set_joint(root: ET.Element, joint: str, attribute: str, value: float) -> None:
    """Set a joint attribute (e.g. springref)."""
    find(root, "joint", joint).set(attribute, f"{value:.10g}")


def scale_motor(root: ET.Element, joint: str, scale: float) -> None:
    """Multiply the gear of the motor driving ``joint`` by ``scale``."""
    for el in root.iter("motor"):
        if el.get("joint") == joint:
            gear = float(str(el.get("gear", "1")).split()[0])
            el.set("gear", f"{gear * scale:.10g}")
            return
    raise ModelError(f"the robot MJCF has no <motor joint={joint!r}>")
