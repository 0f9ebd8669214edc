"""The fluid domain of the OpenFOAM model: the whole flume as 2D regions with named boundaries.

From the wave inlet (x = 0) over the porous layer, the caisson crest, down its rear face, over
the shoreward mound and berm and around every armour unit, through the harbour water to a
shoreward end; from the impermeable ground to an air space that holds the run-up jet.

- Solids cut out of the domain: the impermeable ground (the mound's core under the porous
  layer, a beach) and every loaded block (caisson, armour units), each a body-fitted wall
  patch named after its block. The porous layer is fluid, a cellZone with a drag source.
- The scene leaves clearances between blocks (armour units 5 mm above their supports and
  1 cm apart): the solids are united and gaps narrower than twice the closing radius
  (a quarter of a near-structure cell, and at least 0.75 of the scene's armour gap) are
  closed (a morphological closing: grown and shrunk back, so every other outline stays on
  its block's edges), so the mesher never meets a millimetre channel it would fill with
  millimetre cells. Fluid pockets left enclosed by the solids (sealed in 2D) are filled as
  solid too. Block edges inside the union (faces resting on the mound or on another unit, the
  closed clearances) are not wetted patches; their probes are interpolated (sampling.py).
- Air space: y_top = still level + 1.25 R, R the reduced run-up estimate on the wall
  (solitary.wall_run_up: 17.9 m for the paper wave, so y_top = 32.4 m), and at least H above
  the crest; without a wall 2.5 H above still water, and at least 1.25 R on a plain beach, R
  the reduced run-up estimate there (solitary.beach_run_up: a small wave climbs a mild beach
  to several H, 4 H at H/d = 0.02 on 1:19.85).
- Shoreward end: the domain is made long enough that nothing reflected by it reaches the
  structure within the run: a long wave at c = sqrt(g (d_end + H)) leaving the caisson's rear
  face when the incident crest reaches the wall must not return before the run ends, so
  x_out >= x_rear + 1.25 c (T - t_hit) / 2 (a closed end beyond it, harbour water at rest at
  the still level). Where the scene's domain is already longer, or ends on dry ground, it is
  kept.
- The overtopping section: the vertical line from the caisson's rear crest edge to the top,
  across which the overtopping discharge is integrated; the cells shoreward of it form the
  `shoreward` cellZone (volume balance).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import Point, Polygon, box

from services.fluid.models.solitary import beach_run_up, wall_run_up
from services.scene.limits import RESOLUTION_FACTOR  # refinement ratio sqrt(2)
from services.scene.model import Scene

PATCH_TOLERANCE = 0.05  # of a near cell: the mesher may move outline nodes by 3% of a cell
GRID_M = 1e-6  # coordinates are snapped to this grid after the boolean operations
LOADED = ("caisson", "armour")


@dataclass(frozen=True)
class CellSizes:
    """Target cell sizes of the mesh, m."""

    near: float  # at the caisson and the armour units
    far: float  # far field (wave propagation, harbour)
    jet: float  # rows over the structure zone above its blocks, where the run-up jet goes

    @classmethod
    def of(cls, near: float, far: float) -> CellSizes:
        far = max(far, near)
        return cls(near, far, min(2.0 * near, far))


def cell_sizes(scene: Scene) -> CellSizes:
    """fluid.resolution (refinement ratio sqrt(2)) and the explicit near / far sizes.

    medium: near = min(H/24, D/8), D the smallest loaded block's size (a 2 m unit gets 8 cells
    a side), far = 4 near; coarse and fine multiply both by sqrt(2) and 1/sqrt(2)."""
    fs = scene.scenario.fluid
    sizes = [b.size for b in scene.blocks if b.kind in LOADED]
    d_min = min(sizes) if sizes else math.inf
    base = min(scene.wave.height / 24.0, d_min / 8.0)
    factor = RESOLUTION_FACTOR[fs.resolution]
    near = fs.openfoam_near_cell_m or base * factor
    far = fs.openfoam_far_cell_m or (4.0 * near if fs.openfoam_near_cell_m else 4.0 * base * factor)
    return CellSizes.of(near, far)


@dataclass(frozen=True)
class Flume:
    """The meshed fluid domain, as 2D geometry (m)."""

    x_in: float
    x_out: float
    y_top: float
    regions: dict[str, Polygon]  # cellZone name -> its part of the fluid (seaward, porous, ..)
    solids: dict[str, Polygon]  # patch name -> the solid whose outline is that patch
    walls: tuple[str, ...]  # the block patches (no-slip walls), in scene block order
    patch_block: dict[str, int]  # block patch -> index into scene.blocks
    section: tuple[float, float, float] | None  # overtopping section: x, y_from, y_to
    sizes: CellSizes
    tolerance: float  # a patch within this distance of a block edge runs along it, m
    still_level: float | None = None  # a row of cell faces lies on it
    structured: tuple[float, float] | None = None  # x range of the structure zone
    fine_rows: tuple[float, float] = (0.0, 0.0)  # y range of near-size rows in the zone
    band: tuple[float, float] = (0.0, 0.0)  # y range of the far field's free-surface rows
    y_bottom: float = 0.0  # the flat seabed

    @property
    def fluid(self) -> Polygon:
        return shapely.union_all(list(self.regions.values()))

    def patch_of(self, a: np.ndarray, b: np.ndarray) -> str:
        """The patch a boundary segment a-b of the fluid belongs to."""
        mid = 0.5 * (a + b)
        tol = 1e-6 * max(self.x_out - self.x_in, 1.0)
        if abs(a[0] - self.x_in) < tol and abs(b[0] - self.x_in) < tol:
            return "inlet"
        if abs(a[0] - self.x_out) < tol and abs(b[0] - self.x_out) < tol:
            return "outlet"
        if abs(a[1] - self.y_top) < tol and abs(b[1] - self.y_top) < tol:
            return "atmosphere"
        p = Point(mid)
        return min(self.solids, key=lambda k: self.solids[k].exterior.distance(p))


def _snap(geom):
    return shapely.set_precision(geom, GRID_M)


def _largest(geom) -> Polygon:
    if isinstance(geom, Polygon):
        return geom
    polys = [g for g in getattr(geom, "geoms", []) if isinstance(g, Polygon)]
    if not polys:
        raise ValueError("the fluid domain is empty")
    return max(polys, key=lambda g: g.area)


def _parts(geom) -> list[Polygon]:
    if geom.is_empty:
        return []
    if isinstance(geom, Polygon):
        return [geom]
    return [g for g in getattr(geom, "geoms", []) if isinstance(g, Polygon) and g.area > 0]


def domain_top(scene: Scene) -> float:
    swl, h = scene.water.still_level, scene.wave.height
    if scene.wall is None:
        return swl + max(2.5 * h, 1.25 * (beach_run_up(scene) or 0.0))
    run_up = wall_run_up(scene) or 0.0
    return max(swl + 1.25 * run_up, scene.wall.y_top + h, swl + 1.5 * h)


def domain_end(scene: Scene, duration: float, t_hit: float) -> float:
    """Shoreward end x_out (see the module docstring)."""
    x_end = scene.domain[1]
    swl = scene.water.still_level
    d_end = swl - float(scene.bed_level(x_end))
    if d_end <= 0:
        return x_end  # ends on dry ground: nothing to reflect
    x_ref = scene.wall.x + scene.wall.width if scene.wall is not None else x_end
    c = math.sqrt(scene.water.gravity * (d_end + scene.wave.height))
    need = x_ref + 1.25 * c * max(duration - t_hit, 0.0) / 2.0
    return max(x_end, need)


def build_flume(scene: Scene, sizes: CellSizes, duration: float, t_hit: float) -> Flume:
    """The flume of a scene for a run of `duration` s whose wave reaches the wall at t_hit."""
    x_in = scene.domain[0]
    x_out = domain_end(scene, duration, t_hit)
    y_top = domain_top(scene)
    domain = box(x_in, 0.0, x_out, y_top)
    below = box(x_in - 1.0, -1.0, x_out + 1.0, 0.0)  # the seabed
    ground = [below]
    for b in scene.blocks:
        if b.kind in ("mound", "beach"):
            ground.append(Polygon(b.vertices))
    ground_solid = shapely.union_all(ground)
    if scene.porous is not None:
        ground_solid = ground_solid.difference(Polygon(scene.porous.polygon))
    if ground_solid.intersects(box(x_out, -1.0, x_out + 1.0, y_top)):
        # past the scene's end the ground keeps its level at the end
        level = float(scene.bed_level(scene.domain[1]))
        ground_solid = shapely.union_all(
            [ground_solid, box(scene.domain[1], -1.0, x_out + 1.0, level)])
    solids: dict[str, Polygon] = {}
    patch_block: dict[str, int] = {}
    grown = []
    for i, b in enumerate(scene.blocks):
        if b.kind not in LOADED:
            continue
        poly = Polygon(b.vertices)
        solids[b.name] = poly
        patch_block[b.name] = i
        grown.append(poly)
    solid = shapely.union_all([ground_solid, *grown])
    gap = scene.scenario.armour.gap_m if scene.scenario.armour is not None else 0.0
    close = max(0.25 * sizes.near, 0.75 * gap)
    solid = solid.buffer(close, join_style="mitre", mitre_limit=4.0).buffer(
        -close, join_style="mitre", mitre_limit=4.0)
    # The connected fluid; smaller components are pockets sealed by the solids (filled).
    fluid = _largest(_snap(domain.difference(solid)))
    fluid = _snap(fluid.simplify(0.5 * close, preserve_topology=True))
    solids["bottom"] = _largest(_snap(ground_solid.intersection(domain.buffer(1.0))))

    regions: dict[str, Polygon] = {}
    rest = fluid
    if scene.porous is not None:
        porous = _snap(fluid.intersection(Polygon(scene.porous.polygon)))
        parts = _parts(porous)
        if parts:
            regions["porous"] = shapely.union_all(parts)
            rest = _snap(rest.difference(regions["porous"]))
    section = None
    if scene.wall is not None:
        x_sec = scene.wall.x + scene.wall.width
        crest = scene.wall.y_top
        shore = _snap(rest.intersection(box(x_sec, -1.0, x_out + 1.0, y_top + 1.0)))
        if not shore.is_empty:
            regions["shoreward"] = shapely.union_all(_parts(shore))
            rest = _snap(rest.difference(box(x_sec, -1.0, x_out + 1.0, y_top + 1.0)))
            section = (x_sec, crest, y_top)
    regions = {"seaward": shapely.union_all(_parts(rest)), **regions}
    walls = tuple(k for k in solids if k != "bottom")
    swl, h = scene.water.still_level, scene.wave.height
    loaded = [b.vertices for b in scene.blocks if b.kind in LOADED]
    if loaded:
        y_lo = min(float(v[:, 1].min()) for v in loaded) - 4 * sizes.near
        y_hi = max([swl + h, *(float(v[:, 1].max()) for v in loaded)]) + 4 * sizes.near
    else:
        y_lo, y_hi = swl - h, swl + h
    fine = (max(0.0, y_lo), min(y_top, y_hi))
    band = (max(0.0, swl - 0.5 * h), min(y_top, swl + h))
    return Flume(x_in, x_out, y_top, regions, solids, walls, patch_block, section, sizes,
                 PATCH_TOLERANCE * sizes.near + 1e-6, swl,
                 structure_zone(scene, sizes, x_in, x_out), fine, band)


def structure_zone(scene: Scene, sizes: CellSizes, x_in: float, x_out: float
                   ) -> tuple[float, float]:
    """x range of the near-size columns around the mound, beach and blocks (four far-field
    cells beyond them)."""
    xs = [float(x) for b in scene.blocks if b.kind != "seabed" for x in b.vertices[:, 0]]
    if not xs:
        return (x_in, x_in)
    margin = 4.0 * sizes.far
    x_a = min(xs) - margin
    x_b = max(xs) + margin
    x_a = x_in if x_a < x_in + 2 * sizes.far else x_a
    x_b = x_out if x_b > x_out - 2 * sizes.far else x_b
    return (x_a, x_b)
