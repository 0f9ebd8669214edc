"""`cosim run`, `inspect`, `replay`, `report` and the guards, on toy units (the transport's
factories are swapped for orchestrator.testing units), so these tests do not depend on the
solvers: a NaN or a failing unit must stop the run, name the unit, signal and window, and
leave a readable MCAP file holding exactly the completed windows."""

from __future__ import annotations

import json

import numpy as np
import pytest

from orchestrator.cli import main
from orchestrator.readback import read_run
from orchestrator.testing import Faulty, ToyFluid, ToySolid, check_run_log
from orchestrator.transports import inproc

SCEN = "scenarios/paper-caisson.toml"
# SGN on the paper scene, run although its overtopping is neglected (the tests are about the
# orchestration, not the fluid)
SHORT = ["--set", "coupling.duration_s=0.2", "--no-progress", "--fluid", "sgn",
         "--set", "fluid.proceed_outside_validity=true"]


@pytest.fixture
def toys(monkeypatch):
    """Install toy units; returns a setter for faulty variants."""
    made = {"fluid": lambda: ToyFluid(), "dda": lambda: ToySolid()}
    monkeypatch.setattr(inproc, "make_fluid", lambda model=None: made["fluid"]())
    monkeypatch.setattr(inproc, "make_dda", lambda: made["dda"]())
    return made


def test_run_writes_log_scenario_and_summary(toys, tmp_path, capsys) -> None:
    out = tmp_path / "r"
    assert main(["run", SCEN, "--out", str(out), *SHORT]) == 0
    counts = check_run_log(out / "run.mcap")
    for topic in ("/fluid/pressure", "/fluid/eta", "/dda/pose", "/dda/contacts", "/dda/blocks",
                  "/coupling/window"):
        assert counts[topic] == 20, topic
    assert counts["/scene"] == 1 and counts["/run/status"] == 1
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "completed" and s["windows"] == 20
    assert len(s["armour"]) == 6 and set(s["armour_sd_eq29"]) == {"dx_m", "dy_m", "rotation_deg"}
    from services.scene.load import load_scenario

    assert load_scenario(out / "scenario.toml").coupling.duration_s == 0.2
    assert "peak horizontal force" in capsys.readouterr().out


def test_peak_force_is_the_pressure_integral(toys, tmp_path) -> None:
    """Summary force = sum p L (-n_x) over the caisson probes (trapezoidal Eq. 22-23): with
    hydrostatic pressure on a vertical face of wetted depth h it is rho g h^2 / 2."""
    out = tmp_path / "r"
    main(["run", SCEN, "--out", str(out), *SHORT, "--set", "coupling.duration_s=1"])
    run = read_run(out / "run.mcap")
    from orchestrator.summary import caisson_forces

    f = caisson_forces(run)
    w = run.scene["wall"]
    h = run.scene["still_level"] - w["y_base"]
    still = 1025.0 * 9.81 * h**2 / 2  # the toy fluid's pulse is e^-49 at t = 1 s
    assert f["face_fx"][-1] == pytest.approx(still, rel=2e-3)


@pytest.mark.parametrize("unit,mode,signal", [
    ("fluid", "nan", "pressure"), ("dda", "nan", "pose"), ("dda", "raise", "step(pressure)"),
    ("fluid", "raise", "step(pose)"),
])
def test_failure_names_unit_signal_window_and_keeps_the_log(
    toys, tmp_path, capsys, unit, mode, signal
) -> None:
    base = toys[unit]
    toys[unit] = lambda: Faulty(base(), unit, at_step=7, mode=mode, signal=signal)
    out = tmp_path / "r"
    code = main(["run", SCEN, "--out", str(out), *SHORT])
    err = capsys.readouterr().err
    assert code == 1
    assert f"unit '{unit}'" in err and f"signal '{signal}'" in err and "window 7" in err
    if mode == "nan":
        assert "NaN" in err
    counts = check_run_log(out / "run.mcap")
    assert counts["/dda/pose"] == 7 and counts["/coupling/window"] == 7
    run = read_run(out / "run.mcap")
    assert run.status["status"] == "failed" and run.status["window"] == 7
    assert json.loads((out / "summary.json").read_text())["status"] == "failed"


def test_interrupt_finishes_the_log(toys, tmp_path) -> None:
    base = toys["dda"]
    toys["dda"] = lambda: Faulty(base(), "dda", at_step=4, mode="interrupt")
    out = tmp_path / "r"
    assert main(["run", SCEN, "--out", str(out), *SHORT]) == 130
    assert check_run_log(out / "run.mcap")["/dda/pose"] == 4
    assert read_run(out / "run.mcap").status["status"] == "interrupted"


def test_implicit_cap_fails_the_run(toys, tmp_path, capsys) -> None:
    out = tmp_path / "r"
    code = main(["run", SCEN, "--out", str(out), "--coupling", "implicit", *SHORT,
                 "--set", 'coupling.mode="two-way"', "--set", "materials.concrete.density_kg_m3=50",
                 "--set", 'coupling.acceleration="none"', "--set", "coupling.initial_relaxation=1",
                 "--set", "coupling.max_iterations=10"])
    assert code == 1
    assert "did not converge in 10 iterations" in capsys.readouterr().err


def test_bad_override_is_a_user_error(toys, tmp_path, capsys) -> None:
    code = main(["run", SCEN, "--out", str(tmp_path), "--set", "coupling.scheme=fast"])
    assert code == 2
    assert "coupling.scheme" in capsys.readouterr().err


def test_inspect_and_report(toys, tmp_path, capsys) -> None:
    out = tmp_path / "r"
    main(["run", SCEN, "--out", str(out), *SHORT])
    capsys.readouterr()
    assert main(["inspect", str(out / "run.mcap")]) == 0
    text = capsys.readouterr().out
    assert "/fluid/pressure" in text and "20 of 20 windows" in text
    assert main(["report", str(out / "run.mcap"), "--out", str(tmp_path / "rep")]) == 0
    pngs = sorted(p.name for p in (tmp_path / "rep").glob("*.png"))
    assert pngs == ["armour_motion.png", "blocks_initial_final.png", "eta_gauges.png",
                    "force_caisson.png", "pressure_face_peak.png"]
    assert main(["inspect", str(tmp_path / "nope.mcap")]) == 2


def test_replay_reproduces_and_refuses_other_probes(toys, tmp_path, capsys) -> None:
    out = tmp_path / "r"
    main(["run", SCEN, "--out", str(out), *SHORT])
    assert main(["replay", str(out / "run.mcap"), "--no-progress"]) == 0
    rec, rep = read_run(out / "run.mcap"), read_run(out / "replay" / "replay.mcap")
    assert rep.n_windows == rec.n_windows
    assert np.abs(rep.pose - rec.pose).max() <= 1e-12
    capsys.readouterr()
    code = main(["replay", str(out / "run.mcap"), "--set", "probes.spacing_m=0.3"])
    assert code == 2
    assert "probe layout differs" in capsys.readouterr().err


def test_replay_refuses_two_way_runs(toys, tmp_path, capsys) -> None:
    out = tmp_path / "r"
    main(["run", SCEN, "--out", str(out), *SHORT, "--set", 'coupling.mode="two-way"'])
    capsys.readouterr()
    assert main(["replay", str(out / "run.mcap")]) == 2
    assert "two-way" in capsys.readouterr().err


def test_progress_bar_quiet_off_terminal_and_shown_on_request(capsys) -> None:
    from orchestrator.observers.progress import ProgressBar
    from orchestrator.runner import run_coupled
    from services.scene import load_scene

    scene = load_scene(SCEN, ["coupling.duration_s=0.2"])
    quiet = ProgressBar()
    assert not quiet.enabled  # pytest captures stdout: not a terminal
    run_coupled(scene, ToyFluid(), ToySolid(), [quiet])
    assert capsys.readouterr().out == ""
    shown = ProgressBar(enabled=True, refresh_s=0.0)
    run_coupled(scene, ToyFluid(), ToySolid(), [shown])
    text = capsys.readouterr().out
    assert "windows/s" in text and "t = 0.20/0.20 s" in text


def test_a_scenario_a_unit_refuses_is_a_user_error(toys, tmp_path, capsys) -> None:
    from services.scene.errors import ScenarioError

    class Refuses(ToyFluid):
        def setup(self, scene):
            raise ScenarioError("fluid.model", "this scene needs another model")

    toys["fluid"] = Refuses
    out = tmp_path / "r"
    assert main(["run", SCEN, "--out", str(out), *SHORT]) == 2
    assert "[fluid.model] this scene needs another model" in capsys.readouterr().err
    assert not (out / "run.mcap").exists()  # no half-made log of a run that never started


def test_duration_must_be_whole_windows(toys, tmp_path, capsys) -> None:
    code = main(["run", SCEN, "--out", str(tmp_path), *SHORT, "--set", "coupling.window_s=0.03"])
    assert code == 2
    assert "coupling.window_s" in capsys.readouterr().err
    assert not (tmp_path / "run.mcap").exists()


def test_replay_new_armour_shape_in_still_water(toys, tmp_path, capsys) -> None:
    """The armour units behind the wall saw still water only (the toy fluid's pulse is on the
    seaward face), so other shapes can be replayed: they get still water too."""
    out = tmp_path / "r"
    main(["run", SCEN, "--out", str(out), *SHORT])
    capsys.readouterr()
    assert main(["replay", str(out / "run.mcap"), "--no-progress", "--out", str(tmp_path / "t"),
                 "--set", 'armour.shape="tetrapod"']) == 0
    text = capsys.readouterr().out
    assert "new probes on unit1, unit2" in text and "still-water pressure" in text
    rep = read_run(tmp_path / "t" / "replay.mcap")
    from services.scene import load_scene

    scene = load_scene(SCEN, ['armour.shape="tetrapod"'])
    assert len(rep.scene["probes"]["points"]) == scene.probes.count
    pr = scene.probes
    arm = np.isin(pr.block, [i for i, b in enumerate(scene.blocks) if b.kind == "armour"])
    still = 1025.0 * 9.81 * np.clip(10.0 - pr.points[arm, 1], 0, None)
    assert np.allclose(rep.pressure[-1, arm], still, rtol=1e-12, atol=1e-9)


def test_unknown_transport_is_a_user_error(tmp_path, capsys) -> None:
    code = main(["run", SCEN, "--out", str(tmp_path), *SHORT, "--set",
                 'coupling.transport="carrier-pigeon"'])
    assert code == 2
    assert "coupling.transport" in capsys.readouterr().err


def test_zmq_transport_without_a_service_is_a_clear_error(tmp_path, capsys, monkeypatch) -> None:
    import orchestrator.transports as tr

    monkeypatch.setattr(tr, "PING_S", 0.2)
    code = main(["run", SCEN, "--out", str(tmp_path), *SHORT, "--set",
                 'coupling.transport="zmq"', "--set",
                 'coupling.fluid_endpoint="tcp://127.0.0.1:9"'])
    assert code == 2
    err = capsys.readouterr().err
    assert "[coupling.fluid_endpoint]" in err and "is the service running?" in err


def test_replay_refuses_a_folder_that_holds_a_replay(toys, tmp_path, capsys) -> None:
    """A second replay into the same folder is refused (outputs are never lost) unless
    --overwrite is given; the first replay's log is left as it was."""
    out = tmp_path / "r"
    main(["run", SCEN, "--out", str(out), *SHORT])
    assert main(["replay", str(out / "run.mcap"), "--no-progress"]) == 0
    first = (out / "replay" / "replay.mcap").read_bytes()
    capsys.readouterr()
    assert main(["replay", str(out / "run.mcap"), "--no-progress"]) == 2
    assert "already holds a run (replay.mcap" in capsys.readouterr().err
    assert (out / "replay" / "replay.mcap").read_bytes() == first
    assert main(["replay", str(out / "run.mcap"), "--no-progress", "--overwrite"]) == 0
