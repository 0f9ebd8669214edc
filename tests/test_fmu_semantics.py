"""The Python FMUs (pythonfmu) behave as FMI 2.0 says, under fmpy as an independent master.

References: the FMI 2.0.4 standard (modelDescription schema and sections 2.2.8 ModelStructure,
4.2 co-simulation calling sequence), checked by fmpy's validator; the in-process units
(services.fluid.unit / services.dda.unit) for the values.
- t = 0 outputs: a master reads outputs after fmi2ExitInitializationMode; they must be the
  unit's own initial outputs (the fluid's pressures at rest on the probes), not zeros.
- ModelStructure: no output depends on an input at the same communication point.
- teardown: ten simulate_fmu runs of each FMU in fresh processes exit 0 (pythonfmu 0.7's
  exit-time double release of its interpreter state is undone by the slave, fmus/slave_base.py).
- several instances of one FMU in one process (canBeInstantiatedOnlyOncePerProcess=false:
  pythonfmu 0.7 released the slave module's globals at each instantiation, fmus/build.py).
- self-contained: the FMU runs in a Python that cannot import this checkout.
"""

from __future__ import annotations

import os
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
SETS = ["coupling.duration_s=0.05", "fluid.proceed_outside_validity=true"]


@pytest.fixture(scope="module")
def fmus(tmp_path_factory) -> dict[str, Path]:
    scene = load_scene(SCEN, SETS)
    out = tmp_path_factory.mktemp("fmus")
    paths = build_fmus(scene, out, "sgn")
    from fmpy import extract

    # extracted once, as a master would: the numba cache of the FMU's own code is reused
    paths["fluid_dir"] = Path(extract(str(paths["fluid"]), unzipdir=str(out / "fluid_x")))
    paths["dda_dir"] = Path(extract(str(paths["dda"]), unzipdir=str(out / "dda_x")))
    return paths


def _python(code: str, *args: str, env: dict | None = None, timeout: float = 600,
            flags: tuple[str, ...] = ()) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, *flags, "-c", textwrap.dedent(code), *args],
                          capture_output=True, text=True, timeout=timeout, cwd=ROOT,
                          env=env)


def test_model_description_is_valid_and_says_the_truth(fmus) -> None:
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu

    scene = load_scene(SCEN, SETS)
    for kind in ("fluid", "dda"):
        assert validate_fmu(str(fmus[kind])) == [], kind
        md = read_model_description(str(fmus[kind]))
        cs = md.coSimulation
        assert cs.canBeInstantiatedOnlyOncePerProcess is False
        assert cs.canGetAndSetFMUstate and cs.canSerializeFMUstate
        ex = md.defaultExperiment
        assert float(ex.stopTime) == scene.scenario.coupling.duration_s
        assert float(ex.stepSize) == scene.scenario.coupling.window_s
        outs = [v for v in md.modelVariables if v.causality == "output"]
        assert outs and all(v.initial == "calculated" for v in outs)
        # every output listed, depending on no input (no direct feedthrough: no algebraic loop)
        assert {u.variable.name for u in md.outputs} == {v.name for v in outs}
        assert all(u.dependencies == [] for u in md.outputs)
        assert {u.variable.name for u in md.initialUnknowns} == {v.name for v in outs}
        assert "numpy" in md.description and "requirements.txt" in md.description
    names = {v.name for v in read_model_description(str(fmus["dda"])).modelVariables}
    assert "contacts" in names  # the DDA's contact state travels as a String output


SIMULATE = """
    import sys, numpy as np
    from fmpy import simulate_fmu
    r = simulate_fmu(sys.argv[1], stop_time=0.05, output_interval=0.01)
    names = [n for n in r.dtype.names if n.startswith(sys.argv[2] + "[")]
    names.sort(key=lambda n: int(n[n.index("[") + 1:-1]))
    np.save(sys.argv[3], np.array([[row[n] for n in names] for row in r]))
"""


def test_fluid_fmu_alone_gives_the_initial_pressures_at_t0(fmus, tmp_path) -> None:
    """simulate_fmu records the outputs right after initialisation: at t = 0 they equal the
    in-process unit's outputs after setup (the pressures at rest, hydrostatic below the still
    water line: the wave is far offshore), not the zeros of a declared start value."""
    from services.fluid.unit import FluidUnit

    out = tmp_path / "p.npy"
    proc = _python(SIMULATE, str(fmus["fluid_dir"]), "pressure", str(out))
    assert proc.returncode == 0, proc.stderr[-2000:]
    p = np.load(out)
    scene = load_scene(SCEN, SETS)
    unit = FluidUnit("sgn")
    unit.setup(scene)
    ref = unit.outputs()["pressure"]
    assert p.shape[1] == scene.probes.count
    assert np.array_equal(p[0], ref)
    rho, g = scene.water.density, scene.water.gravity
    assert 0.5 * rho * g * scene.water.still_level < p[0].max() <= rho * g * scene.water.still_level


def test_ten_fresh_processes_of_each_fmu_exit_cleanly(fmus, tmp_path) -> None:
    """Terminate and free release everything: no abort at teardown in ten runs of each.

    History (measured here): with the SGN code before its wall-force rework the fluid FMU
    aborted at process exit ("corrupted double-linked list", detected in libgfortran's exit
    handler) in 3 to 13 of 16 runs; it needed the SGN outputs computed inside the FMU and a
    terminate/free after them, and PYTHONMALLOC=debug and NUMBA_BOUNDSCHECK=1 found nothing.
    With the current SGN code: 0 of 20 in two runs of this test, 0 of 6 of the same driver.
    That abort fits pythonfmu 0.7.0's exit-time double release of its PyState (see
    test_instances_of_one_fmu_coexist_in_a_process; numpy's bundled libgfortran, loaded
    before the FMU library, is finalised after it and frees next): with the slave's exit hook
    0 of 20 runs of each FMU with this driver."""
    failures = []
    for kind, sig in (("dda", "pose"), ("fluid", "pressure")):
        for k in range(10):
            proc = _python(SIMULATE, str(fmus[f"{kind}_dir"]), sig, str(tmp_path / "x.npy"))
            if proc.returncode != 0:
                failures.append((kind, k, proc.returncode, proc.stderr[-300:]))
    assert failures == []


TWO = """
    import sys, numpy as np
    sys.path.insert(0, sys.argv[2])
    from fmu_master import Slave
    a, b = Slave(sys.argv[1], "a"), Slave(sys.argv[1], "b")
    a.start(); b.start()
    n = len(a.vr["input"]["pressure"])
    p = np.linspace(0.0, 1e5, n)
    for k in range(3):
        a.set("pressure", p); a.step(0.01 * k, 0.01)
        b.set("pressure", p); b.step(0.01 * k, 0.01)
    assert np.array_equal(a.get("pose"), b.get("pose")) and np.abs(a.get("pose")).max() > 0
    a.stop()
    c = Slave(sys.argv[1], "c"); c.start()   # a new instance after one was freed
    for k in range(3):
        c.set("pressure", p); c.step(0.01 * k, 0.01)
    assert np.array_equal(c.get("pose"), b.get("pose"))
    b.stop(); c.stop()
    import fmus.slave_base as base   # the FMU's own copy (first on sys.path)
    # the exit hook knows every library copy (one per extracted FMU), the still-loaded first
    assert len(base._AT_EXIT) == 3, base._AT_EXIT
    print("OK")
"""


def test_instances_of_one_fmu_coexist_in_a_process(fmus) -> None:
    """Two, then three instances of the DDA FMU in one process step alike and the process
    exits 0.

    History: this process printed OK and then aborted at exit ("corrupted double-linked
    list") once in five `make test` runs. Cause: pythonfmu 0.7.0's library (the first copy
    loaded stays loaded until exit) has its static std::shared_ptr<PyState> destroyed by
    exit()'s __cxa_atexit handlers, then its ELF destructor assigns nullptr to it again and
    releases the freed 128-byte control block (valgrind: "Invalid read of size 4 at
    finalizePythonInterpreter ... 8 bytes inside a block of size 128 free'd" by
    __run_exit_handlers). fmus/slave_base.py resets that state from Python's atexit.
    Measured (this script, `python -c TWO BreakwaterDda.fmu tests` from the checkout, fresh
    processes, 2 shared cores): before the fix 0 aborts in 19 runs at normal load (the abort
    is rare; valgrind sees the invalid access in every run, bench/fmu_exit_heap.py: 1 -> 0);
    with it 0 aborts in 30 runs, and 0 of 20 + 0 of 20 for the ten-processes driver below."""
    proc = _python(TWO, str(fmus["dda"]), str(ROOT / "tests"))
    assert proc.returncode == 0 and "OK" in proc.stdout, proc.stderr[-2000:]


def test_fmu_runs_in_a_python_without_this_checkout(fmus, tmp_path) -> None:
    """Only the third-party packages on the path (site-packages, no .pth processing: the
    editable install of this checkout is not seen): the FMU's own copy of the project runs."""
    import numpy

    site = str(Path(numpy.__file__).resolve().parents[1])
    env = {"PATH": os.environ.get("PATH", ""), "PYTHONPATH": site, "HOME": str(tmp_path)}
    probe = subprocess.run([sys.executable, "-S", "-c", "import services"], cwd=tmp_path,
                           env=env, capture_output=True, text=True)
    assert probe.returncode != 0 and "No module named 'services'" in probe.stderr
    out = tmp_path / "pose.npy"
    proc = subprocess.run([sys.executable, "-S", "-c", textwrap.dedent(SIMULATE),
                           str(fmus["dda"]), "pose", str(out)], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert np.load(out).shape[0] == 6


def test_requirements_name_what_the_fmus_import(tmp_path) -> None:
    from orchestrator.cli import main

    assert main(["build-fmus", SCEN, "--out", str(tmp_path), "--requirements",
                 *[a for s in SETS for a in ("--set", s)], "--fluid", "sgn"]) == 0
    lines = (tmp_path / "requirements.txt").read_text().splitlines()
    names = {ln.partition("==")[0] for ln in lines}
    assert {"numpy", "scipy", "numba", "pydantic", "msgpack", "shapely"} <= names
    assert "breakwater-cosim" not in names and "pythonfmu" not in names  # both travel inside
    from importlib.metadata import version

    assert f"numpy=={version('numpy')}" in " ".join(lines)
    assert all("==" in ln for ln in lines)  # every one pinned to the version installed here
