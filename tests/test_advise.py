"""`cosim advise SCENARIO` and auto's choice from the measured envelopes (the committed table
services/fluid/models/envelope_table.py: errors against fully nonlinear wall reflection and
Synolakis's laboratory beach run-up)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from orchestrator.cli import main as cosim
from orchestrator.commands.advise import one_line
from services.fluid.models import envelope_table as table
from services.fluid.models import validity as V
from services.scene import load_scene

ROOT = Path(__file__).resolve().parents[1]


def _advise(capsys, scenario: str, *sets: str) -> str:
    args = ["advise", f"scenarios/{scenario}.toml"]
    for s in sets:
        args += ["--set", s]
    assert cosim(args) == 0
    return capsys.readouterr().out


def _sgn_wall_limit(budget: float = 0.05) -> float:
    """The largest a/h at which SGN's wall run-up and force stay inside the budget."""
    return min(V.envelope_limit("wall_runup", "sgn:default", budget)[1],
               V.envelope_limit("wall_force", "sgn:default", budget)[1])


def test_small_wave_on_a_wall_gets_a_reduced_model(capsys):
    """a/h = 0.1 on the vertical wall of wall-flat.toml: a reduced model is valid, and advise
    says so feature by feature with the expected error and wall time."""
    out = _advise(capsys, "wall-flat", "wave.height_m=0.1")
    assert "auto picks analytic" in out or "auto picks sgn" in out
    for model in ("analytic", "sgn", "openfoam"):
        assert f"\n{model}: " in out
    assert "wall reflection" in out and "expected wall time" in out
    assert "cells" in out  # the grid models' estimate names the cell count


def test_auto_moves_on_from_sgn_above_its_measured_limit(capsys):
    """Above the measured limit of SGN's wall run-up (drawn from the table), SGN is not valid
    and advise says why; with two-way coupling (only SGN moves its wall) below the limit SGN
    is the choice, above it it is not."""
    limit = _sgn_wall_limit()
    below, above = round(limit - 0.05, 2), round(limit + 0.05, 2)
    assert below >= 0.05
    out = _advise(capsys, "wall-flat", f"wave.height_m={above}", 'coupling.mode="two-way"')
    sgn_part = out.split("\nsgn: ")[1].split("\nopenfoam: ")[0]
    assert sgn_part.startswith("not valid") and "outside the 5 % budget" in sgn_part
    assert "auto picks sgn" not in out
    sc = load_scene("scenarios/wall-flat.toml", [f"wave.height_m={below}",
                                                 'coupling.mode="two-way"'])
    assert V.choose_model(sc) == "sgn"


def test_paper_scene_gets_openfoam(capsys):
    """The paper scene (H/d = 0.86 at the caisson base, beyond every measured wall point, and
    an incident a/h = 0.6 whose SGN crest height is outside the budget after 12 depths):
    no reduced model is valid by the measured envelopes alone, so auto picks openfoam. (The
    overtopping refusal of the reduced models, branch overtop, refuses them here too.)"""
    out = _advise(capsys, "paper-caisson")
    assert "auto picks openfoam" in out
    assert "\nanalytic: not valid" in out and "\nsgn: not valid" in out
    assert "above the measured range" in out


def test_a_wider_budget_widens_the_choice(capsys):
    """fluid.error_budget = 0.2: a wave that no reduced model holds within 5 % (a/h = 0.45 on
    the wall) gets a reduced model within 20 %."""
    a = 0.45
    assert a > _sgn_wall_limit(0.05)
    strict = _advise(capsys, "wall-flat", f"wave.height_m={a}")
    assert "auto picks openfoam" in strict
    wide = _advise(capsys, "wall-flat", f"wave.height_m={a}", "fluid.error_budget=0.2")
    assert "error budget 20 %" in wide
    assert "auto picks analytic" in wide or "auto picks sgn" in wide


def test_one_line_for_cosim_run():
    sc = load_scene("scenarios/wall-flat.toml")
    line = one_line(sc, "sgn")
    assert "\n" not in line
    assert line.startswith("fluid model sgn: valid") and "auto picks analytic" in line
    assert "budget 5 %" in line


def test_advise_refuses_a_bad_scenario_key(capsys):
    assert cosim(["advise", "scenarios/wall-flat.toml", "--set", "fluid.error_budget=-1"]) == 2
    assert "fluid.error_budget" in capsys.readouterr().err


def test_costs_are_measured():
    """advise's wall-time estimate rests on measured costs (bench/envelopes.py), not figures
    typed in."""
    for model in ("analytic", "sgn"):
        assert model in table.COST and table.COST[model]["points"] >= 2
    est = V.expected_cost("sgn", load_scene("scenarios/wall-flat.toml"))
    assert est is not None and est.cells > 0 and est.wall_s > 0


@pytest.mark.parametrize("scenario", ["wall-flat", "sloping-beach", "flat-channel"])
def test_advise_runs_on_every_validation_scene(capsys, scenario):
    out = _advise(capsys, scenario)
    assert "auto picks" in out


def test_cosim_run_prints_the_one_line_advice_first(monkeypatch, tmp_path, capsys):
    """`cosim run` starts with the one-line form of the advice (toy units: the line comes
    from the scene, not from the solvers)."""
    from orchestrator.testing import ToyFluid, ToySolid
    from orchestrator.transports import inproc

    monkeypatch.setattr(inproc, "make_fluid", lambda model=None: ToyFluid())
    monkeypatch.setattr(inproc, "make_dda", lambda: ToySolid())
    assert cosim(["run", "scenarios/wall-flat.toml", "--out", str(tmp_path / "r"),
                  "--no-progress", "--set", "coupling.duration_s=0.05"]) == 0
    first = capsys.readouterr().out.splitlines()[0]
    assert first.startswith("fluid model sgn: valid (expected error ")
    assert first.endswith("auto picks analytic (cosim advise for why)")


@pytest.mark.parametrize("shape", ["cube", "tetrapod"])
def test_openfoam_estimate_agrees_with_the_measured_medium_paper_runs(shape):
    """advise's OpenFOAM wall-time estimate (cells x steps x measured cost, at least two steps
    a window, divided by the 2-rank speed-up) against the paper runs at the medium resolution
    on 2 ranks that docs/results/paper-medium/report.json records (made by the command in
    it, on this 2-core machine with nothing else running): within 35 %. The estimate covers
    the fluid alone; the measured wall time includes the DDA and the MCAP log (a few %)."""
    report = json.loads((ROOT / "docs/results/paper-medium/report.json").read_text())
    assert "fluid.processes=2" in report["command"]
    sd = next(s for s in report["sections"] if s["title"].startswith("Armour shape"))
    measured = sd["data"]["costs"][shape]["wall_s"]
    scene = load_scene("scenarios/paper-caisson.toml", [
        'fluid.resolution="medium"', "fluid.processes=2", f'armour.shape="{shape}"'])
    est = V.expected_cost("openfoam", scene)
    assert est is not None
    assert abs(est.wall_s / measured - 1) < 0.35, (est.wall_s, measured)


def test_openfoam_mesh_estimate_is_the_mesh_it_builds(monkeypatch):
    """The cell count the mesh-size guard and advise's wall time rest on (estimated from the
    cut-cell mesher's rows and columns, without meshing) against the mesh the mesher builds
    for the same flume: at or above it (merging small cut cells only removes cells) and within
    10 % (measured: +3.1 % for low-wall-flat.toml, +6.3 % for the coarse paper scene, +19 %
    for a beach whose slope cuts many cells)."""
    import services.fluid.models.openfoam.run as foam_run
    from services.fluid.models.openfoam import mesh
    from services.fluid.models.openfoam.flume import cell_sizes

    scene = load_scene(ROOT / "scenarios/low-wall-flat.toml")
    cp = scene.scenario.coupling
    monkeypatch.setattr(foam_run, "unavailable_reason", lambda: None)
    try:
        flume = foam_run.OpenFoamRun(scene, ROOT / "unused-case", cell_sizes(scene),
                                     cp.window_s, cp.duration_s).flume
    except foam_run.OpenFoamError as exc:  # the flume is built before interFoam is needed
        pytest.fail(f"no flume: {exc}")
    built = len(mesh.cut_cell_mesh(flume).cells)
    estimate = V.openfoam_grid(scene)[0]
    assert built <= estimate <= 1.1 * built, (estimate, built)


def test_openfoam_run_too_big_for_the_machine_is_refused_before_meshing(monkeypatch):
    """sloping-beach.toml at the default 5 % budget: no reduced model is valid, auto falls back
    to OpenFOAM, whose near cells (H/24 for H = 0.0185 m) would make about 24 million cells and
    weeks of interFoam. The run is refused at once, naming fluid.openfoam_max_cells, the cells
    and hours, and what to change; fluid.proceed_outside_validity does not lift the limit, a
    larger fluid.openfoam_max_cells does (the unit then goes on to OpenFOAM itself, here
    reported missing)."""
    import services.fluid.models.openfoam.run as foam_run
    from services.fluid.unit import FluidUnit
    from services.scene import ScenarioError

    monkeypatch.setattr(foam_run, "unavailable_reason", lambda: "interFoam not found")
    base = ["fluid.error_budget=0.05", 'fluid.model="auto"']
    for extra in ([], ["fluid.proceed_outside_validity=true"]):
        scene = load_scene(ROOT / "scenarios/sloping-beach.toml", base + extra)
        with pytest.raises(ScenarioError) as err:
            FluidUnit().setup(scene)
        msg = str(err.value)
        assert err.value.key == "fluid.openfoam_max_cells", msg
        cells = V.openfoam_grid(scene)[0]
        assert cells > 10 * scene.scenario.fluid.openfoam_max_cells
        assert f"{cells:,} cells" in msg and " h of interFoam" in msg
        assert "falls back to openfoam" in msg and "fluid.resolution" in msg
    scene = load_scene(ROOT / "scenarios/sloping-beach.toml",
                       [*base, "fluid.openfoam_max_cells=100000000"])
    with pytest.raises(ScenarioError) as err:
        FluidUnit().setup(scene)
    assert err.value.key == "fluid.model" and "interFoam not found" in str(err.value)
    # advise lists the limit among openfoam's findings
    mesh = next(x for x in V.assess("openfoam", scene).findings if x.feature == V.MESH_SIZE)
    assert mesh.ok and "within fluid.openfoam_max_cells = 100,000,000" in mesh.detail


def test_shipped_beach_scenario_runs_its_model():
    """sloping-beach.toml accepts a 20 % budget (its comment says why): the SGN it asks for
    is valid there, as auto's choice too; at the default budget it is not."""
    scene = load_scene(ROOT / "scenarios/sloping-beach.toml")
    assert scene.scenario.fluid.error_budget == 0.2
    V.check_model("sgn", scene)
    assert V.choose_model(scene) == "sgn"
    strict = load_scene(ROOT / "scenarios/sloping-beach.toml", ["fluid.error_budget=0.05"])
    assert not V.assess("sgn", strict).valid
