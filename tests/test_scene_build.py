"""Scene building: every example scenario, exact block measures, probes on their edges."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from shapely.geometry import Point, Polygon

from services.scene import load_scene, parse_scenario_text
from services.scene.builder import build_scene
from services.scene.geometry import centroid, signed_area
from services.scene.shapes import SHAPES, unit_section

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = sorted((ROOT / "scenarios").glob("*.toml"))


@pytest.mark.parametrize("path", SCENARIOS, ids=lambda p: p.stem)
def test_every_example_scenario_builds(path: Path) -> None:
    scene = load_scene(path)
    assert scene.n_blocks >= 1
    assert all(b.area > 0 for b in scene.blocks)
    assert scene.gauges.count == len(scene.gauges.x)
    assert np.all(np.diff(scene.bed[:, 0]) >= 0)


def test_validation_scenes_build() -> None:
    """The three non-paper scenes the validation needs: flat channel, plain beach, wall only."""
    flat = load_scene(ROOT / "scenarios/flat-channel.toml")
    assert [b.kind for b in flat.blocks] == ["seabed"] and flat.wall is None
    assert np.allclose(flat.bed[:, 1], 0.0)
    beach = load_scene(ROOT / "scenarios/sloping-beach.toml")
    assert beach.wall is None and beach.porous is None
    b = beach.scenario.beach
    x = b.toe_x_m + 10.0
    assert beach.bed_level(x) == pytest.approx(10.0 / b.slope, rel=1e-12)
    wall = load_scene(ROOT / "scenarios/wall-flat.toml")
    assert wall.wall is not None and wall.porous is None
    assert wall.blocks[wall.wall.block].fixed and wall.wall.y_base == 0.0
    assert wall.wall.x == pytest.approx(30.0)


def _exact_cube(h: float) -> tuple[float, np.ndarray]:
    return h * h, np.array([0.0, h / 2])


@pytest.mark.parametrize("shape", sorted(SHAPES))
@pytest.mark.parametrize("height", [0.5, 2.0, 3.7])
def test_unit_section_area_and_centroid_are_exact(shape: str, height: float) -> None:
    """Shoelace area/centroid against an independent triangle-fan computation and shapely."""
    v = unit_section(shape, height)
    area = signed_area(v)
    assert area > 0, "sections are counter-clockwise"
    # Independent: fan triangulation from an arbitrary origin (valid for concave polygons).
    o = np.array([0.3, -0.7])
    a_tot, m = 0.0, np.zeros(2)
    for k in range(len(v)):
        p, q = v[k] - o, v[(k + 1) % len(v)] - o
        a = 0.5 * (p[0] * q[1] - p[1] * q[0])
        a_tot += a
        m += a * (p + q) / 3.0
    assert area == pytest.approx(a_tot, rel=1e-13)
    assert np.allclose(centroid(v), m / a_tot + o, rtol=0, atol=1e-12 * height)
    poly = Polygon(v)
    assert poly.is_valid
    assert poly.area == pytest.approx(area, rel=1e-12)
    assert np.allclose(centroid(v), [poly.centroid.x, poly.centroid.y], atol=1e-12 * height)
    assert v[:, 1].min() == pytest.approx(0.0, abs=1e-12)
    if shape != "accropod":  # the accropod is laid on its most stable face (shapes.py)
        assert v[:, 1].max() == pytest.approx(height, rel=1e-12)
    # It rests: the centroid lies above the span of the points on the ground.
    feet = v[np.abs(v[:, 1]) < 1e-9 * height, 0]
    assert feet.min() < centroid(v)[0] < feet.max()
    if shape == "cube":
        a_ex, c_ex = _exact_cube(height)
        assert area == pytest.approx(a_ex, rel=1e-15)
        assert np.allclose(centroid(v), c_ex, atol=1e-15)
    else:
        assert not poly.equals(poly.convex_hull), f"{shape} must be concave"


def test_concave_shapes_have_plausible_volume_ratio() -> None:
    """Area of the section / H^2: the open shapes are clearly lighter than a cube's (1.0),
    yet solid enough to be one block (their 3D volumes are 0.28-0.34 H^3, Rock Manual)."""
    for shape in ("accropod", "tetrapod"):
        ratio = signed_area(unit_section(shape, 1.0))
        assert 0.4 < ratio < 0.8, (shape, ratio)


@pytest.mark.parametrize("shape", sorted(SHAPES))
def test_paper_scene_blocks_are_measured_exactly(shape: str) -> None:
    scene = load_scene(ROOT / "scenarios/paper-caisson.toml", [f"armour.shape={shape}"])
    for b in scene.blocks:
        poly = Polygon(b.vertices)
        assert b.area == pytest.approx(poly.area, rel=1e-12)
        assert np.allclose(b.centroid, [poly.centroid.x, poly.centroid.y], atol=1e-9)
    cais = scene.blocks[scene.block_index("caisson")]
    c = scene.scenario.caisson
    assert cais.area == pytest.approx(c.height_m * c.width_m, rel=1e-14)
    assert cais.mass == pytest.approx(c.height_m * c.width_m * 2400.0, rel=1e-14)


@pytest.mark.parametrize("shape", sorted(SHAPES))
def test_armour_units_start_apart_and_supported(shape: str) -> None:
    scene = load_scene(ROOT / "scenarios/paper-caisson.toml", [f"armour.shape={shape}"])
    units = [b for b in scene.blocks if b.kind == "armour"]
    assert len(units) == 6
    polys = [Polygon(b.vertices) for b in scene.blocks]
    for i in range(len(polys)):
        for j in range(i):
            if scene.blocks[i].fixed and scene.blocks[j].fixed:
                continue
            assert polys[i].intersection(polys[j]).area < 1e-9
    # Each unit rests within a few gaps of something below it.
    gap = scene.scenario.armour.gap_m
    for k, u in enumerate(units):
        others = [p for i, p in enumerate(polys) if scene.blocks[i] is not u]
        dist = min(Polygon(u.vertices).distance(p) for p in others)
        assert dist <= gap, f"unit {k + 1} floats {dist} m above its support"
    # All behind the caisson.
    rear = scene.wall.x + scene.wall.width
    assert all(u.vertices[:, 0].min() >= rear for u in units)


@pytest.mark.parametrize("shape", sorted(SHAPES))
def test_probes_lie_on_their_edges_with_outward_unit_normals(shape: str) -> None:
    scene = load_scene(ROOT / "scenarios/paper-caisson.toml", [f"armour.shape={shape}"])
    pr = scene.probes
    assert pr.count > 0
    assert np.allclose(np.linalg.norm(pr.normals, axis=1), 1.0, atol=1e-14)
    for i in range(pr.count):
        b = scene.blocks[pr.block[i]]
        v = b.vertices
        p0, p1 = v[pr.edge[i]], v[(pr.edge[i] + 1) % len(v)]
        expect = p0 + pr.t[i] * (p1 - p0)
        assert np.allclose(pr.points[i], expect, atol=1e-12)
        d = p1 - p0
        assert abs(np.dot(pr.normals[i], d)) < 1e-12 * np.linalg.norm(d)
        # A point just outside along the normal is outside the block (outward normal).
        mid = p0 + 0.5 * d
        eps = 1e-6 * b.size
        assert not Polygon(v).contains(Point(*(mid + eps * pr.normals[i])))
        assert Polygon(v).contains(Point(*(mid - eps * pr.normals[i])))
    # Spacing respected and tributary lengths add up to each loaded block's perimeter.
    spacing = scene.scenario.probes.spacing_m
    for bi in np.unique(pr.block):
        v = scene.blocks[bi].vertices
        perim = np.linalg.norm(np.roll(v, -1, axis=0) - v, axis=1).sum()
        sel = pr.block == bi
        assert pr.length[sel].sum() == pytest.approx(perim, rel=1e-12)
        assert pr.length[sel].max() <= spacing * (1 + 1e-12)
    loaded = {scene.blocks[i].kind for i in np.unique(pr.block)}
    assert loaded == {"caisson", "armour"}


def test_porous_layer_geometry_and_forchheimer_coefficients() -> None:
    """van Gent's (1995) coefficients for the superficial velocity evaluated by hand (the
    law of services/scene/porous.py, tested further in tests/test_porous_law.py); the layer
    has the scenario's thickness on the berm."""
    scene = load_scene(ROOT / "scenarios/paper-caisson.toml")
    p = scene.porous
    assert p is not None
    sc = scene.scenario
    n, d50 = 0.49, 1.0
    mu, rho = 1.0e-3, 1025.0
    a_hand = 1000.0 * (1 - n) ** 2 / n**3 * mu / d50**2
    b_hand = 1.1 * (1 + 7.5 / p.keulegan_carpenter) * (1 - n) / n**3 * rho / d50
    assert p.law.law == "van_gent"
    assert p.A == pytest.approx(a_hand, rel=1e-14) and p.law.linear == p.A
    assert p.B == pytest.approx(b_hand, rel=1e-14) and p.law.quadratic == p.B
    assert p.added_mass == pytest.approx(0.34 * (1 - n) / n, rel=1e-14)
    # On the berm (just seaward of the wall) the layer spans mound top - T .. mound top.
    x = scene.wall.x - 1.0
    top = np.interp(x, p.top[:, 0], p.top[:, 1])
    bot = np.interp(x, p.bottom[:, 0], p.bottom[:, 1])
    assert top == pytest.approx(sc.mound.height_m, abs=1e-9)
    assert top - bot == pytest.approx(sc.porous_layer.thickness_m, abs=1e-9)
    # On the slope the thickness measured normal to it is T: vertical thickness T / cos(beta).
    beta = np.arctan(1.0 / sc.mound.seaward_slope)
    toe = scene.wall.x - sc.mound.seaward_berm_m - sc.mound.seaward_slope * sc.mound.height_m
    x = toe + 5.0
    top = np.interp(x, p.top[:, 0], p.top[:, 1])
    bot = np.interp(x, p.bottom[:, 0], p.bottom[:, 1])
    assert top - bot == pytest.approx(min(top, sc.porous_layer.thickness_m / np.cos(beta)),
                                      rel=1e-9)


def test_explicit_positions_and_bed_profile() -> None:
    text = (ROOT / "scenarios/paper-caisson.toml").read_text()
    sc = parse_scenario_text(text)
    x_rear = sc.caisson_x() + sc.caisson.width_m
    pos = [(x_rear + 1.5 + 2.1 * k, 3.0 + 1.0 + 1e-3) for k in range(6)]
    sc2 = sc.model_copy(update={"armour": sc.armour.model_copy(update={"positions_m": pos})})
    scene = build_scene(sc2)
    cents = np.array([b.centroid for b in scene.blocks if b.kind == "armour"])
    assert np.allclose(cents, pos, atol=1e-12)
    # The bed follows the mound: flat seabed, 1:2 slope, crest.
    toe = sc.caisson_x() - 6.0 - 2.0 * 3.0
    assert scene.bed_level(toe - 1.0) == pytest.approx(0.0)
    assert scene.bed_level(toe + 2.0) == pytest.approx(1.0)
    assert scene.bed_level(sc.caisson_x() - 0.5) == pytest.approx(3.0)


@pytest.mark.parametrize("path", SCENARIOS, ids=lambda p: p.stem)
def test_resolved_scenario_round_trips_through_toml(path: Path) -> None:
    from services.scene.load import load_scenario, scenario_to_toml

    sc = load_scenario(path, ["armour.shape=tetrapod"] if "paper" in path.stem else [])
    assert parse_scenario_text(scenario_to_toml(sc)) == sc


@pytest.mark.parametrize("shape", sorted(SHAPES))
def test_slope_layout_lays_units_along_the_ground_behind_the_caisson(shape: str) -> None:
    """armour.layout = "slope" (the paper scenario's): one layer from the caisson's rear face
    over the berm, down the 1:2 shoreward slope and on to the seabed. Each unit lies within
    gap/2 (+1 um) of the ground, touches no other block, bridges neither the berm edge nor
    the toe, and a cube on the slope is turned to lie flat on it (atan(1/2) = 26.57 deg)."""
    scene = load_scene(ROOT / "scenarios/paper-caisson.toml", [f"armour.shape={shape}"])
    assert scene.scenario.armour.layout == "slope"
    sc = scene.scenario
    gap = sc.armour.gap_m
    ground = [Polygon(b.vertices) for b in scene.blocks if b.kind in ("mound", "seabed")]
    units = [b for b in scene.blocks if b.kind == "armour"]
    rear = scene.wall.x + scene.wall.width
    x_edge = rear + sc.mound.shoreward_berm_m
    x_toe = x_edge + sc.mound.shoreward_slope * sc.mound.height_m
    where = set()
    for k, u in enumerate(units):
        p = Polygon(u.vertices)
        assert min(p.distance(g) for g in ground) == pytest.approx(gap / 2, abs=1e-6), k
        for v in units[:k]:
            assert p.distance(Polygon(v.vertices)) >= gap / 2 - 1e-9
        lo, hi = u.vertices[:, 0].min(), u.vertices[:, 0].max()
        part = "berm" if hi <= x_edge + 1e-9 else "slope" if lo >= x_edge - 1e-9 and \
            u.centroid[0] < x_toe else "seabed"
        where.add(part)
        if part == "seabed":
            assert lo >= x_toe - 1e-9, f"unit {k + 1} bridges the toe"
        if part == "slope" and shape == "cube":
            e = np.diff(np.vstack([u.vertices, u.vertices[:1]]), axis=0)
            ang = np.degrees(np.arctan2(e[:, 1], e[:, 0])) % 90.0
            assert np.allclose(ang, 90.0 - np.degrees(np.arctan(0.5)), atol=1e-6)
    assert "slope" in where and units[0].vertices[:, 0].min() >= rear


def test_slope_layout_with_touching_units() -> None:
    """armour.gap_m = 0 (units touching their support and each other at the start) is laid
    out, each unit on the ground to within 1 um and overlapping nothing: the search for the
    lowest clear position used to start from a step of the gap and, at 0, never grew
    (cosim scene hung; found by tests/test_scene_fuzz.py)."""
    scene = load_scene(ROOT / "scenarios/paper-caisson.toml", ["armour.gap_m=0.0"])
    ground = [Polygon(b.vertices) for b in scene.blocks if b.kind in ("mound", "seabed")]
    units = [Polygon(b.vertices) for b in scene.blocks if b.kind == "armour"]
    assert len(units) == scene.scenario.armour.count
    for k, p in enumerate(units):
        assert min(p.distance(g) for g in ground) < 1e-6, k
        assert all(p.intersection(g).area < 1e-9 for g in ground), k
        assert all(p.intersection(q).area < 1e-9 for q in units[:k]), k
