"""Plain-data scene shared by every solver: blocks, probes, gauges, bathymetry, porous layer.

Coordinates: x horizontal shoreward (x = 0 is the wave inlet), y vertical up (y = 0 is the
flat seabed), SI units, per metre of breakwater length (2D). Arrays are numpy, float64.
Polygons are counter-clockwise, not closed (last vertex != first vertex).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from services.scene.porous import PorousLaw

if TYPE_CHECKING:
    from services.scene.schema import Scenario


@dataclass(frozen=True)
class Water:
    """Fluid properties and the still water level (y of the free surface at rest)."""

    density: float  # kg/m3
    dynamic_viscosity: float  # Pa s
    gravity: float  # m/s2
    still_level: float  # m, y of the still water surface (= wave depth d_w over the flat bed)


@dataclass(frozen=True)
class Material:
    """Elastic block material (Table 1 of the paper)."""

    name: str
    density: float  # kg/m3
    young_modulus: float  # Pa
    poisson_ratio: float


@dataclass(frozen=True)
class Joint:
    """Contact (joint) properties between blocks: Mohr-Coulomb with tension cut-off."""

    friction_angle: float  # rad (tan(phi) = friction coefficient)
    cohesion: float  # Pa
    tensile_strength: float  # Pa (<= cohesion * cot(phi))


@dataclass(frozen=True)
class Block:
    """One DDA block: a simple polygon (convex or concave), CCW, shape (n, 2) in m."""

    name: str
    kind: str  # "seabed" | "beach" | "mound" | "caisson" | "armour"
    vertices: np.ndarray
    fixed: bool
    material: Material
    area: float  # m2 (shoelace)
    centroid: np.ndarray  # (2,) m

    @property
    def mass(self) -> float:
        """Mass per metre of length, kg/m."""
        return self.area * self.material.density

    @property
    def size(self) -> float:
        """Characteristic size: the larger side of the bounding box, m."""
        ext = self.vertices.max(axis=0) - self.vertices.min(axis=0)
        return float(ext.max())


@dataclass(frozen=True)
class Probes:
    """Pressure probe points on the edges of blocks that water can reach.

    Probes are laid on every edge of every non-seabed block the scene marks as loadable
    (caisson and armour units), at a spacing of at most `ds`, both edge ends included, so
    the nodal forces f_i = p_i d/2 of Eq. 22 integrate the pressure by the trapezoidal rule.

    points:  (n, 2) m, on the edge
    normals: (n, 2) outward unit normal of the edge (pressure pushes along -normal)
    block:   (n,) int, index into Scene.blocks
    edge:    (n,) int, edge k runs from vertex k to vertex (k + 1) % n_vertices
    t:       (n,) float in [0, 1], position along the edge from vertex k
    length:  (n,) m, tributary length: half of each adjacent probe-to-probe segment on that
             edge, so sum(p * length) along an edge is the trapezoidal pressure integral
    """

    points: np.ndarray
    normals: np.ndarray
    block: np.ndarray
    edge: np.ndarray
    t: np.ndarray
    length: np.ndarray

    @property
    def count(self) -> int:
        return int(self.points.shape[0])


@dataclass(frozen=True)
class Gauges:
    """Free-surface gauges (P1..P5 in the paper's Fig. 5)."""

    names: tuple[str, ...]
    x: np.ndarray  # (n_gauges,) m

    @property
    def count(self) -> int:
        return len(self.names)


@dataclass(frozen=True)
class PorousLayer:
    """Porous armour layer: polygon and its resistance law (services/scene/porous.py)."""

    polygon: np.ndarray  # (n, 2) CCW
    porosity: float  # n
    d50: float  # m
    mu1: float  # linear (Darcy) coefficient: van Gent's alpha (Eq. 4)
    mu2: float  # nonlinear coefficient: van Gent's beta (Eq. 5)
    keulegan_carpenter: float  # KC
    added_mass: float  # C_A
    A: float  # kg/(m3 s): -dp/dx per unit superficial velocity (law.linear)
    B: float  # kg/m4: -dp/dx per unit superficial velocity squared (law.quadratic)
    top: np.ndarray  # (m, 2) upper surface y(x) of the layer, x ascending
    bottom: np.ndarray  # (m, 2) lower surface y(x) of the layer (top of the core), x ascending
    law: PorousLaw  # the resistance every fluid model derives its coefficients from


@dataclass(frozen=True)
class Wall:
    """The vertical caisson face the waves hit."""

    block: int  # index into Scene.blocks
    x: float  # m, x of the seaward face
    y_base: float  # m, y of the caisson base
    y_top: float  # m, y of the caisson crest
    width: float  # m


@dataclass(frozen=True)
class Wave:
    """Incident wave (Eq. 24-26)."""

    kind: str  # "solitary"
    theory: str  # "boussinesq" (Eq. 24) | "grimshaw" (third order)
    height: float  # h_w, m
    depth: float  # d_w, m
    crest_x: float  # m, crest position at t = 0 (the phase shift psi of Eq. 24)


@dataclass(frozen=True)
class Scene:
    """The 2D scene both solvers read. Built by services.scene.builder.build_scene."""

    name: str
    scenario: Scenario
    water: Water
    wave: Wave
    domain: tuple[float, float]  # (x_min, x_max) m
    blocks: tuple[Block, ...]
    joint: Joint
    probes: Probes
    gauges: Gauges
    bed: np.ndarray  # (m, 2) top of the solid ground (seabed, beach, mound incl. porous layer)
    porous: PorousLayer | None
    wall: Wall | None
    source_text: str = field(default="", repr=False)  # the scenario TOML as given

    @property
    def n_blocks(self) -> int:
        return len(self.blocks)

    @property
    def movable(self) -> np.ndarray:
        """Indices of blocks that are not fixed."""
        return np.array([i for i, b in enumerate(self.blocks) if not b.fixed], dtype=int)

    def block_index(self, name: str) -> int:
        for i, b in enumerate(self.blocks):
            if b.name == name:
                return i
        raise KeyError(name)

    def bed_level(self, x: np.ndarray | float) -> np.ndarray:
        """y of the solid ground (incl. porous layer top) at x, by linear interpolation."""
        return np.interp(x, self.bed[:, 0], self.bed[:, 1])
