"""`cosim run` writes its summary from the windows kept in memory (RunCollector) instead of
reading its MCAP back: the summary must be the one the log gives, for a completed run with
bonds and for a run that fails mid-way."""

from __future__ import annotations

import json

import pytest

from orchestrator.cli import main
from orchestrator.readback import read_run
from orchestrator.summary import summarise

PAPER = "scenarios/paper-caisson.toml"
SGN = ["--fluid", "sgn", "--no-progress", "--set", "fluid.proceed_outside_validity=true"]


def _same_as_log(folder) -> dict:
    written = json.loads((folder / "summary.json").read_text())
    from_log = json.loads(json.dumps(summarise(read_run(folder / "run.mcap"))))
    from_log["wall_s"] = written["wall_s"]  # the command's clock, not the log's
    assert written == from_log
    return written


def test_summary_of_a_bonded_run_is_the_logs(tmp_path) -> None:
    """The paper scene with the armour bonded (cohesion 2 MPa): windows, forces, poses and
    the bonds read from the last window's contacts all agree with the log."""
    out = tmp_path / "run"
    assert main(["run", PAPER, "--out", str(out), *SGN,
                 "--set", "coupling.duration_s=0.3", "--set", "contact.cohesion_Pa=2e6",
                 "--set", "contact.tensile_strength_Pa=1e6"]) == 0
    s = _same_as_log(out)
    assert s["windows"] == 30 and s["bonds"]["bonds"] > 0
    assert s["peak_force"]["horizontal_N_per_m"] != 0.0


def test_summary_of_a_failed_run_is_the_logs(tmp_path, capsys: pytest.CaptureFixture) -> None:
    """A run the DDA fails mid-way (a penalty too soft for the caisson, no settling: it
    sinks through the mound in window 8) sums up the windows it completed, with the failure
    status, exactly as its log does."""
    out = tmp_path / "run"
    assert main(["run", PAPER, "--out", str(out), *SGN, "--set", "coupling.duration_s=1",
                 "--set", "dda.penalty_N_per_m=3e7", "--set", "dda.settle_s=0"]) == 1
    capsys.readouterr()
    s = _same_as_log(out)
    assert s["status"] == "failed" and 0 < s["windows"] < 100
