"""interFoam on two ranks (fluid.processes = 2) gives the serial run's answer: the small
low-crest case (a solitary wave overtopping a caisson onto two armour units,
scenarios/low-crest.toml) run both ways through `cosim run --fluid openfoam`.

Reference: the serial run of the identical case. The ranks solve the same discrete equations
(decomposePar's `simple` split; only the order of round-off differs), so the peak caisson
force and the overtopped volume agree to far better than any model error: measured 2e-5 and
1.2e-5 relative on this case, asserted to 1e-3."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from orchestrator.cli import main
from services.fluid.models.openfoam import parallel
from services.fluid.models.openfoam.environment import unavailable_reason
from services.scene.errors import ScenarioError

ROOT = Path(__file__).resolve().parents[1]
SCEN = ROOT / "scenarios/low-crest.toml"
DURATION = 4.0  # the overtopping has started (at about 3.4 s)
WRITE_AT = 3.8  # a field write inside the run, besides the end
MISSING = unavailable_reason()
needs_openfoam = pytest.mark.skipif(MISSING is not None and not os.environ.get("CI"),
                                    reason=f"OpenFOAM: {MISSING}")


def _run(out: Path, processes: int) -> dict:
    code = main(["run", str(SCEN), "--fluid", "openfoam", "--out", str(out), "--no-progress",
                 "--set", f"coupling.duration_s={DURATION}",
                 "--set", f"fluid.processes={processes}",
                 "--set", f"fluid.write_times_s=[{WRITE_AT}]"])
    assert code == 0
    return json.loads((out / "summary.json").read_text())


@needs_openfoam
def test_two_ranks_give_the_serial_answer(tmp_path: Path) -> None:
    serial = _run(tmp_path / "serial", 1)
    split = _run(tmp_path / "split", 2)
    case = tmp_path / "split" / "openfoam-case"
    meta = json.loads((case / "cosim-case.json").read_text())
    assert meta["processes"] == 2 and (case / "log.decomposePar").exists()
    # the fields written by the ranks are put back together where a serial run has them
    assert not list(case.glob("processor*"))
    # (the end time is there only if interFoam reached it before the run stopped it)
    write = min((p.name for p in (tmp_path / "serial" / "openfoam-case").iterdir()
                 if p.is_dir() and p.name[0].isdigit() and p.name != "0"), key=float)
    assert (case / write / "alpha.water").exists() and (case / write / "U").exists()
    for key in ("horizontal_N_per_m", "vertical_at_peak_N_per_m"):
        a, b = serial["peak_force"][key], split["peak_force"][key]
        assert abs(b / a - 1.0) < 1e-3, (key, a, b)
    va, vb = serial["overtopping"]["volume_m3_per_m"], split["overtopping"]["volume_m3_per_m"]
    assert va > 0.0 and abs(vb / va - 1.0) < 1e-3, (va, vb)


def test_auto_takes_a_core_per_eight_thousand_cells(monkeypatch) -> None:
    """"auto": one rank per core while each keeps MIN_CELLS_PER_PROCESS cells; a number is
    taken as given (1 never needs MPI)."""
    monkeypatch.setattr(parallel, "cores", lambda: 2)
    monkeypatch.setattr(parallel.shutil, "which", lambda tool: f"/usr/bin/{tool}")
    per = parallel.MIN_CELLS_PER_PROCESS
    assert parallel.processes_for("auto", per - 1) == 1
    assert parallel.processes_for("auto", 2 * per - 1) == 1
    assert parallel.processes_for("auto", 2 * per) == 2
    assert parallel.processes_for("auto", 50 * per) == 2  # no more than the cores
    assert parallel.processes_for(3, 100) == 3
    monkeypatch.setattr(parallel.shutil, "which", lambda tool: None)
    assert parallel.processes_for(1, 10**6) == 1
    with pytest.raises(ScenarioError, match=r"fluid\.processes.*mpirun"):
        parallel.processes_for(2, 10**6)


def test_processes_key_is_checked() -> None:
    """A bad fluid.processes is one clear error naming the key."""
    from services.scene import load_scene

    for bad in ("0", "true", '"four"', "2.5"):
        with pytest.raises(ScenarioError, match=r"\[fluid\.processes\].*whole number"):
            load_scene(SCEN, [f"fluid.processes={bad}"])
    assert load_scene(SCEN, ['fluid.processes="auto"']).scenario.fluid.processes == "auto"
