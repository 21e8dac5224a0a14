"""Terrains of the paper's protocol (concrete, dirt, grass, gravel) as data, and how they enter the plant.

Flat terrains keep the MJCF's floor plane and change its friction and contact softness. Rough terrains turn the
floor into a heightfield filled from the run's seed after compiling (``fill_heightfield``), so the same seed gives
the same ground. Contact parameters (MuJoCo ``solref`` = (time constant s, damping ratio), ``solimp``) are chosen
so that grass visibly yields (the standing robot sits ~7 mm lower than on concrete) while concrete stays stiff.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np

from rina_logs._optional import requires_extra
from rina_logs.errors import ConfigError

with requires_extra("twin"):
    import mujoco

HFIELD_NAME = "rina_terrain"


@dataclass(frozen=True)
class TerrainSpec:
    """A ground: friction, contact softness and (for rough ground) a random heightfield."""

    name: str
    description: str
    friction: float = 0.8
    solref: tuple[float, float] = (0.02, 1.0)  # MuJoCo default: stiff
    solimp: tuple[float, float, float] = (0.9, 0.95, 0.001)
    roughness_m: float = 0.0  # std of the height noise; 0 = flat plane
    tuft_height_m: float = 0.0  # height of sparse tufts (grass)
    tuft_density: float = 0.0  # share of heightfield cells that hold a tuft
    cell_m: float = 0.05  # heightfield resolution
    half_extent_m: float = 15.0  # heightfield covers +-this in x and y

    def __post_init__(self) -> None:
        if not 0.01 <= self.friction <= 5.0:
            raise ConfigError(f"terrain {self.name!r}: friction={self.friction!r} outside [0.01, 5]")
        if self.solref[0] <= 0 or self.solref[1] <= 0:
            raise ConfigError(f"terrain {self.name!r}: solref={self.solref!r} must be positive")
        if self.roughness_m < 0 or self.tuft_height_m < 0 or not 0 <= self.tuft_density <= 1:
            raise ConfigError(f"terrain {self.name!r}: roughness/tufts must be >= 0 and density in [0, 1]")
        if self.cell_m <= 0 or self.half_extent_m <= 0:
            raise ConfigError(f"terrain {self.name!r}: cell_m and half_extent_m must be positive")

    @property
    def rough(self) -> bool:
        """Return whether this terrain needs a heightfield."""
        return self.roughness_m > 0 or self.tuft_height_m > 0

    def to_json(self) -> dict[str, object]:
        """Return the terrain's parameters for metadata."""
        return {"name": self.name, "friction": self.friction, "solref": list(self.solref),
                "solimp": list(self.solimp), "roughness_m": self.roughness_m, "tuft_height_m": self.tuft_height_m,
                "tuft_density": self.tuft_density}  # fmt: skip


TERRAINS: dict[str, TerrainSpec] = {
    t.name: t
    for t in (
        TerrainSpec("concrete", "flat, stiff, friction 0.8"),
        TerrainSpec("dirt", "flat, lower friction 0.5, slightly soft", friction=0.5, solref=(0.03, 1.0)),
        TerrainSpec(
            "grass",
            "compliant contact (feet sink ~7 mm more than on concrete), random tufts up to 1.5 cm",
            friction=0.6,
            solref=(0.03, 1.0),
            solimp=(0.6, 0.9, 0.01),
            roughness_m=0.002,
            tuft_height_m=0.015,
            tuft_density=0.05,
        ),
        TerrainSpec(
            "gravel",
            "random heightfield (std 3 mm, stones up to ~2 cm), friction 0.7",
            friction=0.7,
            solref=(0.025, 1.0),
            roughness_m=0.003,
        ),
    )
}


def get_terrain(name: str) -> TerrainSpec:
    """Return the terrain called ``name``; an unknown name lists the known ones."""
    try:
        return TERRAINS[name]
    except KeyError:
        raise ConfigError(f"unknown terrain {name!r}; known: {', '.join(TERRAINS)}") from None


def apply_terrain_xml(root: ET.Element, terrain: TerrainSpec) -> None:
    """Give the MJCF tree's floor this terrain's contact parameters (and a heightfield if it is rough)."""
    world = root.find("worldbody")
    if world is None:
        raise ConfigError("the plant MJCF has no <worldbody>")
    floor = world.find("geom[@name='floor']")
    if floor is None:
        floor = ET.SubElement(world, "geom", {"name": "floor", "type": "plane", "size": "0 0 0.05"})
    floor.set("friction", f"{terrain.friction} 0.02 0.01")
    floor.set("solref", " ".join(map(str, terrain.solref)))
    floor.set("solimp", " ".join(map(str, terrain.solimp)))
    floor.set("contype", "1")
    floor.set("conaffinity", "1")
    floor.set("priority", "1")  # the contact takes the ground's friction and softness, not the foot's
    if not terrain.rough:
        return
    n = round(2 * terrain.half_extent_m / terrain.cell_m) + 1
    top = max(6 * terrain.roughness_m + terrain.tuft_height_m, 1e-3)
    asset = root.find("asset")
    if asset is None:
        asset = ET.SubElement(root, "asset")
    ET.SubElement(
        asset,
        "hfield",
        {
            "name": HFIELD_NAME,
            "nrow": str(n),
            "ncol": str(n),
            "size": f"{terrain.half_extent_m} {terrain.half_extent_m} {top} 0.05",
        },
    )
    floor.set("type", "hfield")
    floor.set("hfield", HFIELD_NAME)
    floor.attrib.pop("size", None)
    floor.attrib.pop("material", None)


def fill_heightfield(m: mujoco.MjModel, terrain: TerrainSpec, seed: int) -> None:
    """Fill the compiled model's terrain heightfield from ``seed`` and sink it so mean ground height is 0."""
    if not terrain.rough:
        return
    hid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_HFIELD, HFIELD_NAME)
    nrow, ncol = int(m.hfield_nrow[hid]), int(m.hfield_ncol[hid])
    top = float(m.hfield_size[hid][2])
    rng = np.random.default_rng(seed)
    height = rng.normal(0.0, terrain.roughness_m, (nrow, ncol))
    # smooth the white noise over neighbouring cells so stones are a few cells wide, not single spikes
    height = (height + np.roll(height, 1, 0) + np.roll(height, 1, 1) + np.roll(np.roll(height, 1, 0), 1, 1)) / 2.0
    height = np.clip(height, -3 * terrain.roughness_m, 3 * terrain.roughness_m) + 3 * terrain.roughness_m
    if terrain.tuft_height_m > 0:
        tufts = rng.random((nrow, ncol)) < terrain.tuft_density
        height += tufts * rng.uniform(0.3, 1.0, (nrow, ncol)) * terrain.tuft_height_m
    height = np.clip(height, 0.0, top)
    m.hfield_data[m.hfield_adr[hid] : m.hfield_adr[hid] + nrow * ncol] = (height / top).ravel()
    floor = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "floor")
    m.geom_pos[floor, 2] = -float(height.mean())
