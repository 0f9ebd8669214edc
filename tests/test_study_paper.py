"""`cosim study paper`: the report generator on a tiny sweep (the paper scene with the wave
started close to the structure, a few seconds, coarse SGN), the Eq. 28 fit, and the sections
that need other models: they say why they are not computed, and compute from the runs'
summaries once their precondition holds."""

from __future__ import annotations

import json

import numpy as np
import pytest

from orchestrator.readback import read_run
from orchestrator.studies import paper
from orchestrator.studies.sweep import local_pool

# (the paper scene is outside SGN's measured envelope; the tiny sweep uses it for speed)
TINY = ["wave.crest_x_m=160.0", "coupling.duration_s=5.0", "fluid.cell_size_m=1.0",
        "fluid.proceed_outside_validity=true"]
SCENARIO = "scenarios/paper-caisson.toml"


def test_eq28_check_and_fit():
    """The paper's alpha (0.41, 1.45, 0.5) against its own Fig. 12 points: by hand,
    0.41 + 1.45 e^(0.5 S) = 2.80, 4.35, 6.91, 11.12 m for S = 1..4, not 1.86..9.28 m."""
    chk = paper.paper_check()
    assert np.allclose(chk["predicted_m"], [2.800, 4.351, 6.909, 11.124], atol=2e-3)
    assert not chk["reproduces"]
    # exact Eq. 28 data: the fit recovers its coefficients
    s = np.array([1.0, 2.0, 3.0, 4.0])
    fit = paper.fit_eq28(s, paper.eq28(s, -0.5, 1.2, 0.55))
    assert fit["ok"] and np.allclose(fit["alpha"], [-0.5, 1.2, 0.55], rtol=1e-6)
    # the paper's own four points: three coefficients fit them to a few decimetres
    pf = paper.fit_eq28(paper.PAPER_SLOPES, paper.PAPER_IWH_M)
    assert pf["ok"] and pf["rms_m"] < 0.3


@pytest.fixture(scope="module")
def tiny_report(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper")
    pool = local_pool(2)
    try:
        report = paper.make_report(SCENARIO, out, out / "runs", pool, fluid="sgn",
                                   extra=TINY, progress=False, say=lambda s: None)
    finally:
        pool.close()
    return out, report


@pytest.mark.slow
def test_report_iwh_section(tiny_report):
    out, report = tiny_report
    text = report.read_text()
    data = json.loads((out / "report.json").read_text())
    iwh = next(s for s in data["sections"] if s["title"].startswith("IWH_max"))
    assert iwh["computed"]
    assert (out / "iwh_slope.png").is_file()
    ours = iwh["data"]["ours"]
    assert [o["slope"] for o in ours] == [1.0, 2.0, 3.0, 4.0]
    runs = out / "runs" / "iwh"
    rows = json.loads((runs / "sweep.json").read_text())["rows"]
    for o in ours:
        row = next(r for r in rows if r["mound.seaward_slope"] == o["slope"])
        run = read_run(runs / row["folder"] / "run.mcap")
        names = run.scene["gauges"]["names"]
        assert names[-1] == paper.IWH_GAUGE
        # the IWH gauge stands 5 cm seaward of the caisson face
        face = run.scene["wall"]["x"] if run.scene.get("wall") else None
        gx = run.scene["gauges"]["x"][-1]
        if face is not None:
            assert gx == pytest.approx(face - paper.IWH_OFFSET_M, abs=1e-9)
        # the report's number is that gauge's largest elevation, as defined
        assert o["iwh_max_m"] == pytest.approx(float(run.eta[:, -1].max()))
        assert f"| 1:{o['slope']:g} | {paper.PAPER_IWH_M[int(o['slope']) - 1]} | " \
               f"{o['iwh_max_m']:.2f} |" in text
    assert "do not reproduce its own four points" in text
    assert paper.IWH_DEFINITION in text
    fit = iwh["data"]["our_fit"]
    assert "our fit of our points" in text
    if fit["ok"]:
        assert len(fit["alpha"]) == 3


@pytest.mark.slow
def test_report_says_what_is_not_computed(tiny_report):
    out, report = tiny_report
    text = report.read_text()
    data = json.loads((out / "report.json").read_text())
    by = {s["title"].split(":")[0]: s for s in data["sections"]}
    assert "**Not computed yet:**" in text
    for key in ("Armour shape", "Cohesion"):
        s = by[key]
        assert not s["computed"]
        assert "no wave load reached the shoreward armour units" in s["reason"]
        assert not s["figures"]
    tke = next(s for s in data["sections"] if s["title"].startswith("TKE"))
    assert not tke["computed"] and "turbulence" in tke["reason"]
    # no placeholder figures for what was not computed
    assert not (out / "armour_sd.png").exists()
    assert not (out / "cohesion_units.png").exists()
    assert not (out / "tke.png").exists()
    assert "sigma_t = 0 instead" in text


@pytest.mark.slow
def test_armour_sections_compute_once_loaded(tiny_report, monkeypatch):
    """With the load precondition met (as a fluid model with overtopping will meet it), the
    SD section is built from the runs' summaries (reusing the tiny report's runs)."""
    out, _ = tiny_report
    monkeypatch.setattr(paper, "armour_load", lambda mcap: {
        "max_deviation_Pa": 1e5, "scale_Pa": 6e4, "loaded": True, "model": "sgn"})
    pool = local_pool(1)
    try:
        over = paper.resolution_overrides(paper.Path(SCENARIO), TINY, "sgn", "coarse")
        ctx = paper.Context(paper.Path(SCENARIO), out, out / "runs", pool, over, "sgn",
                            False, lambda s: None)
        sd = paper.section_sd(ctx)
        coh = paper.section_cohesion(ctx)
    finally:
        pool.close()
    assert sd.computed and (out / "armour_sd.png").is_file()
    rows = json.loads((out / "runs" / "armour-shape" / "sweep.json").read_text())["rows"]
    assert all(r["reused"] for r in rows)
    for r in rows:
        summ = json.loads((out / "runs" / "armour-shape" / r["folder"] / "summary.json")
                          .read_text())
        assert sd.data["sd"][r["armour.shape"]] == summ["armour_sd_eq29"]
    assert "SD_cube > SD_accropod > SD_tetrapod" in sd.text
    # cohesion: computed, or plainly not (bonds that change nothing)
    if not coh.computed:
        assert "cohesion changed nothing" in coh.reason


def test_tke_reader_on_a_written_case(tmp_path):
    """read_tke / tke_stats / plot_tke on an OpenFOAM case written with foamlib (k and C at
    t = 24): the values come back as written, and the box statistics are exact."""
    from foamlib import FoamFieldFile, FoamFile

    (tmp_path / "24").mkdir()
    (tmp_path / "system").mkdir()
    cd = FoamFile(tmp_path / "system" / "controlDict")
    cd["application"] = "interFoam"
    gx, gy = np.meshgrid(np.arange(10.0), np.arange(5.0))
    x, y = gx.ravel(), gy.ravel()
    k = x**2
    for name, cls, val in (("k", "volScalarField", k),
                           ("C", "volVectorField", np.column_stack([x, y, 0 * x]))):
        f = FoamFieldFile(tmp_path / "24" / name)
        f.header = {"version": 2.0, "format": "ascii", "class": cls, "object": name}
        f.dimensions = [0, 2, -2, 0, 0, 0, 0] if name == "k" else [0, 1, 0, 0, 0, 0, 0]
        f.internal_field = val
        f.boundary_field = {}
    field = paper.read_tke(tmp_path, 24.0)
    assert np.allclose(field["k"], k) and np.allclose(field["y"], y)
    st = paper.tke_stats(field, (2.0, 4.0, 0.0, 0.5))
    assert st == {"mean_m2_s2": pytest.approx((4 + 9 + 16) / 3), "max_m2_s2": 16.0, "cells": 3}
    paper.plot_tke(tmp_path / "tke.png", {"a": field, "b": field}, (0.0, 9.0, 0.0, 5.0))
    assert (tmp_path / "tke.png").stat().st_size > 0


def test_turbulence_choice_prefers_the_papers_k_epsilon():
    from typing import Literal

    assert paper.turbulence_choice(Literal["laminar", "kOmegaSST", "kEpsilon"]) == "kEpsilon"
    assert paper.turbulence_choice(Literal["laminar", "kOmegaSST"] | None) == "kOmegaSST"
    assert paper.turbulence_choice(Literal["laminar"]) is None
