"""Validation that closes the gaps the issue found, through the real `cosim run`: every value
that hung, exhausted the memory or crashed the MCAP writer on main is now one line naming its
key (exit 2, no traceback, within seconds), with the work it would take stated where the value
sizes the work; strings are no longer coerced to numbers or booleans; and a scenario fuzz drives
`cosim run` itself (not only `cosim scene`) with floats from the whole range."""

from __future__ import annotations

import faulthandler
import os
import sys
import time
import tomllib
from pathlib import Path

import pytest
import tomli_w
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from orchestrator.cli import main

# SGN on the paper scene although it neglects the overtopping (its validity envelope
# refuses the scene; these tests are not about the fluid)
SGN = ["--fluid", "sgn", "--set", "fluid.proceed_outside_validity=true"]
ROOT = Path(__file__).resolve().parents[1]
SCEN = str(ROOT / "scenarios" / "paper-caisson.toml")
# SGN on the paper scene for speed: outside its measured envelope, so it must be asked for
SGN = ["--fluid", "sgn", "--set", "fluid.proceed_outside_validity=true"]
BASE = tomllib.loads(Path(SCEN).read_text())
SHORT = [*SGN, "--no-progress", "--set", "coupling.duration_s=0.02"]


def run(tmp_path, *sets: str, extra: tuple[str, ...] = ()) -> tuple[int, str, float]:
    args = ["run", SCEN, "--out", str(tmp_path / "r"), *SHORT, *extra]
    for s in sets:
        args += ["--set", s]
    t0 = time.monotonic()
    code = main(args)
    return code, "", time.monotonic() - t0


@pytest.mark.parametrize("setting,key,says", [
    ("domain.length_m=1e308", "domain.length_m", "less than or equal to 100000"),
    ("materials.concrete.density_kg_m3=1e308", "materials.concrete.density_kg_m3", "100000"),
    ("water.density_kg_m3=1e308", "water.density_kg_m3", "less than 2000"),
    ("coupling.duration_s=inf", "coupling.duration_s", "finite number"),
    ("coupling.duration_s=nan", "coupling.duration_s", "finite number"),
    ("porous_layer.d50_m=inf", "porous_layer.d50_m", "finite number"),
    ("armour.positions_m=[[nan, 5.0], [1.0, 2.0], [3.0, 4.0], [5.0, 6.0], [7.0, 8.0], "
     "[9.0, 1.0]]", "armour.positions_m[0][0]", "finite number"),
    ("armour.size_m=1e-6", "armour.size_m", "drop steps"),
    ("probes.spacing_m=1e-6", "probes.spacing_m", "probe points"),
    ("fluid.cell_size_m=1e-7", "fluid.cell_size_m", "cells"),
    ("coupling.window_s=1e-9", "coupling.window_s", "windows"),
    ("dda.settle_s=10.0", None, None),  # a fine value: the next line makes it too much work
    ('armour.count="6"', "armour.count", "valid integer"),
    ('caisson.fixed="false"', "caisson.fixed", "valid boolean"),
    ("caisson.fixed=0", "caisson.fixed", "valid boolean"),
    ('wave.height_m="6"', "wave.height_m", "valid number"),
    ("armour.count=6.0", "armour.count", "valid integer"),
    ('coupling.fluid_endpoint="garbage"', "coupling.fluid_endpoint", "pattern"),
])
def test_values_that_crashed_or_hung_are_one_clear_error(tmp_path, capsys, setting, key,
                                                         says) -> None:
    sets = [setting] if key else [setting, "dda.settle_step_s=1e-9"]
    key = key or "dda.settle_step_s"
    says = says or "settling steps"
    code, _, took = run(tmp_path, *sets)
    err = capsys.readouterr().err
    assert code == 2, err
    assert f"[{key}]" in err and says in err, err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    assert took < 30
    assert not (tmp_path / "r").exists()  # a refused run touches nothing


def test_deep_toml_nesting_is_one_clear_error(tmp_path, capsys) -> None:
    deep = tmp_path / "deep.toml"
    deep.write_text(Path(SCEN).read_text() + "\n[extra]\nx = " + "[" * 50000 + "]" * 50000)
    assert main(["run", str(deep), "--out", str(tmp_path / "r"), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "nested too deeply" in err and "Traceback" not in err


@pytest.mark.parametrize("kind", ["file", "under a file"])
def test_out_that_is_not_a_folder_is_one_clear_error(tmp_path, capsys, kind) -> None:
    f = tmp_path / "f"
    f.write_text("keep")
    out = f if kind == "file" else f / "sub"
    assert main(["run", SCEN, "--out", str(out), *SHORT]) == 2
    err = capsys.readouterr().err
    assert "[--out]" in err and "not a folder" in err and "Traceback" not in err
    assert f.read_text() == "keep"


@pytest.mark.skipif(os.geteuid() == 0, reason="root may write into a read-only folder")
def test_read_only_out_is_one_clear_error(tmp_path, capsys) -> None:
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        assert main(["run", SCEN, "--out", str(ro / "r"), *SHORT]) == 2
        assert "[--out]" in capsys.readouterr().err
    finally:
        ro.chmod(0o700)


def test_values_at_the_bounds_still_run(tmp_path, capsys) -> None:
    """The bounds leave room: 1 cm probes, 5 cm cells and the paper's settings run."""
    code, _, _ = run(tmp_path, "probes.spacing_m=0.01", "fluid.cell_size_m=0.05")
    assert code == 0, capsys.readouterr().err


# ---- the fuzz ---------------------------------------------------------------------------------
def _float_paths(node, prefix=()):
    for k, v in node.items():
        if isinstance(v, dict):
            yield from _float_paths(v, (*prefix, k))
        elif isinstance(v, float):
            yield (*prefix, k)


# Values that set the resolution (and with it the run time of a valid scenario) get only the
# special values: the fuzz is about input that must be refused or must run; a valid but fine
# resolution is a long run by the user's choice, not a hang.
RESOLUTION = {("fluid", "cell_size_m"), ("fluid", "cfl"), ("dda", "time_step_s"),
              ("coupling", "window_s"), ("coupling", "duration_s"), ("probes", "spacing_m"),
              ("armour", "size_m")}
PATHS = sorted(set(_float_paths(BASE)) | RESOLUTION)
SPECIAL = [1e308, -1e308, float("inf"), float("-inf"), float("nan"), 0.0, -0.0, 5e-324,
           1e-308, -1.0]
VALUES = st.one_of(st.sampled_from(SPECIAL), st.floats(allow_nan=True, allow_infinity=True),
                   st.floats(min_value=-1e3, max_value=1e3))


@st.composite
def mutation(draw):
    path = draw(st.sampled_from(PATHS))
    value = draw(st.sampled_from(SPECIAL) if path in RESOLUTION else VALUES)
    return path, value


@settings(max_examples=int(os.environ.get("FUZZ_RUN_EXAMPLES", "30")), deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture,
                                 HealthCheck.too_slow])
@given(st.lists(mutation(), min_size=1, max_size=3))
def test_fuzzed_scenarios_through_cosim_run_never_crash_or_hang(tmp_path_factory, capsys,
                                                                 mutations) -> None:
    data = tomllib.loads(tomli_w.dumps(BASE))
    data["coupling"]["duration_s"] = 0.02
    data["fluid"]["model"] = "sgn"
    for path, value in mutations:
        node = data
        for k in path[:-1]:
            node = node.setdefault(k, {})
        node[path[-1]] = value
    d = tmp_path_factory.mktemp("fuzz")
    scen = d / "s.toml"
    scen.write_text(tomli_w.dumps(data))
    faulthandler.dump_traceback_later(30, exit=True, file=sys.__stderr__)  # a hang: loud
    t0 = time.monotonic()
    try:
        code = main(["run", str(scen), "--out", str(d / "out"), "--no-progress"])
    finally:
        faulthandler.cancel_dump_traceback_later()
    took = time.monotonic() - t0
    err = capsys.readouterr().err
    assert took < 30, (mutations, took)
    assert "Traceback" not in err, (mutations, err)
    assert code in (0, 1, 2), (mutations, code, err)
    if code == 2:
        assert err.startswith("cosim run: error:"), (mutations, err)
    if code == 1:  # the run started and a unit failed (e.g. diverged): named, log finished
        assert err.startswith("cosim run: failed: unit '"), (mutations, err)
        from orchestrator.readback import read_run

        assert read_run(d / "out" / "run.mcap").status["status"] == "failed"


def test_an_openfoam_mesh_too_fine_is_refused_before_meshing() -> None:
    """The cut-cell mesh's size is bounded from the scenario alone (services/scene/limits.py,
    about 2 L top / far^2 + structure width x top / near^2 cells), before any meshing."""
    from services.scene import load_scene
    from services.scene.errors import ScenarioError

    with pytest.raises(ScenarioError) as err:
        load_scene(SCEN, ['fluid.model="openfoam"', "fluid.openfoam_near_cell_m=1e-3"])
    assert err.value.key == "fluid.openfoam_near_cell_m" and "OpenFOAM cells" in str(err.value)
    load_scene(SCEN, ['fluid.model="openfoam"', 'fluid.resolution="fine"'])  # within bounds
