"""End to end with the real units: the paper scenario (Fig. 5) with the SGN fluid and the
DDA solid through `cosim run`, the MCAP log read back, replay from the recorded pressure, and
the added-mass stability of two-way coupling with a light caisson.

Stability reference: Causin, Gerbeau & Nobile (2005), "Added-mass effect in the design of
partitioned algorithms for fluid-structure problems": staggered (explicit serial) coupling is
unstable once the fluid's added mass exceeds the structure's, whatever the window; strongly
coupled (implicit) iterations converge. The SGN wall's added mass is rho h^2 / sqrt(3) per
metre (linear SGN, see tests/test_fluid_sgn.py), about 29 t/m for the 7 m of water at the
wall; the light caisson below is 0.5 m x 13 m of density 800 kg/m3, 5.2 t/m, not buoyant
enough to float (7 m submerged: 3.6 t/m of displaced water), on a frictionless bed, loaded by
a 0.3 m solitary wave already reaching the wall (a finite load from the first window: a
caisson at rest under balanced still-water pressure gives the instability nothing to grow
from)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from ports import free_port

from orchestrator.cli import main
from orchestrator.readback import read_run
from orchestrator.testing import Faulty, check_run_log
from orchestrator.transports import inproc

SCEN = "scenarios/paper-caisson.toml"
# The paper scene is outside SGN's measured envelope (H/d = 0.86 at the wall, beyond every
# measured point; auto picks openfoam): these runs use SGN for its speed, knowingly.
SGN_ANYWAY = ["--fluid", "sgn", "--set", "fluid.proceed_outside_validity=true"]  # (the
# scenario's fluid.model is auto, which picks OpenFOAM)
DURATION = 1.0
WINDOW_TOPICS = ("/fluid/pressure", "/fluid/eta", "/dda/pose", "/dda/contacts", "/dda/blocks",
                 "/coupling/window")
LIGHT = ["materials.light.density_kg_m3=800.0", "materials.light.young_modulus_Pa=5e10",
         "materials.light.poisson_ratio=0.3", 'caisson.material="light"', "caisson.width_m=0.5",
         "contact.friction_coefficient=0.0", 'coupling.mode="two-way"', "coupling.duration_s=0.5",
         "wave.height_m=0.3", "wave.crest_x_m=190.0"]


def _sets(items: list[str]) -> list[str]:
    return [a for s in items for a in ("--set", s)]


@pytest.fixture(scope="module")
def paper_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper")
    code = main(["run", SCEN, "--out", str(out), "--fluid", "sgn", *SGN_ANYWAY, "--no-progress",
                 "--set", f"coupling.duration_s={DURATION}"])
    assert code == 0
    return out


def test_paper_run_log_reads_back_complete_and_valid(paper_run) -> None:
    n = round(DURATION / 0.01)
    counts = check_run_log(paper_run / "run.mcap")  # schemas, increasing times, windows 0..n-1
    for topic in WINDOW_TOPICS:
        assert counts.get(topic) == n, topic
    assert counts["/scene"] == 1 and counts["/scene/geometry"] == 1
    run = read_run(paper_run / "run.mcap")
    assert run.scene["units"]["fluid"]["model"] == "sgn"
    assert run.status["status"] == "completed"
    assert np.allclose(run.t, 0.01 * np.arange(1, n + 1), rtol=0, atol=1e-12)
    # the solitary wave enters at the inlet: P1 (x = 26 m) sees it rise within the first second
    assert run.eta[-1, 0] > 1.0
    s = json.loads((paper_run / "summary.json").read_text())
    assert s["windows"] == n and s["units"]["fluid"]["model"] == "sgn"
    assert {"horizontal_N_per_m", "time_s"} <= set(s["peak_force"])
    assert len(s["armour"]) == 6


def test_paper_report_draws_every_figure(paper_run, tmp_path) -> None:
    assert main(["report", str(paper_run / "run.mcap"), "--out", str(tmp_path)]) == 0
    assert len(list(tmp_path.glob("*.png"))) == 5


def test_replay_unchanged_reproduces_recorded_poses(paper_run) -> None:
    out = paper_run / "replay-same"
    assert main(["replay", str(paper_run / "run.mcap"), "--out", str(out), "--no-progress"]) == 0
    rec, rep = read_run(paper_run / "run.mcap"), read_run(out / "replay.mcap")
    assert rep.n_windows == rec.n_windows
    assert np.abs(rep.pose - rec.pose).max() <= 1e-12
    assert np.abs(rec.pose).max() > 1e-4  # the units did move (settling), so this is a test


def test_replay_with_other_friction_gives_other_poses(paper_run) -> None:
    out = paper_run / "replay-mu"
    assert main(["replay", str(paper_run / "run.mcap"), "--out", str(out), "--no-progress",
                 "--set", "contact.friction_coefficient=0.1"]) == 0
    rec, rep = read_run(paper_run / "run.mcap"), read_run(out / "replay.mcap")
    assert np.abs(rep.pose - rec.pose).max() > 1e-6


def test_replay_with_another_scenario_file(paper_run, tmp_path) -> None:
    """--scenario OTHER.toml: the run's resolved scenario with another friction gives the same
    poses as --set on the recording."""
    text = (paper_run / "scenario.toml").read_text()
    assert "friction_coefficient = 0.6" in text
    other = tmp_path / "other.toml"
    other.write_text(text.replace("friction_coefficient = 0.6", "friction_coefficient = 0.1"))
    out = tmp_path / "rep"
    assert main(["replay", str(paper_run / "run.mcap"), "--scenario", str(other), "--out",
                 str(out), "--no-progress"]) == 0
    by_set = paper_run / "replay-mu" / "replay.mcap"
    if not by_set.exists():
        assert main(["replay", str(paper_run / "run.mcap"), "--out", str(by_set.parent),
                     "--no-progress", "--set", "contact.friction_coefficient=0.1"]) == 0
    assert np.abs(read_run(out / "replay.mcap").pose - read_run(by_set).pose).max() <= 1e-12


def test_replay_with_other_probe_layout_is_refused(paper_run, capsys) -> None:
    code = main(["replay", str(paper_run / "run.mcap"), "--set", "probes.spacing_m=0.25"])
    assert code == 2
    err = capsys.readouterr().err
    assert "probe layout differs from the recording on caisson" in err
    assert "not still water" in err


def test_replay_with_another_armour_shape(paper_run) -> None:
    """The SGN unit gives the armour units behind the caisson still water (pressure.py), so a
    new shape is replayable; tetrapods settle differently from cubes."""
    out = paper_run / "replay-tetra"
    assert main(["replay", str(paper_run / "run.mcap"), "--out", str(out), "--no-progress",
                 "--set", 'armour.shape="tetrapod"']) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["replay"]["blocks_with_new_probes"] == [f"unit{i}" for i in range(1, 7)]
    assert s["replay"]["max_pose_difference"] > 1e-6


def _light(out, scheme: str, acc: str = "aitken"):
    code = main(["run", SCEN, "--out", str(out), "--fluid", "sgn", *SGN_ANYWAY, "--no-progress",
                 "--coupling", scheme, *_sets([*LIGHT, f'coupling.acceleration="{acc}"'])])
    run = read_run(out / "run.mcap")
    return code, run, run.pose[:, run.scene["wall"]["block"]]


@pytest.fixture(scope="module")
def light_aitken(tmp_path_factory):
    return _light(tmp_path_factory.mktemp("light"), "implicit", "aitken")


def _converged(code, run, cap: int) -> None:
    assert code == 0
    its = np.array([w["iterations"] for w in run.windows])
    assert all(w["converged"] for w in run.windows)
    assert its.max() <= cap and its.min() >= 2  # it did iterate (two-way), within the bound
    assert max(w["residual_pose"] for w in run.windows) < 1e-6


def test_light_caisson_implicit_aitken_converges(light_aitken) -> None:
    code, run, cais = light_aitken
    _converged(code, run, 20)  # measured: 9-12 iterations a window
    # the wave pushes the frictionless wall shoreward (+x), smoothly
    assert cais[-1, 0] > 0.05
    assert np.all(np.diff(cais[5:, 0]) > 0)


def test_light_caisson_implicit_iqn_ils_converges_to_the_same_motion(tmp_path,
                                                                     light_aitken) -> None:
    code, run, cais = _light(tmp_path, "implicit", "iqn-ils")
    _converged(code, run, 40)  # measured: 6-31 iterations a window (cap 50)
    ref = light_aitken[2]
    assert np.abs(cais - ref).max() < 1e-4 * max(1.0, np.abs(ref).max())


def test_light_caisson_explicit_serial_diverges(tmp_path, light_aitken) -> None:
    code, _run, cais = _light(tmp_path, "serial")
    ref = light_aitken[2]
    n = min(len(ref), len(cais))
    # staggered coupling amplifies the added-mass reaction window after window: the caisson is
    # thrown about far from the converged motion, here seaward, against the wave (or a unit
    # gives up)
    assert code != 0 or np.abs(cais[:n] - ref[:n]).max() > 2.0 * np.abs(ref).max()
    assert code != 0 or cais[:, 0].min() < -0.1


def test_nan_from_the_real_fluid_stops_the_run(tmp_path, monkeypatch, capsys) -> None:
    real = inproc.make_fluid
    monkeypatch.setattr(inproc, "make_fluid",
                        lambda model=None: Faulty(real(model), "fluid", 5, "nan", "pressure"))
    out = tmp_path / "nan"
    code = main(["run", SCEN, "--out", str(out), *SGN_ANYWAY, "--no-progress", "--set",
                 "coupling.duration_s=0.1"])
    err = capsys.readouterr().err
    assert code == 1
    assert "unit 'fluid'" in err and "signal 'pressure'" in err and "window 5" in err
    assert check_run_log(out / "run.mcap")["/dda/pose"] == 5


def test_parallel_run_replays_with_the_lagged_pressure(tmp_path) -> None:
    """Jacobi coupling drives the DDA with the previous window's pressure; the replay must
    follow the same lag to reproduce the poses."""
    out = tmp_path / "par"
    assert main(["run", SCEN, "--out", str(out), "--coupling", "parallel", *SGN_ANYWAY,
                 "--no-progress", "--set", "coupling.duration_s=0.3"]) == 0
    run = read_run(out / "run.mcap")
    assert [w["pressure_from_window"] for w in run.windows[:3]] == [0, 0, 1]
    assert main(["replay", str(out / "run.mcap"), "--no-progress"]) == 0
    rep = read_run(out / "replay" / "replay.mcap")
    assert np.abs(rep.pose - run.pose).max() <= 1e-12


def test_ctrl_c_finishes_the_log(tmp_path) -> None:
    """SIGINT to a running `cosim run`: exit status 130, a finished log of the windows done."""
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "int"
    proc = subprocess.Popen(
        [sys.executable, "-m", "orchestrator.cli", "run", SCEN, "--out", str(out),
         *SGN_ANYWAY, "--no-progress", "--set", "coupling.duration_s=60"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 120
    # the log is written as run.mcap.partial and renamed to run.mcap once finished; the
    # writer process makes it (its 41-byte header) while the units set up, and writes the
    # scene and the first windows once the run has started: wait for those, however long
    # the set-up takes on a loaded machine (numba may load or compile, the DDA settles)
    partial = out / "run.mcap.partial"
    while time.monotonic() < deadline and not (partial.exists()
                                               and partial.stat().st_size > 1000):
        time.sleep(0.1)
    time.sleep(1.0)  # some windows
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err.decode()
    run = read_run(out / "run.mcap")
    assert run.status["status"] == "interrupted"
    assert 0 < run.n_windows < 6000
    counts = check_run_log(out / "run.mcap")
    assert counts["/dda/pose"] == counts["/coupling/window"] == run.n_windows
    assert json.loads((out / "summary.json").read_text())["status"] == "interrupted"


@pytest.fixture(scope="module")
def services():
    """The fluid and DDA units served over ZeroMQ by their own processes."""
    import subprocess
    import sys

    ports = {"fluid": free_port(), "dda": free_port()}
    procs = [subprocess.Popen([sys.executable, "-m", f"services.{name}", "--bind",
                               f"tcp://127.0.0.1:{port}"], stderr=subprocess.DEVNULL)
             for name, port in ports.items()]
    yield ['coupling.transport="zmq"',
           f'coupling.fluid_endpoint="tcp://127.0.0.1:{ports["fluid"]}"',
           f'coupling.dda_endpoint="tcp://127.0.0.1:{ports["dda"]}"']
    for p in procs:
        p.terminate()
        p.wait(10)


def test_zmq_transport_gives_the_inproc_poses(paper_run, services, tmp_path) -> None:
    """Over the sockets the same signals cross, so the poses equal the in-process run's."""
    out = tmp_path / "zmq"
    assert main(["run", SCEN, "--out", str(out), "--fluid", "sgn", *SGN_ANYWAY, "--no-progress",
                 *_sets(["coupling.duration_s=0.3", *services])]) == 0
    run, ref = read_run(out / "run.mcap"), read_run(paper_run / "run.mcap")
    assert run.n_windows == 30
    assert np.abs(run.pose - ref.pose[:30]).max() <= 1e-12
    assert np.abs(run.pressure - ref.pressure[:30]).max() <= 1e-9


def test_jacobi_over_zmq_steps_both_units_at_once(services, tmp_path) -> None:
    """Parallel coupling with remote units sends both step requests before waiting for
    either; the result is that of the in-process Jacobi run."""
    runs = {}
    for name, extra in (("zmq", services), ("inproc", [])):
        out = tmp_path / name
        assert main(["run", SCEN, "--out", str(out), "--coupling", "parallel", *SGN_ANYWAY,
                     "--no-progress", *_sets(["coupling.duration_s=0.2", *extra])]) == 0
        runs[name] = read_run(out / "run.mcap")
    assert np.abs(runs["zmq"].pose - runs["inproc"].pose).max() <= 1e-12


def test_fmu_transport_gives_the_inproc_poses(paper_run, tmp_path) -> None:
    """The units as FMI 2.0 FMUs (pythonfmu) stepped through fmpy by `cosim run --set
    coupling.transport="fmu"`, started as a user starts it, in a process of its own: the
    poses equal the in-process run's to 1e-12 m. The FMUs have no one-instance-per-process
    limit (they declare canBeInstantiatedOnlyOncePerProcess="false" and
    tests/test_fmu_semantics.py steps several instances of one FMU in a process); the
    subprocess is the command as a user runs it, with its own exit status."""
    import subprocess
    import sys

    out = tmp_path / "fmu"
    proc = subprocess.run(
        [sys.executable, "-m", "orchestrator.cli", "run", SCEN, "--out", str(out), "--fluid",
         "sgn", *SGN_ANYWAY, "--no-progress", "--set", "coupling.duration_s=0.3", "--set",
         'coupling.transport="fmu"'], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    run, ref = read_run(out / "run.mcap"), read_run(paper_run / "run.mcap")
    assert run.n_windows == 30
    assert np.abs(run.pose - ref.pose[:30]).max() <= 1e-12
