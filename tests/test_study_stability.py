"""`cosim study stability`, part (a): the measures the DDA map's classes are drawn from, checked
against exact answers, and a 3x3 map (time step x penalty) under a wave load recorded from the
reduced fluid (SGN), whose classes agree with direct runs at two of its points."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from orchestrator.cli import main as cosim
from orchestrator.readback import read_run
from orchestrator.runner import run_coupled
from orchestrator.studies import stability_dda as sd
from orchestrator.studies.sweep import local_pool
from services.dda import testing as dt
from services.dda.unit import DdaUnit
from services.scene.builder import load_scene


def _run(scene, duration):
    mon = sd.DdaMonitor(DdaUnit())
    out = run_coupled(scene, sd.StillWater(), mon)
    assert out.failure is None
    return mon


def _box_scene(gap, window, dda):
    """A 1 m block `gap` above a fixed base, started as built (no settling: dda.settle_s = 0,
    so the exact answers below hold from t = 0)."""
    dda = {"settle_s": 0.0, **dda}
    base = dt.box(-5.0, -1.0, 5.0, 0.0)
    blk = dt.box(0.0, gap, 1.0, 1.0 + gap)
    sc = dt.scene([base, blk], [True, False], dda=dda, still_level=-10.0)
    cs = sc.scenario.coupling.model_copy(update={"window_s": window, "duration_s": 0.05})
    object.__setattr__(sc.scenario, "coupling", cs)
    return sc


def test_energy_of_free_fall_is_conserved():
    """A block falling freely (no contact within range): Shi's update (Eq. 17, beta = 1/2,
    gamma = 1) is exact for constant gravity, so kinetic + potential energy stays zero to
    rounding: the energy measure and the work bookkeeping add up."""
    sc = _box_scene(5.0, 0.005, {"time_step_s": 1e-3})
    mon = _run(sc, 0.05)
    ke = np.array(mon.trace.kinetic)
    pe = np.array(mon.trace.potential)
    g = sc.water.gravity
    t = np.array(mon.trace.t)
    m = sc.blocks[1].mass
    assert ke[-1] == pytest.approx(0.5 * m * (g * t[-1]) ** 2, rel=1e-9)
    assert np.abs(ke + pe).max() <= 1e-9 * ke.max()
    meas = sd.measures(mon.trace, mon._final_stats, m * g)
    assert sd.classify(meas, False) == "stable"


def test_penetration_of_a_suddenly_loaded_block():
    """A 1 m block put on a rigid base with its weight suddenly applied: each of its two corner
    springs (penalty P) oscillates between 0 and twice the static overlap m g / (2 P), so the
    largest sampled penetration is m g / P (undamped linear oscillator under a step load).
    Sampled about 27 times per spring period (6.9 ms); 3% tolerance for the sampling."""
    kn = 1e9
    sc = _box_scene(0.0, 2.5e-4, {"time_step_s": 2.5e-5, "penalty_N_per_m": kn})
    mon = _run(sc, 0.05)
    m, g = sc.blocks[1].mass, sc.water.gravity
    peak = max(mon.trace.penetration_ratio) * 1.0  # block size 1 m
    assert peak == pytest.approx(m * g / kn, rel=0.03)


@pytest.fixture(scope="module")
def wave_recording(tmp_path_factory):
    """A short SGN + DDA paper-scene run whose wave reaches the caisson within 5 s."""
    out = tmp_path_factory.mktemp("rec")
    assert cosim(["run", "scenarios/paper-caisson.toml", "--fluid", "sgn", "--no-progress",
                  "--out", str(out), "--set", "fluid.proceed_outside_validity=true",
                  "--set", "wave.crest_x_m=160.0",
                  "--set", "coupling.duration_s=5.0"]) == 0
    return out / "run.mcap"


@pytest.mark.slow
def test_dda_map_3x3_agrees_with_direct_runs(wave_recording, tmp_path):
    rec = read_run(wave_recording)
    a, b = sd.wave_interval(rec, lead_s=0.5, tail_s=0.5)
    assert b > a
    dur = (b - a) * 0.01
    steps = [5e-4, 2e-3, 1e-2]
    pens = [2e8, 5e11, 5e13]
    pool = local_pool(2)
    try:
        mp = sd.run_map("scenarios/paper-caisson.toml", tmp_path / "map", pool, steps, pens,
                        "wave", dur, recording=wave_recording, start_window=a)
    finally:
        pool.close()
    assert len(mp.classes) == 3 and all(len(r) == 3 for r in mp.classes)
    # a rerun of the same map reuses every point
    pool = local_pool(1)
    try:
        again = sd.run_map("scenarios/paper-caisson.toml", tmp_path / "map", pool, steps, pens,
                           "wave", dur, recording=wave_recording, start_window=a)
    finally:
        pool.close()
    assert again.classes == mp.classes
    rows = json.loads((tmp_path / "map" / "sweep.json").read_text())["rows"]
    assert len(rows) == 9 and all(r["reused"] for r in rows)
    assert all(c in sd.CLASSES for r in mp.classes for c in r)  # every point was run
    doc = mp.to_json()
    json.dumps(doc)  # the map's JSON is plain data
    assert len(doc["points"]) == 9
    # two points run directly, outside the sweep: same class, same measures
    for pen, step in ((2e8, 2e-3), (5e13, 1e-2)):
        scene = load_scene("scenarios/paper-caisson.toml", [
            f"dda.penalty_N_per_m={pen}", f"dda.time_step_s={step}",
            f"dda.min_time_step_s={min(1e-7, min(steps) / 10)}",
            f"coupling.duration_s={dur!r}", "coupling.window_s=0.01"])
        direct = sd.run_point(scene, "wave", tmp_path / f"direct-{pen:g}-{step:g}", rec, a)
        i, j = pens.index(pen), steps.index(step)
        assert mp.classes[i][j] == direct["class"]
        point = next(p for p in doc["points"]
                     if p["penalty_N_per_m"] == pen and p["time_step_s"] == step)
        for k in ("max_penetration_over_size", "max_energy_residual_J_per_m", "substeps"):
            assert point["measures"][k] == pytest.approx(direct["measures"][k], rel=1e-9,
                                                         abs=1e-12), k
    # the wave does work on the blocks in every completed point
    works = [p["measures"]["fluid_work_J_per_m"] for p in doc["points"] if "measures" in p]
    assert works and all(math.isfinite(w) for w in works)


def test_study_cli_refuses_unknown_parts(capsys):
    assert cosim(["study", "stability", "--only", "dda,bogus", "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "--only" in err and "bogus" in err and "Traceback" not in err
