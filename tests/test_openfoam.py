"""The OpenFOAM (interFoam v1912) model: the flume it meshes, the mesh quality, still water
around the whole paper structure, elevation-independent open boundaries, and the solitary
run-up on a vertical wall. CI installs Debian's `openfoam` (.ci/run); elsewhere the tests that
run OpenFOAM are skipped when interFoam is absent."""

from __future__ import annotations

import math
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest
from shapely.geometry import Point, Polygon, box

from services.fluid.models.openfoam.case import forchheimer_coefficients
from services.fluid.models.openfoam.environment import foam_env, unavailable_reason
from services.fluid.models.openfoam.flume import build_flume, cell_sizes
from services.scene import load_scene
from services.scene.geometry import signed_area

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "scenarios/paper-caisson.toml"
MISSING = unavailable_reason()
needs_openfoam = pytest.mark.skipif(
    MISSING is not None and not os.environ.get("CI"), reason=f"OpenFOAM: {MISSING}")
SHAPES = ("cube", "accropod", "tetrapod")


def test_darcy_forchheimer_coefficients_reproduce_the_porous_law() -> None:
    """OpenFOAM's drag (mu d + rho |U| f / 2) U (v1912 halves f) equals the scene's law
    A U + B U|U| for the superficial velocity U (services/scene/porous.py; the flow itself is
    checked against SGN in tests/test_porous_law.py)."""
    for law in ("van_gent", "paper"):
        scene = load_scene(ROOT / "scenarios/paper-caisson.toml", [f'porous_layer.law="{law}"'])
        p = scene.porous
        d, f = forchheimer_coefficients(scene)
        mu, rho = scene.water.dynamic_viscosity, scene.water.density
        for u in (0.01, 0.3, 2.0, 7.5):
            ours = mu * d * u + rho * f / 2 * u * u
            assert ours == pytest.approx(p.A * u + p.B * u * u, rel=1e-13)


def test_resolution_presets_scale_by_sqrt2_and_resolve_a_unit_with_8_cells() -> None:
    """medium puts min(H/24, D/8) at the structure (0.25 m for the paper's 6 m wave and 2 m
    units: 8 cells a side) and 4 times that far away; coarse and fine are sqrt(2) apart;
    explicit sizes win."""
    sizes = {r: cell_sizes(load_scene(PAPER, [f'fluid.resolution="{r}"']))
             for r in ("coarse", "medium", "fine")}
    assert sizes["medium"].near == pytest.approx(0.25)
    assert 2.0 / sizes["medium"].near >= 8
    assert sizes["medium"].far == pytest.approx(1.0)
    assert sizes["coarse"].near / sizes["medium"].near == pytest.approx(math.sqrt(2))
    assert sizes["medium"].far / sizes["fine"].far == pytest.approx(math.sqrt(2))
    explicit = cell_sizes(load_scene(PAPER, ["fluid.openfoam_near_cell_m=0.3",
                                             "fluid.openfoam_far_cell_m=2.0"]))
    assert (explicit.near, explicit.far) == (0.3, 2.0)


@pytest.mark.parametrize("hd", [0.01, 0.02, 0.044, 0.1, 0.3, 0.5])
def test_beach_flume_holds_the_laboratory_run_up(hd: float) -> None:
    """Over a plain 1:19.85 beach the air space holds the run-up tongue: the domain top stands
    above still water by at least 1.1 times the laboratory run-up (Synolakis 1987, the fits of
    services/fluid/references/data.py), which for a small wave is several wave heights (the
    top was 2.5 H before: a wave of H/d = 0.02 runs up to about 4 H there)."""
    from services.fluid.references.data import SYNOLAKIS_BREAKING_HD, beach_runup
    scene = load_scene(ROOT / "scenarios/sloping-beach.toml", [f"wave.height_m={hd}"])
    fl = build_flume(scene, cell_sizes(scene), duration=20.0, t_hit=0.0)
    swl = scene.water.still_level
    lab = float(beach_runup(hd, 19.85, hd > SYNOLAKIS_BREAKING_HD)) * scene.wave.depth
    assert fl.y_top - swl >= 1.1 * lab
    assert fl.y_top - swl >= 2.5 * scene.wave.height
    assert fl.y_top - swl <= max(2.0 * lab, 2.5 * scene.wave.height)  # not grossly tall


@pytest.mark.parametrize("shape", SHAPES)
def test_paper_flume_holds_the_whole_structure(shape: str) -> None:
    """The fluid reaches from the inlet past the scene's end, over the crest and around every
    armour unit, up to 1.25 times the run-up estimate (about 18 m) above still water; every
    exposed block outline is a patch of its own; the overtopping section stands on the
    caisson's rear crest edge."""
    scene = load_scene(PAPER, [f'armour.shape="{shape}"'])
    fl = build_flume(scene, cell_sizes(scene), duration=25.0, t_hit=11.6)
    fluid = fl.fluid
    swl, wall = scene.water.still_level, scene.wall
    assert fl.x_in == 0.0 and fl.x_out > scene.domain[1] + 50.0  # no reflection in 25 s
    assert fl.y_top == pytest.approx(swl + 1.25 * 17.88, abs=0.05)
    assert fl.section == pytest.approx((wall.x + wall.width, wall.y_top, fl.y_top))
    assert fluid.contains(Point(wall.x + wall.width / 2, wall.y_top + 1.0))  # over the crest
    assert fluid.contains(Point(scene.domain[1] - 1.0, swl - 1.0))  # harbour water
    arm = [b for b in scene.blocks if b.kind == "armour"]
    for b in arm:  # every unit is solid in the mesh; water reaches the outer ones
        assert not fluid.contains(Point(*b.centroid))
        if b.name != "unit2":  # the middle of the bottom row may be sealed by its neighbours
            assert fluid.distance(Polygon(b.vertices)) < fl.tolerance, b.name
    assert set(fl.walls) == {"caisson", *(b.name for b in arm)}
    # the porous layer is fluid, a zone of its own with the layer's whole area
    assert fl.regions["porous"].area == pytest.approx(signed_area(scene.porous.polygon),
                                                      rel=1e-6)


@needs_openfoam
@pytest.mark.parametrize("shape", SHAPES)
def test_paper_mesh_passes_checkmesh_with_8_cells_along_a_unit_side(shape: str, tmp_path) -> None:
    """The cut-cell mesh at the default (medium) resolution: checkMesh reports no failed
    check; a cube's 2 m top carries at least 8 faces (0.25 m cells), a sloped side of an
    accropod or tetrapod at least one face per two cell diagonals; the porous cellZone holds
    exactly the layer's area; a row of faces lies on the still water level."""
    from services.fluid.models.openfoam.case import write_settings
    from services.fluid.models.openfoam.mesh import mesh_flume

    scene = load_scene(PAPER, [f'armour.shape="{shape}"'])
    fl = build_flume(scene, cell_sizes(scene), duration=5.0, t_hit=11.6)
    (tmp_path / "0").mkdir()
    write_settings(tmp_path, scene.water, 1.0, 0.05, max_courant=0.4, functions={})
    mesh, report = mesh_flume(tmp_path, fl)
    log = (tmp_path / "log.checkMesh").read_text()
    assert report.check_ok and "Failed" not in log and "***" not in log
    near = fl.sizes.near
    assert near == pytest.approx(0.25)
    from shapely.geometry import LineString

    for name in fl.walls:
        if name == "caisson" or name not in mesh.patches:
            continue
        seg = mesh.face_segments(mesh.patch_faces(name))
        mids = [Point(*m) for m in 0.5 * (seg[:, 0] + seg[:, 1])]
        v = scene.blocks[scene.block_index(name)].vertices
        for a, b in zip(v, np.roll(v, -1, axis=0), strict=True):
            edge = LineString([a, b])
            wet = Polygon(fl.fluid.exterior).buffer(fl.tolerance).intersection(edge).length
            if wet < 1.0:
                continue  # a short or a buried side
            faces = sum(edge.distance(m) < fl.tolerance for m in mids)
            # a face spans at most a cell's diagonal, two where a small cut piece joined
            # a neighbour: at least wet / (2 sqrt(2) near) faces along a sloped side
            assert faces >= math.floor(wet / (2 * math.sqrt(2) * near)), (name, wet, faces)
    if shape == "cube":
        top = scene.blocks[scene.block_index("unit6")].vertices[:, 1].max()
        seg = mesh.face_segments(mesh.patch_faces("unit6"))
        on_top = np.all(np.abs(seg[:, :, 1] - top) < fl.tolerance, axis=1)
        assert on_top.sum() >= 8
    cells = mesh.cell_polygons()
    zone = sum(abs(signed_area(cells[c])) for c in mesh.cell_zones["porous"])
    # within 1e-4: measured 4.3e-5 (0.0009 m^2 of 20.47) since small cut cells merge up to
    # 0.3 of their box (mesh.MERGE_FRACTION), 1e-7 when they merged up to 0.15
    assert zone == pytest.approx(signed_area(scene.porous.polygon), rel=1e-4)
    ys = np.concatenate([c[:, 1] for c in cells])
    assert np.any(np.abs(ys - scene.water.still_level) < 1e-9)


@needs_openfoam
def test_still_water_every_probe_of_the_paper_structure_is_hydrostatic(tmp_path) -> None:
    """No wave near the structure for 3 s (the paper's wave is still far away): every probe
    the scene lays on the caisson and on all six armour units, sampled from its patch or
    interpolated where the face rests on the mound or on another unit, reads
    rho g (d - y) within 1% or 300 Pa, and the gauges the wave has not reached (P1 behind its
    crest, P6 behind the caisson) read still water within 1 cm. This shows the sampling
    reaches every patch, default (medium) resolution."""
    from services.fluid.models.openfoam.model import OpenFoamModel

    # OpenFOAM's t = 0 is scenario time 6.3 s (the exact wave starts where its front has
    # decayed to 1e-3 at the inlet): 10 s of scenario time run it for 3.7 s
    scene = load_scene(PAPER, ["coupling.duration_s=10.0", "coupling.window_s=0.1"])
    model = OpenFoamModel(scene, case_dir=tmp_path / "case")
    try:
        t = 0.0
        while t < 10.0 - 1e-9:
            model.advance(t, 0.1)
            t += 0.1
        assert t - model.run.t_offset > 3.0  # OpenFOAM ran for more than 3 s
        pr = scene.probes
        exact = scene.water.density * scene.water.gravity * np.clip(
            scene.water.still_level - pr.points[:, 1], 0.0, None)
        got = model.probe_pressure()
        err = np.abs(got - exact)
        assert np.all(err <= np.maximum(300.0, 0.01 * exact)), err.max()
        units = {scene.blocks[i].name for i in pr.block}
        assert units == {"caisson", *(f"unit{k}" for k in range(1, 7))}
        s = model.run.sampling
        assert s.sampled.sum() > pr.count / 2 and (~s.sampled).any()  # both kinds checked
        from services.fluid.models.solitary import wave_of

        # the gauges the incident wave has not reached yet (its front under 1 mm there)
        calm = np.abs(wave_of(scene).eta(scene.gauges.x, t)) < 1e-3
        assert calm.sum() >= 2
        assert np.all(np.abs(model.eta_at(scene.gauges.x)[calm]) < 0.01)
    finally:
        model.close()


def _spill(case: Path, floor: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A 0.5 m deep reservoir on a 0.5 m step (x < 3 m) empties over the step's edge onto a
    floor and out through an open end; samples the discharge over the edge and U at three
    points. Everything is shifted by `floor` in y."""
    from services.fluid.models.openfoam import case as fc
    from services.fluid.models.openfoam.flume import CellSizes, Flume
    from services.fluid.models.openfoam.mesh import fraction_below, mesh_flume
    from services.fluid.models.openfoam.probes import ProbeFile
    from services.scene.model import Water

    (case / "0").mkdir(parents=True)
    length, top, step_x, step_h, h = 6.0, floor + 1.2, 3.0, 0.5, 0.1
    step = box(-1, floor - 1, step_x, floor + step_h)
    fl = Flume(0.0, length, top, {"seaward": box(0, floor, length, top).difference(step)},
               {"step": step, "bottom": box(-1, floor - 1, length + 1, floor)}, ("step",), {},
               (step_x, floor + step_h, top), CellSizes.of(h, h), 1e-3,
               floor + step_h, (0.0, 0.0), y_bottom=floor)
    water = Water(1000.0, 1e-3, 9.81, floor + step_h)
    points = np.array([[4.5, floor + 0.05], [5.5, floor + 0.05], [3.05, floor + 0.6]])
    fn = {"over": fc.section_flux("overtopping", 0.02),
          "probe": fc.cell_probes(points, 0.02, ("U",))}
    fc.write_settings(case, water, 2.0, 0.02, max_courant=0.4, functions=fn)
    mesh, _ = mesh_flume(case, fl)
    cells = mesh.cell_polygons()
    x_c = np.array([c[:, 0].mean() for c in cells])
    alpha = np.where(x_c < 2.0, fraction_below(cells, lambda x: np.full_like(x, floor + 1.0)),
                     0.0)
    kinds = {p: "slip" for p in mesh.patches if p != "frontAndBack"}
    kinds.update({"step": "wall", "atmosphere": "open", "outlet": "open"})
    fc.write_initial_fields(case, kinds, alpha, np.zeros((len(cells), 3)))
    with open(case / "log.interFoam", "w") as log:
        subprocess.run(["interFoam"], cwd=case, env=foam_env(), stdout=log,
                       stderr=subprocess.STDOUT, check=True, timeout=600)
    q = ProbeFile(case / "postProcessing/over/0/surfaceFieldValue.dat", 2)
    u = ProbeFile(case / "postProcessing/probe/0/U", len(points), vector=True)
    q.poll()
    u.poll()
    return np.array(q.times), np.array([r[0] for r in q.rows]), np.array(u.rows)


@needs_openfoam
def test_spill_over_a_step_is_the_same_at_any_elevation(tmp_path) -> None:
    """The open boundaries fix the pressure, not p_rgh: the same spill with its floor at 0 m
    and at 16 m (the paper's crest height) gives the same discharge over the step and the
    same velocities within 2%. (With p_rgh = 0 on the open patches, as before, the 16 m case
    lost half its discharge: water leaving there saw p = -rho g y.)"""
    t0, q0, u0 = _spill(tmp_path / "floor0", 0.0)
    t1, q1, u1 = _spill(tmp_path / "floor16", 16.0)
    assert np.allclose(t0, t1) and q0.max() > 0.2  # m^3/s per m: the reservoir does spill
    assert np.abs(q1 - q0).max() <= 0.02 * q0.max()
    assert np.abs(u1 - u0).max() <= 0.02 * np.abs(u0).max()
    assert np.trapezoid(q1, t1) == pytest.approx(np.trapezoid(q0, t0), rel=0.02)


@needs_openfoam
def test_solitary_run_up_on_a_vertical_wall(tmp_path) -> None:
    """The maximum run-up of an a/h = 0.2 solitary wave on a vertical wall is within 5% of
    the weakly nonlinear R/h = 2e + e^2/2 + 3e^3/4 (Su & Mirie 1980; Byatt-Smith 1971);
    rolling back re-reads the same sample."""
    from services.fluid.models.openfoam.model import OpenFoamModel

    scene = load_scene(ROOT / "scenarios/wall-flat.toml",
                       ["coupling.duration_s=9", "coupling.window_s=0.02",
                        "gauges.x_m=[8.0, 29.95]", "fluid.openfoam_near_cell_m=0.025",
                        "fluid.openfoam_far_cell_m=0.1"])
    model = OpenFoamModel(scene, case_dir=tmp_path / "case")
    try:
        run_up, t, dt = -1.0, 0.0, 0.02
        saved = None
        while t < 9.0 - 1e-9:
            model.advance(t, dt)
            t += dt
            if abs(t - 5.0) < 1e-9:
                saved = (model.get_state(), model.probe_pressure().copy())
            run_up = max(run_up, float(model.eta_at(np.array([29.95]))[0]))
        e = scene.wave.height / scene.wave.depth
        theory = (2 * e + e**2 / 2 + 3 * e**3 / 4) * scene.wave.depth
        assert run_up == pytest.approx(theory, rel=0.05)
        model.set_state(saved[0])
        assert np.array_equal(model.probe_pressure(), saved[1])
    finally:
        model.close()


def test_openfoam_is_one_way_only() -> None:
    """The OpenFOAM mesh does not follow the caisson: two-way coupling is refused clearly."""
    from services.fluid.unit import FluidUnit
    from services.scene.errors import ScenarioError

    scene = load_scene(ROOT / "scenarios/wall-flat.toml", ['coupling.mode="two-way"'])
    with pytest.raises(ScenarioError) as err:
        FluidUnit("openfoam").setup(scene)
    assert err.value.key == "fluid.model" and "two-way coupling" in str(err.value)
    scene = load_scene(ROOT / "scenarios/wall-flat.toml", ['coupling.mode="two-way"',
                                                           "fluid.proceed_outside_validity=true"])
    with pytest.raises(ScenarioError) as err:
        FluidUnit("openfoam").setup(scene)
    assert err.value.key == "coupling.mode" and "one-way" in str(err.value)

