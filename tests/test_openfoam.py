"""The OpenFOAM (interFoam v1912) model on small cases: mesh and porous zone, hydrostatics,
and the run-up of a solitary wave on a vertical wall. CI installs Debian's `openfoam`
(.ci/run); elsewhere these tests are skipped when interFoam is absent."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from services.fluid.models.openfoam.case import case_geometry, forchheimer_coefficients
from services.fluid.models.openfoam.environment import run_tool, unavailable_reason
from services.scene import load_scene

ROOT = Path(__file__).resolve().parents[1]
MISSING = unavailable_reason()
needs_openfoam = pytest.mark.skipif(
    MISSING is not None and not os.environ.get("CI"), reason=f"OpenFOAM: {MISSING}")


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


def test_paper_flume_geometry_follows_the_impermeable_ground() -> None:
    scene = load_scene(ROOT / "scenarios/paper-caisson.toml")
    g = case_geometry(scene, 0.5, 0.25)
    assert g.x_wall == pytest.approx(scene.wall.x)
    assert g.overtopping and g.y_mid == pytest.approx(scene.wall.y_top)
    # The porous layer is fluid: the mesh bottom at the wall is the core, 2 m below the berm.
    assert g.bottom[-1, 1] == pytest.approx(scene.wall.y_base - 2.0)
    assert np.all(np.diff(g.bottom[:, 0]) > 0)


@needs_openfoam
def test_paper_mesh_and_porous_zone(tmp_path: Path) -> None:
    """blockMesh builds the paper flume; the porous cellZone covers the layer's area."""
    from foamlib import FoamFieldFile

    from services.fluid.models.openfoam.run import OpenFoamRun

    scene = load_scene(ROOT / "scenarios/paper-caisson.toml")
    run = OpenFoamRun(scene, tmp_path / "case", dx=1.0, dy=0.5, window=0.05, duration=1.0)
    run.prepare()
    run_tool(["checkMesh"], run.case, "checkMesh")
    assert "Mesh OK" in (run.case / "log.checkMesh").read_text()
    run_tool(["postProcess", "-func", "writeCellVolumes", "-time", "0"], run.case, "vol")
    vol = np.asarray(FoamFieldFile(run.case / "0" / "V").internal_field, dtype=float)
    zone_area = vol[run.porous_cells].sum()  # one metre deep
    from services.scene.geometry import signed_area

    assert zone_area == pytest.approx(signed_area(scene.porous.polygon), rel=0.08)
    assert (run.case / "constant" / "fvOptions").exists()


@needs_openfoam
def test_hydrostatic_wall_pressure_and_solitary_run_up(tmp_path: Path) -> None:
    """Before the wave arrives the wall pressure is rho g (d - y) within 0.5%; the maximum
    run-up of an a/h = 0.2 solitary wave on a vertical wall is within 5% of the weakly
    nonlinear R/h = 2e + e^2/2 + 3e^3/4 (Su & Mirie 1980; Byatt-Smith 1971). 5700 cells."""
    from services.fluid.models.openfoam.model import OpenFoamModel

    scene = load_scene(ROOT / "scenarios/wall-flat.toml",
                       ["coupling.duration_s=9", "coupling.window_s=0.02",
                        "gauges.x_m=[8.0, 29.9]", "fluid.cell_size_m=0.2"])
    model = OpenFoamModel(scene, case_dir=tmp_path / "case", cell_height=0.04)
    try:
        pr = scene.probes
        front = model.run.front
        rho_g = scene.water.density * scene.water.gravity
        run_up, t, dt = -1.0, 0.0, 0.02
        saved = None
        while t < 9.0 - 1e-9:
            model.advance(t, dt)
            t += dt
            if abs(t - 2.0) < 1e-9:
                y = pr.points[front, 1]
                deep = y < scene.water.still_level - 0.1
                exact = rho_g * (scene.water.still_level - y[deep])
                got = model.probe_pressure()[front][deep]
                assert np.allclose(got, exact, rtol=5e-3), (got, exact)
            if abs(t - 5.0) < 1e-9:
                saved = (model.get_state(), model.probe_pressure().copy())
            run_up = max(run_up, float(model.eta_at(np.array([29.9]))[0]))
        e = scene.wave.height / scene.wave.depth
        theory = (2 * e + e**2 / 2 + 3 * e**3 / 4) * scene.wave.depth
        assert run_up == pytest.approx(theory, rel=0.05)
        # Rolling back re-reads the same sample.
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
    # Even when told to proceed, the model itself refuses to pretend its mesh moves.
    scene = load_scene(ROOT / "scenarios/wall-flat.toml", ['coupling.mode="two-way"',
                                                           "fluid.proceed_outside_validity=true"])
    with pytest.raises(ScenarioError) as err:
        FluidUnit("openfoam").setup(scene)
    assert err.value.key == "coupling.mode" and "one-way" in str(err.value)
