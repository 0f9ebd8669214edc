"""interFoam on several cores (fluid.processes): the case split with decomposePar, the solver
run under Open MPI's mpirun, the written fields put back together with reconstructPar.

Debian's OpenFOAM v1912 is built without scotch (its decomposePar stops in
dummyScotchDecomp), so the mesh is split by the `simple` method into n parts along x; simple
sorts the cell centres, so every part has the same number of cells even where the mesh is
refined at the structure. The function objects (probes, fluxes, forces) gather their samples
on the master rank and write them where a serial run does, so the sampling reads the same
files. Measured on scenarios/low-crest.toml (12,608 cells, 3.4 s of OpenFOAM time): the
caisson's probe pressures of a 2-rank run differ from the serial run's by at most 0.45 Pa over
a 9.6 kPa range (the ranks solve the same equations; only round-off order differs).
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

from services.fluid.models.openfoam.case import write_decomposition
from services.fluid.models.openfoam.environment import run_tool
from services.scene.errors import ScenarioError

# Measured with `python bench/openfoam_parallel.py --repeats 1` on 2 idle cores, the DDA and
# the orchestrator alongside (bench/results/openfoam_parallel.json): the `cosim run` command
# took 116.7 s serial and 92.0 s on 2 ranks for the first 17 s of the coarse paper run
# (19,136 cells, 9,600 a rank: 1.27 x), 16.2 s and 15.1 s for low-crest.toml (12,608 cells,
# 6,300 a rank: 1.07 x, within the noise). "auto" gives each rank at least this many cells:
MIN_CELLS_PER_PROCESS = 8_000
MEASURED_SPEEDUP_2 = 1.27  # the coarse paper run's, above
TOOLS = ("mpirun", "decomposePar", "reconstructPar")


def cores() -> int:
    """Cores this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


def ranks(asked: int | str, n_cells: int) -> int:
    """fluid.processes as a number: for "auto" one per core as long as each rank has
    MIN_CELLS_PER_PROCESS cells."""
    if asked == "auto":
        return max(1, min(cores(), n_cells // MIN_CELLS_PER_PROCESS))
    return int(asked)


def speedup(n: int) -> float:
    """Expected wall-time ratio serial / n ranks on free cores, from the measured 2-rank
    figure (MEASURED_SPEEDUP_2); more ranks are assumed to add what the second one did."""
    return 1.0 + (n - 1) * (MEASURED_SPEEDUP_2 - 1.0) if n > 1 else 1.0


def processes_for(asked: int | str, n_cells: int) -> int:
    """The ranks to run (`ranks`); more than one needs mpirun and the decomposition tools."""
    n = ranks(asked, n_cells)
    if n > 1:
        missing = [t for t in TOOLS if shutil.which(t) is None]
        if missing:
            raise ScenarioError(
                "fluid.processes", f"{n} processes need {', '.join(missing)}, not found: "
                "install Open MPI (`apt-get install -y openmpi-bin`, which Debian's openfoam "
                "package brings) or set fluid.processes = 1")
    return n


def decompose(case: Path, n: int) -> None:
    """The case split into n parts along x (decomposePar)."""
    write_decomposition(case, n)
    run_tool(["decomposePar", "-force"], case, "decomposePar")


def solver_command(solver: str, n: int) -> list[str]:
    """The command line of `solver` on n ranks: unbound, and yielding the core while a rank
    waits for the others. Open MPI spins by default; with the DDA (or anything else) on one of
    the cores a spinning rank starves the rank it waits for: on low-crest.toml with one core
    busy, 1.5 s of OpenFOAM time took 65.9 s spinning, 7.9 s yielding, 5.5 s serial."""
    if n <= 1:
        return [solver]
    return ["mpirun", "-np", str(n), "--oversubscribe", "--bind-to", "none",
            "--mca", "mpi_yield_when_idle", "1", solver, "-parallel"]


def reconstruct(case: Path) -> None:
    """Every time folder the ranks wrote, put together in the case (as a serial run leaves
    it); the processor folders are then removed (decomposePar made them for this run)."""
    parts = sorted(case.glob("processor[0-9]*"))
    if not parts:
        return
    times = [p for p in parts[0].iterdir() if p.is_dir() and _is_time(p.name) and p.name != "0"]
    if times:
        run_tool(["reconstructPar", "-newTimes"], case, "reconstructPar")
    for p in parts:
        shutil.rmtree(p)


def _is_time(name: str) -> bool:
    try:
        float(name)
    except ValueError:
        return False
    return True
