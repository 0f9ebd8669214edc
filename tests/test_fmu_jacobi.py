"""Both Python FMUs co-simulated by an independent fmpy master (tests/fmu_master.py) give the
project's results: the paper scene (SGN fluid, DDA solid), 10 windows of 0.01 s.

References: the in-process run of the same scheme (`cosim run --coupling parallel`, units as
Python objects) and the `fmu` transport run (the same FMUs stepped by the orchestrator). The
FMUs run the units' own code on the same inputs, so the poses agree to round-off (1e-12 m).
A standard Jacobi master (OMSimulator's fixed-step scheme) starts from the outputs read after
initialisation; its first window is checked against the in-process units driven the same way.
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from fmus.build import build_fmus
from services.scene import load_scene

ROOT = Path(__file__).resolve().parents[1]
SCEN = str(ROOT / "scenarios/paper-caisson.toml")
# SGN on the paper scene for speed: outside its measured envelope, so it must be asked for
SETS = ["coupling.duration_s=0.1", "fluid.proceed_outside_validity=true"]
WINDOWS = 10

MASTER = """
    import json, sys, numpy as np
    sys.path.insert(0, sys.argv[1])
    from fmu_master import Slave, co_simulate
    out = {}
    for scheme in ("parallel", "jacobi"):  # fresh instances of the same FMUs each time
        res = co_simulate(Slave(sys.argv[2], "fluid"), Slave(sys.argv[3], "dda"), 10, 0.01,
                          scheme)
        out[scheme] = {"pose": res["pose"].tolist(), "p0": res["pressure_in"][0].tolist(),
                       "contacts": res["contacts"][-1]}
    json.dump(out, open(sys.argv[4], "w"))
"""


def _sets(items: list[str]) -> list[str]:
    return [a for s in items for a in ("--set", s)]


@pytest.fixture(scope="module")
def master_run(tmp_path_factory) -> dict:
    out = tmp_path_factory.mktemp("jacobi")
    paths = build_fmus(load_scene(SCEN, SETS), out, "sgn")
    proc = subprocess.run([sys.executable, "-c", textwrap.dedent(MASTER), str(ROOT / "tests"),
                           str(paths["fluid"]), str(paths["dda"]), str(out / "res.json")],
                          capture_output=True, text=True, timeout=900, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads((out / "res.json").read_text())


def _run(tmp: Path, name: str, extra: list[str]):
    from orchestrator.readback import read_run

    out = tmp / name
    proc = subprocess.run(
        [sys.executable, "-m", "orchestrator.cli", "run", SCEN, "--out", str(out), "--fluid",
         "sgn", "--coupling", "parallel", "--no-progress", *_sets([*SETS, *extra])],
        capture_output=True, text=True, timeout=900, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return read_run(out / "run.mcap")


def test_fmpy_master_equals_fmu_transport_and_inproc_parallel_runs(master_run, tmp_path) -> None:
    from fmus.slave_base import decode_contacts

    fmu = _run(tmp_path, "fmu", ['coupling.transport="fmu"'])
    inproc = _run(tmp_path, "inproc", [])
    pose = np.array(master_run["parallel"]["pose"])
    assert fmu.n_windows == inproc.n_windows == WINDOWS
    assert np.abs(pose - fmu.pose.reshape(WINDOWS, -1)).max() <= 1e-12
    assert np.abs(pose - inproc.pose.reshape(WINDOWS, -1)).max() <= 1e-12
    assert np.abs(pose).max() > 1e-6  # the blocks moved
    # the fmu transport fills /dda/contacts like the in-process run
    assert len(fmu.contacts) == len(inproc.contacts) == WINDOWS
    for key in ("points", "normal_force", "shear_force"):
        a = np.asarray(fmu.contacts[-1][key], float)
        b = np.asarray(inproc.contacts[-1][key], float)
        assert a.shape == b.shape and np.allclose(a, b, rtol=1e-12, atol=1e-9), key
    c = decode_contacts(master_run["parallel"]["contacts"])
    assert np.allclose(np.asarray(c["points"]), np.asarray(inproc.contacts[-1]["points"]),
                       rtol=0, atol=1e-12)


def test_standard_jacobi_master_starts_from_the_initial_pressures(master_run) -> None:
    """OMSimulator-style Jacobi: window 0 drives the DDA with the pressures read after
    initialisation, which are the in-process fluid unit's outputs at rest (not zeros); the
    first window's poses equal the in-process DDA driven by them."""
    from services.dda.unit import DdaUnit
    from services.fluid.unit import FluidUnit

    scene = load_scene(SCEN, SETS)
    fluid = FluidUnit("sgn")
    fluid.setup(scene)
    p0 = fluid.outputs()["pressure"]
    assert np.array_equal(np.array(master_run["jacobi"]["p0"]), p0) and p0.max() > 0
    dda = DdaUnit()
    dda.setup(scene)
    pose0 = dda.step(0.0, 0.01, {"pressure": p0})["pose"]
    got = np.array(master_run["jacobi"]["pose"][0])
    assert np.abs(got - pose0.reshape(-1)).max() <= 1e-12
