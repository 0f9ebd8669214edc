"""fluid.turbulence: the RAS option of the OpenFOAM case (k-omega SST, k-epsilon).

The written dictionaries name the model and give every patch a boundary condition; a tiny
tank with a block and a porous zone runs with each model; in still water k stays at its seed
(nothing produces turbulence in water at rest, so the answer is known: k does not grow),
under a collapsing water column k grows far above it (the model is on); the TKE reader of the
paper study reads the field written at the time asked for."""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest
from foamlib import FoamFile
from shapely.geometry import box

from services.fluid.models.openfoam import case as fc
from services.fluid.models.openfoam import turbulence as turb
from services.fluid.models.openfoam.environment import foam_env, unavailable_reason
from services.scene import load_scene
from services.scene.errors import ScenarioError

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "scenarios/paper-caisson.toml"
MISSING = unavailable_reason()
needs_openfoam = pytest.mark.skipif(
    MISSING is not None and not os.environ.get("CI"), reason=f"OpenFOAM: {MISSING}")


def test_default_is_laminar_and_a_bad_model_names_the_key() -> None:
    scene = load_scene(PAPER)
    assert scene.scenario.fluid.turbulence == "laminar"
    assert load_scene(PAPER, ['fluid.turbulence="kEpsilon"']).scenario.fluid.turbulence == \
        "kEpsilon"
    with pytest.raises(ScenarioError) as err:
        load_scene(PAPER, ['fluid.turbulence="kOmega"'])
    assert "fluid.turbulence" in str(err.value)
    assert "kOmegaSST" in str(err.value)


def test_free_stream_follows_the_intensity_and_length_scale() -> None:
    """k = 3/2 (I U)^2, omega = sqrt(k) / (C_mu^1/4 l), epsilon = C_mu k omega, nut = k / omega
    with I = 0.1 % of sqrt(g d) and l = 0.1 % of d."""
    d, g = 16.0, 9.81
    fs = turb.free_stream(d, g)
    u, length = np.sqrt(g * d), 1e-3 * d
    assert fs.k == pytest.approx(1.5 * (1e-3 * u) ** 2)
    assert fs.omega == pytest.approx(np.sqrt(fs.k) / (0.09**0.25 * length))
    assert fs.epsilon == pytest.approx(0.09 * fs.k * fs.omega)
    assert fs.nut == pytest.approx(6.7e-7 * np.sqrt(g) * d**1.5, rel=0.01)


def _tank(case: Path, model: str, water: str) -> dict[str, str]:
    """A 2 m x 1 m tank (5 cm cells, about 800 cells) with a wall block on its floor and a
    porous zone (the paper's Darcy-Forchheimer law) beside it; `water` is "still" (0.5 m
    deep everywhere) or "column" (a 0.6 m high column at x < 0.5 m, dry elsewhere).
    Runs 1 s of interFoam with the RAS model and writes the fields at 0.5 s."""
    from services.fluid.models.openfoam.flume import CellSizes, Flume
    from services.fluid.models.openfoam.mesh import fraction_below, mesh_flume
    from services.scene.model import Water

    (case / "0").mkdir(parents=True)
    length, top, h = 2.0, 1.0, 0.05
    block = box(1.5, 0.0, 1.7, 0.2)
    porous = box(0.9, 0.0, 1.3, 0.3)
    fluid = box(0, 0, length, top).difference(block)
    fl = Flume(0.0, length, top, {"seaward": fluid.difference(porous), "porous": porous},
               {"block": block, "bottom": box(-1, -1, length + 1, 0.0)}, ("block",), {},
               None, CellSizes.of(h, h), 1e-3, 0.5, (0.0, 0.0), y_bottom=0.0)
    water_props = Water(1000.0, 1e-3, 9.81, 0.5)
    fields = ("U", "alpha.water", *turb.field_names(model))
    fn = {"writeAt": turb.write_fields_at(0.5, 0.05, fields)}
    fc.write_settings(case, water_props, 1.0, 0.05, max_courant=0.4, functions=fn,
                      turbulence=model)
    mesh, _ = mesh_flume(case, fl)
    cells = mesh.cell_polygons()
    level = 0.5 if water == "still" else 0.6
    alpha = fraction_below(cells, lambda x: np.full_like(x, level))
    if water == "column":
        alpha = np.where(np.array([c[:, 0].mean() for c in cells]) < 0.5, alpha, 0.0)
    kinds = {p: "slip" for p in mesh.patches if p != "frontAndBack"}
    kinds.update({"block": "wall", "atmosphere": "open"})
    fc.write_initial_fields(case, kinds, alpha, np.zeros((len(cells), 3)))
    fc.write_hydrostatic_reference(case, 0.5)
    fc.write_porosity(case, load_scene(PAPER))  # only its porous law and water are used
    turb.write_fields(case, model, kinds, turb.free_stream(0.5, 9.81))
    (case / "cosim-case.json").write_text(json.dumps({"t_offset_s": 10.0}))
    return kinds


def test_written_dictionaries_name_the_model_and_cover_every_patch(tmp_path) -> None:
    kinds = {"inlet": "slip", "bottom": "slip", "block": "wall", "atmosphere": "open"}
    fs = turb.free_stream(0.5, 9.81)
    for model in turb.RAS_MODELS:
        case = tmp_path / model
        fc.write_settings(case, load_scene(PAPER).water, 1.0, 0.05, max_courant=0.4,
                          functions={}, turbulence=model)
        (case / "0").mkdir()
        turb.write_fields(case, model, kinds, fs)
        props = FoamFile(case / "constant/turbulenceProperties")
        assert props["simulationType"] == "RAS"
        assert props["RAS", "RASModel"] == model and props["RAS", "turbulence"] is True
        second = "omega" if model == "kOmegaSST" else "epsilon"
        div = FoamFile(case / "system/fvSchemes")["divSchemes"]
        assert "div(phi,k)" in div and f"div(phi,{second})" in div
        assert '"(k|omega|epsilon).*"' in FoamFile(case / "system/fvSolution")["solvers"]
        walls = {"k": "kqRWallFunction", "omega": "omegaWallFunction",
                 "epsilon": "epsilonWallFunction", "nut": "nutkWallFunction"}
        for name in ("k", second, "nut"):
            bf = FoamFile(case / "0" / name)["boundaryField"]
            assert set(bf) == {*kinds, "frontAndBack"}
            assert bf["block"]["type"] == walls[name]
            assert bf["frontAndBack"]["type"] == "empty"
            if name != "nut":
                assert bf["atmosphere"]["type"] == "inletOutlet"
                assert bf["inlet"]["type"] == "zeroGradient"
    laminar = tmp_path / "laminar"
    fc.write_settings(laminar, load_scene(PAPER).water, 1.0, 0.05, max_courant=0.4,
                      functions={})
    assert FoamFile(laminar / "constant/turbulenceProperties")["simulationType"] == "laminar"
    assert "wallDist" not in FoamFile(laminar / "system/fvSchemes")


def _run(case: Path) -> None:
    with open(case / "log.interFoam", "w") as log:
        subprocess.run(["interFoam"], cwd=case, env=foam_env(), stdout=log,
                       stderr=subprocess.STDOUT, check=True, timeout=600)


def _k(case: Path, time: str) -> np.ndarray:
    from foamlib import FoamFieldFile

    return np.asarray(FoamFieldFile(case / time / "k").internal_field, float)


@needs_openfoam
@pytest.mark.parametrize("model", turb.RAS_MODELS)
def test_still_water_stays_still(model: str, tmp_path) -> None:
    """Water at rest over a block and through a porous zone: no mean shear, so no production
(the expected answer):
    k stays finite, non-negative and at most its seed (it decays), the velocity stays under
    1 cm/s; the fields are written at the asked time and read_tke finds them by scenario
    time (OpenFOAM time + the case's t_offset)."""
    from foamlib import FoamFieldFile

    from orchestrator.studies.paper import read_tke

    case = tmp_path / "still"
    _tank(case, model, "still")
    _run(case)
    k0 = turb.free_stream(0.5, 9.81).k
    for time in ("0.5", "1"):
        k = _k(case, time)
        assert np.all(np.isfinite(k)) and k.min() >= 0.0
        assert k.max() <= 1.01 * k0, (time, k.max() / k0)
    u = np.asarray(FoamFieldFile(case / "1" / "U").internal_field, float)
    alpha = np.asarray(FoamFieldFile(case / "1" / "alpha.water").internal_field, float)
    assert np.abs(u[alpha > 0.5]).max() < 0.01
    assert f"Selecting RAS turbulence model {model}" in (case / "log.interFoam").read_text()
    f = read_tke(case, 10.5)
    assert float(f["time_s"]) == pytest.approx(10.5)
    assert f["k"].shape == f["x"].shape and np.allclose(f["k"], _k(case, "0.5"))


@needs_openfoam
@pytest.mark.parametrize("model", turb.RAS_MODELS)
def test_collapsing_column_produces_turbulence(model: str, tmp_path) -> None:
    """A 0.6 m water column collapsing onto the block and through the porous zone: sheared
    flow, so k grows far above its seed (the model is switched on and coupled), and stays
    finite and non-negative; the block's wall function and the porous drag run with it."""
    case = tmp_path / "column"
    _tank(case, model, "column")
    _run(case)
    k0 = turb.free_stream(0.5, 9.81).k
    k = _k(case, "1")
    assert np.all(np.isfinite(k)) and k.min() >= 0.0
    assert k.max() > 100.0 * k0
    assert np.all(np.isfinite(_k(case, "0.5")))


def test_write_times_outside_the_run_are_refused() -> None:
    """A field write time before OpenFOAM's start (the wave's start time) or after the end
    is a scenario error naming fluid.write_times_s; the run's last time is accepted."""
    from services.fluid.models.openfoam.flume import cell_sizes
    from services.fluid.models.openfoam.run import OpenFoamRun

    if MISSING is not None:
        pytest.skip(f"OpenFOAM: {MISSING}")
    for t in (1.0, 99.0):
        scene = load_scene(PAPER, ["coupling.duration_s=25.0", f"fluid.write_times_s=[{t}]"])
        with pytest.raises(ScenarioError) as err:
            OpenFoamRun(scene, Path("/nonexistent"), cell_sizes(scene), 0.1, 25.0)
        assert err.value.key == "fluid.write_times_s"
    scene = load_scene(PAPER, ["coupling.duration_s=25.0", "fluid.write_times_s=[7.0, 25.0]"])
    run = OpenFoamRun(scene, Path("/nonexistent"), cell_sizes(scene), 0.1, 25.0)
    assert run.write_taus == pytest.approx([7.0 - run.t_offset, 25.0 - run.t_offset])


@needs_openfoam
def test_a_scenario_run_writes_k_at_the_asked_scenario_time(tmp_path) -> None:
    """Through the model a user runs (`fluid.turbulence`, `fluid.write_times_s`): the solitary
    wave of wall-flat.toml (a/h = 0.2, 0.1 m cells at the wall, about 4500 cells) with
    k-omega SST for 1.1 s of OpenFOAM time; the case holds a k field at scenario times 1.5 s
    and 2.2 s (OpenFOAM time t - t_offset; 2.2 s is the run's last sample), which read_tke
    reads, finite and non-negative, and the case's metadata names the model."""
    from orchestrator.studies.paper import read_tke
    from services.fluid.models.openfoam.model import OpenFoamModel

    scene = load_scene(ROOT / "scenarios/wall-flat.toml",
                       ["coupling.duration_s=2.2", "coupling.window_s=0.05",
                        "fluid.openfoam_near_cell_m=0.1", "fluid.openfoam_far_cell_m=0.2",
                        'fluid.turbulence="kOmegaSST"', "fluid.write_times_s=[1.5, 2.2]"])
    case = tmp_path / "case"
    model = OpenFoamModel(scene, case_dir=case)
    try:
        t = 0.0
        while t < 2.2 - 1e-9:
            model.advance(t, 0.05)
            t += 0.05
        assert np.all(np.isfinite(model.probe_pressure()))
    finally:
        model.close()
    meta = json.loads((case / "cosim-case.json").read_text())
    assert meta["turbulence"] == "kOmegaSST"
    assert meta["write_times_s"] == pytest.approx([1.5, 2.2])
    for t_write in (1.5, 2.2):  # 2.2 s is the last sample: close() lets its write finish
        f = read_tke(case, t_write)
        assert float(f["time_s"]) == pytest.approx(t_write, abs=1e-6)
        assert f["k"].size == model.run.n_cells
        assert np.all(np.isfinite(f["k"])) and f["k"].min() >= 0.0


@needs_openfoam
def test_the_paper_case_gives_every_patch_a_turbulence_condition(tmp_path) -> None:
    """The paper scene (caisson, six units, porous layer) prepared with k-epsilon on 0.5 m
    cells at the structure (2 m far away), without running it: k, epsilon and nut name
    every patch of the mesh's boundary file (wall functions on the caisson and the units),
    and the field write at
    scenario time 24 s (the paper's Fig. 14) is a writeObjects function at OpenFOAM time
    24 - t_offset that writes k."""
    from foamlib import FoamFile

    from services.fluid.models.openfoam.flume import cell_sizes
    from services.fluid.models.openfoam.run import OpenFoamRun

    scene = load_scene(PAPER, ["coupling.duration_s=25.0", "fluid.openfoam_near_cell_m=0.5",
                               "fluid.openfoam_far_cell_m=2.0",
                               'fluid.turbulence="kEpsilon"', "fluid.write_times_s=[24.0]"])
    run = OpenFoamRun(scene, tmp_path / "case", cell_sizes(scene), 0.1, 25.0)
    run.prepare()
    case = run.case
    boundary = FoamFile(case / "constant/polyMesh/boundary")[None]
    patches = {name for name, _ in boundary}
    blocks = [p for p in run.flume.walls if p in patches]  # unit2 may be sealed in
    assert {"caisson", "unit1", "unit6", "atmosphere", "inlet"} <= patches
    walls = {"k": "kqRWallFunction", "epsilon": "epsilonWallFunction",
             "nut": "nutkWallFunction"}
    for name, wall in walls.items():
        bf = FoamFile(case / "0" / name)["boundaryField"]
        assert set(bf) == patches, name
        for b in blocks:
            assert bf[b]["type"] == wall
    assert not (case / "0/omega").exists()
    fo = FoamFile(case / "system/controlDict")["functions", "writeFields0"]
    assert fo["writeInterval"] == pytest.approx(24.0 - run.t_offset)
    assert "k" in fo["objects"] and "epsilon" in fo["objects"]
    assert (case / "constant/fvOptions").exists()  # the porous drag stays on
