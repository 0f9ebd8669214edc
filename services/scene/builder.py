"""Build the 2D scene (plain numpy data) from a validated scenario.

Geometry, from the paper's Fig. 5: a flat seabed at y = 0 with still water at y = d_w; a
rubble mound (fixed block) with a seaward slope 1:S and berms; the porous armour layer as the
outer band of the mound on its seaward berm and slope; the caisson standing on the mound
crest with its seaward face at x = (x/h_c) h_c; shoreward armour units behind the caisson,
each dropped onto what lies below it (pyramid, row) or laid along the ground behind the
caisson (slope), so the start arrangement touches nothing.
"""

from __future__ import annotations

import functools
import math

import numpy as np
import shapely
from shapely.geometry import LineString, Polygon, box

from services.scene.errors import ScenarioError, ScenarioErrors
from services.scene.geometry import (
    ccw,
    centroid,
    drop_redundant,
    outward_normals,
    rotate,
    signed_area,
)
from services.scene.model import (
    Block,
    Gauges,
    Joint,
    Material,
    PorousLayer,
    Probes,
    Scene,
    Wall,
    Water,
    Wave,
)
from services.scene.porous import porous_law
from services.scene.schema import Scenario
from services.scene.shapes import unit_section

LOADED_KINDS = ("caisson", "armour")


def _material(sc: Scenario, name: str) -> Material:
    m = sc.materials[name]
    return Material(name, m.density_kg_m3, m.young_modulus_Pa, m.poisson_ratio)


def _block(name: str, kind: str, vertices: np.ndarray, fixed: bool, material: Material) -> Block:
    v = ccw(drop_redundant(ccw(vertices)))
    return Block(name, kind, v, fixed, material, signed_area(v), centroid(v))


def _mound_polygon(sc: Scenario) -> np.ndarray:
    m, c = sc.mound, sc.caisson
    assert m is not None and c is not None
    x0 = sc.caisson_x()
    h = m.height_m
    x_berm0 = x0 - m.seaward_berm_m
    x_berm1 = x0 + c.width_m + m.shoreward_berm_m
    return np.array([
        [x_berm0 - m.seaward_slope * h, 0.0],
        [x_berm1 + m.shoreward_slope * h, 0.0],
        [x_berm1, h],
        [x_berm0, h],
    ])


def _porous_polygon(sc: Scenario, mound: np.ndarray) -> np.ndarray:
    """Outer band of thickness T of the mound, on its seaward slope and berm, up to the wall."""
    pl = sc.porous_layer
    assert pl is not None
    x0 = sc.caisson_x()
    toe, berm0 = mound[0], mound[3]
    surface = LineString([tuple(toe), tuple(berm0), (x0, berm0[1])])
    band = surface.buffer(pl.thickness_m, cap_style="flat", join_style="mitre", mitre_limit=10)
    layer = band.intersection(Polygon(mound)).intersection(box(-1e9, -1e9, x0, 1e9))
    layer = shapely.set_precision(layer, 1e-9)
    if not isinstance(layer, Polygon):
        layer = max(layer.geoms, key=lambda g: g.area)
    return ccw(drop_redundant(ccw(np.asarray(layer.exterior.coords))))


def _envelope(poly: np.ndarray, upper: bool) -> np.ndarray:
    """Upper (or lower) boundary y(x) of an x-monotone-ish polygon, at its vertex x."""
    shape = Polygon(poly)
    xs = np.unique(poly[:, 0])
    ys = []
    lo, hi = poly[:, 1].min() - 1.0, poly[:, 1].max() + 1.0
    for i, x in enumerate(xs):
        # Nudge the end columns inwards so the vertical line meets the polygon's interior side.
        xe = x + (1e-9 if i == 0 else -1e-9 if i == len(xs) - 1 else 0.0)
        cut = shape.intersection(LineString([(xe, lo), (xe, hi)]))
        b = cut.bounds
        ys.append(b[3] if upper else b[1])
    return np.column_stack([xs, ys])


def _bed_profile(sc: Scenario, ground: list[np.ndarray]) -> np.ndarray:
    """Top of the solid ground (seabed, beach, mound) along the domain, x ascending."""
    length = sc.domain.length_m
    xs = {0.0, length}
    for poly in ground:
        xs.update(float(x) for x in poly[:, 0] if 0 <= x <= length)
    xs_arr = np.array(sorted(xs))
    union = shapely.union_all([Polygon(p) for p in ground])
    ys = []
    for x in xs_arr:
        xe = min(max(x, 1e-9), length - 1e-9)
        cut = union.intersection(LineString([(xe, -1e6), (xe, 1e6)]))
        ys.append(cut.bounds[3] if not cut.is_empty else 0.0)
    prof = np.column_stack([xs_arr, ys])
    # Vertical steps (the beach's end) would give two y at one x: keep the upper envelope.
    return prof


def _porous_layer(sc: Scenario, mound: np.ndarray) -> PorousLayer:
    pl = sc.porous_layer
    assert pl is not None
    poly = _porous_polygon(sc, mound)
    w = sc.water
    law = _law(pl.law, pl.porosity, pl.d50_m, pl.mu1, pl.mu2, pl.added_mass_gamma,
               pl.added_mass_CA, pl.keulegan_carpenter, sc.wave.height_m, sc.wave.depth_m,
               w.density_kg_m3, w.dynamic_viscosity_Pa_s, w.gravity_m_s2)
    return PorousLayer(
        polygon=poly, porosity=pl.porosity, d50=pl.d50_m, mu1=pl.mu1, mu2=pl.mu2,
        keulegan_carpenter=law.keulegan_carpenter, added_mass=law.added_mass, A=law.linear,
        B=law.quadratic, top=_envelope(poly, upper=True), bottom=_envelope(poly, upper=False),
        law=law,
    )


_law = functools.lru_cache(maxsize=256)(porous_law)  # scenes are built often (tests, sweeps)


def _too_close(vertices: np.ndarray, obstacles: list, clearance: float) -> bool:
    """The polygon comes within `clearance` of one of the obstacles (shapely geometries)."""
    p = Polygon(vertices).buffer(clearance, join_style="mitre")
    return any(p.intersects(o) for o in obstacles)


def _closest_clear(hits, lo: float, hi: float, tol: float) -> float:
    """Bisect between a position that hits (lo) and one that is clear (hi) until they are
    within tol; returns the clear end."""
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if hits(mid):
            lo = mid
        else:
            hi = mid
        if abs(hi - lo) < tol:
            break
    return hi


def _drop(
    shape: np.ndarray, x: float, obstacles: list[Polygon], gap: float, top: float
) -> np.ndarray:
    """Lower `shape` (lowest point at y = 0, centred on x = 0) at abscissa x until it comes
    within `gap` of an obstacle; returns the placed vertices."""
    def placed(y: float) -> np.ndarray:
        return shape + np.array([x, y])

    def hits(y: float) -> bool:
        return _too_close(placed(y), obstacles, gap)

    size = float(np.ptp(shape[:, 1]))
    hi = top
    if hits(hi):
        raise ValueError("no free space above the drop position")
    step = size / 16.0
    lo = hi - step
    while not hits(lo):
        hi = lo
        lo -= step
        if lo < -1e4:
            raise ValueError("the unit falls through the scene")
    return placed(_closest_clear(hits, lo, hi, 1e-6 * size))


def _armour_blocks(sc: Scenario, obstacles: list[Polygon]) -> list[np.ndarray]:
    a, c = sc.armour, sc.caisson
    assert a is not None and c is not None
    section = unit_section(a.shape, a.size_m)
    units: list[np.ndarray] = []
    if a.positions_m is not None:
        rots = a.rotations_deg or [0.0] * a.count
        cen = centroid(section)
        for (x, y), r in zip(a.positions_m, rots, strict=True):
            v = rotate(section - cen, math.radians(r), np.zeros(2)) + np.array([x, y])
            units.append(v)
        return units
    width = float(np.ptp(section[:, 0]))
    pitch = width + a.gap_m
    x_rear = sc.caisson_x() + c.width_m
    if a.layout == "slope":
        return _slope_units(sc, section, obstacles, x_rear)
    if a.layout == "row":
        rows = [a.count]
    else:  # pyramid: 3-2-1 for six units, against the caisson's rear face
        n_bottom = 1
        while n_bottom * (n_bottom + 1) // 2 < a.count:
            n_bottom += 1
        rows, left = [], a.count
        for k in range(n_bottom, 0, -1):
            take = min(k, left)
            if take:
                rows.append(take)
            left -= take
    if sc.mound is not None:
        need = rows[0] * pitch + a.gap_m
        if need > sc.mound.shoreward_berm_m + 1e-9:
            raise ScenarioError(
                "mound.shoreward_berm_m",
                f"got {sc.mound.shoreward_berm_m:g} m; the bottom row of {rows[0]} {a.shape} "
                f"units ({width:.2f} m wide each) needs {need:.2f} m of berm behind the caisson "
                "to rest on (widen the berm, or use fewer or smaller units)")
    base = sc.mound.height_m if sc.mound is not None else 0.0
    top = base + c.height_m + 4 * a.size_m
    placed_polys = list(obstacles)
    for r, n in enumerate(rows):
        for k in range(n):
            x = x_rear + a.gap_m + width / 2 + r * pitch / 2 + k * pitch
            try:
                v = _drop(section, x, placed_polys, a.gap_m / 2, top + r * a.size_m)
            except ValueError as exc:
                raise ScenarioError(
                    "armour.layout", f"cannot place armour unit {len(units) + 1}: {exc}"
                ) from None
            units.append(v)
            placed_polys.append(Polygon(v))
    return units


def _surface_behind(sc: Scenario, x_rear: float) -> np.ndarray:
    """The ground's top from the caisson's rear face shoreward: berm, slope, seabed (x, y)."""
    length = sc.domain.length_m
    if sc.mound is None:
        return np.array([[x_rear, 0.0], [length, 0.0]])
    m = sc.mound
    x_edge = x_rear + m.shoreward_berm_m
    x_toe = x_edge + m.shoreward_slope * m.height_m
    pts = [[x_rear, m.height_m], [x_edge, m.height_m], [x_toe, 0.0], [max(length, x_toe), 0.0]]
    return drop_redundant(np.array(pts, float))


def _slope_units(sc: Scenario, section: np.ndarray, obstacles: list[Polygon],
                 x_rear: float) -> list[np.ndarray]:
    """One layer of units laid along the ground behind the caisson: from its rear face over
    the shoreward berm, down the shoreward slope (each unit turned to lie on the face it
    rests on, none bridging the berm edge or the toe) and on to the seabed beyond it. This is
    where the overtopping jet lands, and where the paper (section 4.3) has its units fall
    behind the caisson and slide at the toe. Each unit is lowered along the face's normal
    until it comes within gap/2 of the ground, and moved along the surface until it clears
    the unit before it by the gap."""
    a = sc.armour
    assert a is not None
    gap = a.gap_m
    surf = _surface_behind(sc, x_rear)
    seg = np.diff(surf, axis=0)
    seg_len = np.hypot(seg[:, 0], seg[:, 1])
    s_at = np.concatenate([[0.0], np.cumsum(seg_len)])
    ground = [shapely.union_all(obstacles)]
    cen = centroid(section)
    base = section - cen                      # centred at the section's centroid
    width = float(np.ptp(base[:, 0]))
    below = -float(base[:, 1].min())          # centroid height above the unit's base
    units: list[np.ndarray] = []
    placed: list[Polygon] = []
    s = gap + width / 2.0
    for k in range(a.count):
        for _ in range(10_000):
            if s > s_at[-1] - width / 2.0:
                raise ScenarioError(
                    "armour.layout", f"cannot place armour unit {k + 1} along the ground "
                    f"behind the caisson: the domain ends at x = {sc.domain.length_m:g} m "
                    "(fewer or smaller units, or a longer domain.length_m)")
            kinks = s_at[1:-1][np.abs(s_at[1:-1] - s) < width / 2.0]
            if kinks.size:                # a unit never bridges a berm edge or the toe
                s = float(kinks.max()) + gap / 2.0 + width / 2.0
            i = min(int(np.searchsorted(s_at, s, side="right")) - 1, len(seg) - 1)
            t = seg[i] / seg_len[i]
            normal = np.array([-t[1], t[0]])
            foot = surf[i] + (s - s_at[i]) * t
            turned = rotate(base, math.atan2(t[1], t[0]), np.zeros(2))

            def at(lift: float, turned=turned, foot=foot, normal=normal) -> np.ndarray:
                return turned + foot + normal * (below + lift)

            def on_ground(lift: float, at=at) -> bool:
                return _too_close(at(lift), ground, gap / 2.0)

            lo, hi = 0.0, max(gap, 1e-3 * a.size_m)  # (a gap of 0 would never grow)
            while on_ground(hi) and hi < 4 * a.size_m:
                lo, hi = hi, 2 * hi
            v = at(_closest_clear(on_ground, lo, hi, 1e-9 * a.size_m))  # lowest clear lift
            if not _too_close(v, ground + placed, gap / 2.0):
                break
            s += width / 64.0             # against the unit before it: move on along the ground
        else:
            raise ScenarioError(
                "armour.layout", f"cannot place armour unit {k + 1} along the ground behind "
                "the caisson: no clear position within 10,000 tries")
        units.append(v)
        placed.append(Polygon(v))
        s += width + gap
    return units


def build_probes(blocks: list[Block], spacing: float) -> Probes:
    """Probe points on every edge of the loaded blocks (caisson, armour) at spacing <= ds."""
    pts, nrm, blk, edg, ts, lens = [], [], [], [], [], []
    for bi, b in enumerate(blocks):
        if b.kind not in LOADED_KINDS:
            continue
        v = b.vertices
        normals = outward_normals(v)
        for k in range(len(v)):
            p0, p1 = v[k], v[(k + 1) % len(v)]
            edge_len = float(np.linalg.norm(p1 - p0))
            n_seg = max(1, math.ceil(edge_len / spacing - 1e-9))
            t = np.linspace(0.0, 1.0, n_seg + 1)
            d = edge_len / n_seg
            trib = np.full(n_seg + 1, d)
            trib[0] = trib[-1] = d / 2
            pts.append(p0 + t[:, None] * (p1 - p0))
            nrm.append(np.repeat(normals[k][None, :], n_seg + 1, axis=0))
            blk.append(np.full(n_seg + 1, bi))
            edg.append(np.full(n_seg + 1, k))
            ts.append(t)
            lens.append(trib)
    if not pts:
        empty2 = np.zeros((0, 2))
        empty = np.zeros(0)
        return Probes(empty2, empty2.copy(), empty.astype(int), empty.astype(int), empty, empty)
    return Probes(
        np.vstack(pts), np.vstack(nrm), np.concatenate(blk).astype(int),
        np.concatenate(edg).astype(int), np.concatenate(ts), np.concatenate(lens),
    )


def _check_overlaps(blocks: list[Block], key_of: dict[int, str]) -> list[ScenarioError]:
    errs = []
    polys = [Polygon(b.vertices) for b in blocks]
    for i in range(len(blocks)):
        if not polys[i].is_valid:
            errs.append(ScenarioError(key_of.get(i, blocks[i].name),
                                      f"block {blocks[i].name} is not a simple polygon"))
    for i in range(len(blocks)):
        for j in range(i):
            if blocks[i].fixed and blocks[j].fixed:
                continue
            inter = polys[i].intersection(polys[j]).area
            if inter > 1e-9 * min(polys[i].area, polys[j].area):
                key = key_of.get(i) or key_of.get(j) or blocks[i].name
                errs.append(ScenarioError(
                    key, f"{blocks[i].name} overlaps {blocks[j].name} at the start "
                    f"(overlap area {inter:.4g} m2); expected no overlap"))
    return errs


def build_scene(sc: Scenario, source_text: str = "") -> Scene:
    """Scenario -> Scene. Raises ScenarioError for geometry that cannot be built."""
    length = sc.domain.length_m
    concrete_like = next(iter(sc.materials))
    ground_mat = _material(sc, concrete_like)
    blocks: list[Block] = []
    key_of: dict[int, str] = {}
    t = sc.domain.seabed_thickness_m
    blocks.append(_block("seabed", "seabed",
                         np.array([[0, -t], [length, -t], [length, 0], [0, 0]], float),
                         True, ground_mat))
    ground = [blocks[0].vertices]
    if sc.beach is not None:
        b = sc.beach
        x_top = b.toe_x_m + b.slope * b.crest_height_m
        if x_top <= length:
            v = np.array([[b.toe_x_m, 0], [length, 0], [length, b.crest_height_m],
                          [x_top, b.crest_height_m]], float)
        else:
            v = np.array([[b.toe_x_m, 0], [length, 0],
                          [length, (length - b.toe_x_m) / b.slope]], float)
        blocks.append(_block("beach", "beach", v, True, ground_mat))
        ground.append(blocks[-1].vertices)
    porous = None
    mound = None
    if sc.mound is not None:
        mound = _mound_polygon(sc)
        blocks.append(_block("mound", "mound", mound, True, ground_mat))
        ground.append(blocks[-1].vertices)
        if sc.porous_layer is not None:
            porous = _porous_layer(sc, mound)
    wall = None
    if sc.caisson is not None:
        c = sc.caisson
        x0 = sc.caisson_x()
        base = sc.mound.height_m if sc.mound is not None else 0.0
        v = np.array([[x0, base], [x0 + c.width_m, base], [x0 + c.width_m, base + c.height_m],
                      [x0, base + c.height_m]], float)
        blocks.append(_block("caisson", "caisson", v, c.fixed, _material(sc, c.material)))
        key_of[len(blocks) - 1] = "caisson"
        wall = Wall(len(blocks) - 1, x0, base, base + c.height_m, c.width_m)
    if sc.armour is not None and sc.armour.count > 0:
        obstacles = [Polygon(b.vertices) for b in blocks]
        units = _armour_blocks(sc, obstacles)
        mat = _material(sc, sc.armour.material)
        for i, v in enumerate(units):
            blocks.append(_block(f"unit{i + 1}", "armour", v, False, mat))
            key_of[len(blocks) - 1] = (
                f"armour.positions_m[{i}]" if sc.armour.positions_m is not None else "armour"
            )
        for i, v in enumerate(units):
            lo, hi = v.min(axis=0), v.max(axis=0)
            if lo[0] < 0 or hi[0] > length:
                raise ScenarioErrors([ScenarioError(
                    key_of[len(blocks) - len(units) + i],
                    f"armour unit {i + 1} spans x = {lo[0]:.2f}..{hi[0]:.2f} m; expected inside "
                    f"the domain 0..{length} m")])
    errs = _check_overlaps(blocks, key_of)
    if errs:
        raise ScenarioErrors(errs)

    w = sc.wave
    water = Water(sc.water.density_kg_m3, sc.water.dynamic_viscosity_Pa_s,
                  sc.water.gravity_m_s2, w.depth_m)
    gx = sc.gauge_x()
    gauges = Gauges(tuple(sc.gauges.names[: len(gx)]), np.array(gx, dtype=float))
    joint = Joint(math.atan(sc.contact.friction_coefficient), sc.contact.cohesion_Pa,
                  sc.contact.tensile_strength_Pa)
    return Scene(
        name=sc.meta.name,
        scenario=sc,
        water=water,
        wave=Wave(w.kind, w.theory, w.height_m, w.depth_m, w.crest_x_m),
        domain=(0.0, length),
        blocks=tuple(blocks),
        joint=joint,
        probes=build_probes(blocks, sc.probes.spacing_m),
        gauges=gauges,
        bed=_bed_profile(sc, ground),
        porous=porous,
        wall=wall,
        source_text=source_text,
    )


def load_scene(path, overrides: list[str] | None = None) -> Scene:
    """Read, validate and build: the one call every solver and the CLI use."""
    from services.scene.load import parse_scenario_text, read_scenario_text

    text = read_scenario_text(path)
    sc = parse_scenario_text(text, str(path), overrides)
    try:
        return build_scene(sc, text)
    except ScenarioError as exc:
        exc.source = str(path)
        raise
