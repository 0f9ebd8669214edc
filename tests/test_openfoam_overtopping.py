"""Overtopping end to end: the small low-crest case (a solitary wave overtopping a caisson onto
two armour units behind it, scenarios/low-crest.toml) through `cosim run --fluid openfoam`,
with the DDA. One run feeds every test here (about a minute of interFoam on one core).

References: volume conservation (the water that crossed the crest is the water gained
shoreward of it) and OpenFOAM's own `forces` function object on the same patches."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest

from orchestrator.cli import main
from orchestrator.readback import read_run
from orchestrator.testing import check_run_log
from services.fluid.models.openfoam.environment import unavailable_reason

ROOT = Path(__file__).resolve().parents[1]
SCEN = ROOT / "scenarios/low-crest.toml"
DURATION = 5.5  # the overtopping is over by then (it starts at about 3.4 s)
# probes every 2 cm: with the scenario's 5 cm (13 on the caisson's 0.6 m front) the tributary
# sum of Eq. 22 fell 2.1% short of the patch integral at the caisson's peak load (the crest
# and its top agree to 0.4%: the shortfall is the quadrature of the peaked front profile)
PROBES = "probes.spacing_m=0.02"
MISSING = unavailable_reason()
pytestmark = pytest.mark.skipif(MISSING is not None and not os.environ.get("CI"),
                                reason=f"OpenFOAM: {MISSING}")


@pytest.fixture(scope="module")
def low_crest(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("low-crest")
    code = main(["run", str(SCEN), "--fluid", "openfoam", "--out", str(out), "--no-progress",
                 "--set", f"coupling.duration_s={DURATION}", "--set", PROBES])
    assert code == 0
    return out


def _case(out: Path):
    from services.fluid.models.openfoam.flume import cell_sizes
    from services.fluid.models.openfoam.mesh import read_polymesh
    from services.fluid.models.openfoam.run import OpenFoamRun
    from services.fluid.models.openfoam.sampling import ProbeSampling
    from services.scene import load_scene

    scene = load_scene(out / "scenario.toml")
    case = out / "openfoam-case"
    sc = scene.scenario
    run = OpenFoamRun(scene, case, cell_sizes(scene), sc.coupling.window_s,
                      sc.coupling.duration_s)
    sampling = ProbeSampling(scene, run.flume, read_polymesh(case))
    meta = json.loads((case / "cosim-case.json").read_text())
    return scene, run, sampling, meta


def test_overtopping_is_logged_summarised_and_plotted(low_crest: Path, tmp_path: Path) -> None:
    """/fluid/overtopping has one valid message per window; the summary and the report carry
    the overtopped volume; the mesh passed checkMesh."""
    n = round(DURATION / 0.02)
    counts = check_run_log(low_crest / "run.mcap")
    assert counts["/fluid/overtopping"] == n
    run = read_run(low_crest / "run.mcap")
    assert run.overtopping.shape == (n, 2)
    q, v = run.overtopping.T
    assert q.max() > 0.1 and v[-1] > 0.1  # m^3/s and m^3 per metre
    # the volume is the discharge's time integral (trapezoidal over the windows)
    assert np.allclose(np.diff(v), 0.5 * (q[1:] + q[:-1]) * 0.02, atol=1e-9)
    s = json.loads((low_crest / "summary.json").read_text())
    assert s["overtopping"]["volume_m3_per_m"] == pytest.approx(v[-1])
    assert s["units"]["fluid"]["model"] == "openfoam"
    assert main(["report", str(low_crest / "run.mcap"), "--out", str(tmp_path)]) == 0
    assert (tmp_path / "overtopping.png").stat().st_size > 10_000
    assert "Mesh OK." in (low_crest / "openfoam-case" / "log.checkMesh").read_text()


def test_overtopped_volume_equals_the_water_gained_shoreward(low_crest: Path) -> None:
    """The discharge over the caisson's rear crest edge, integrated over the windows, equals
    the growth of the water volume shoreward of that edge (OpenFOAM's volume integral of
    alpha.water over the shoreward cellZone) within 2%, at every second of the run."""
    _, runner, _, meta = _case(low_crest)
    run = read_run(low_crest / "run.mcap")
    t_sh, water = runner.shoreward_water()
    assert t_sh[0] <= 1.5 * meta["window_s"]  # the first sample is the initial state
    gained = water - water[0]
    v = run.overtopping[:, 1]
    assert v[-1] > 0.1
    for t in np.arange(1.0, DURATION + 1e-9, 1.0):
        k = int(np.argmin(np.abs(run.t - t)))
        g = float(np.interp(run.t[k] - meta["t_offset_s"], t_sh, gained))
        assert g == pytest.approx(v[k], abs=0.02 * v[-1]), t


@pytest.mark.parametrize("patch", ["caisson", "unit2"])
def test_probe_forces_match_openfoams_force_integral_at_peak(low_crest: Path, patch: str
                                                              ) -> None:
    """At the moment of peak load on the patch, the force from the probe pressures times
    their tributary lengths (the probes along the patch; Eq. 22) equals OpenFOAM's `forces`
    pressure integral over that patch within 2% (a 1 cm clearance closed in the mesh adds
    1 cm of patch on a 0.3 m side: unit2's left side is closed against unit1, its top and
    right side are wetted; the caisson's crest, faces and the part of its rear above unit1)."""
    scene, runner, sampling, meta = _case(low_crest)
    run = read_run(low_crest / "run.mcap")
    pr = scene.probes
    sel = (pr.block == scene.block_index(patch)) & sampling.sampled
    w = -pr.normals[sel] * pr.length[sel, None]
    f_probes = run.pressure[:, sel] @ w
    t_fo, f_fo = runner.patch_force(patch)
    tau = run.t - meta["t_offset_s"]
    live = tau > 0
    fo = np.column_stack([np.interp(tau[live], t_fo, f_fo[:, k]) for k in (0, 1)])
    k = int(np.argmax(np.hypot(*fo.T)))
    peak = fo[k]
    assert np.hypot(*peak) > 500.0  # N per m: a real load, not still water
    assert np.hypot(*(f_probes[live][k] - peak)) <= 0.02 * np.hypot(*peak)
