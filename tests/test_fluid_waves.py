"""The incident solitary wave (services/fluid/models/solitary.py): the exact Euler wave is
exact, and every fluid model starts from the same wave (mass, momentum, crest speed)."""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import pytest

from services.fluid.models.analytic import AnalyticModel
from services.fluid.models.openfoam.environment import run_tool, unavailable_reason
from services.fluid.models.sgn import SGNModel
from services.fluid.models.solitary import SolitaryWave, euler_profile, wave_of
from services.scene import load_scene

ROOT = Path(__file__).resolve().parents[1]
MISSING = unavailable_reason()
needs_openfoam = pytest.mark.skipif(
    MISSING is not None and not os.environ.get("CI"), reason=f"OpenFOAM: {MISSING}")
G = 9.81


@pytest.mark.parametrize("e", [0.1, 0.3, 0.6, 0.7])
def test_euler_wave_satisfies_bernoulli_and_mass_flux(e):
    """The computed wave satisfies the surface Bernoulli condition
    (F^2 - 2 eta) |z_xi|^2 = F^2 to 1e-9 (independent of the Babenko form it was solved in);
    in the bulk the horizontal velocity integrates over the column to c eta (mass
    conservation in the wave's frame) within 5e-4, and the bed is a streamline."""
    p = euler_profile(e)
    assert p.residual < 1e-9
    w = SolitaryWave("euler", e * 10.0, 10.0, G)
    for x in (0.0, 3.0, 12.0, 30.0):
        h = 10.0 + float(w.eta(x))
        y = np.linspace(0.0, h, 4001)
        u, v = w.velocity(np.full_like(y, x), y)
        q = np.trapezoid(u, y)
        assert q == pytest.approx(w.c * float(w.eta(x)), rel=5e-4, abs=1e-9)
        assert abs(v[0]) < 1e-9 * w.c


def test_euler_wave_against_grimshaw_and_published_integrals():
    """Small amplitude: the speed tends to Grimshaw's (1971) third order,
    c^2/(g d) = 1 + e - e^2/20 - 3e^3/70, with an O(e^4) difference (4e-6 at e = 0.1). For
    H = 6 m on d = 10 m: mass 193.9 m^2, momentum 2400 m^3/s, crest speed 12.38 m/s (the exact
    figures quoted in issue 10). The crest speed peaks near a/d = 0.79 at F = 1.294
    (Longuet-Higgins & Fenton 1974), so it is still rising at 0.78 but below that peak."""
    p = euler_profile(0.1)
    assert p.froude**2 == pytest.approx(1 + 0.1 - 0.01 / 20 - 3e-3 / 70, rel=1e-5)
    w = SolitaryWave("euler", 6.0, 10.0, G)
    assert w.mass() == pytest.approx(193.9, abs=0.05)
    assert w.momentum() == pytest.approx(2400.0, abs=1.0)
    assert w.c == pytest.approx(12.38, abs=0.005)
    assert w.momentum() == pytest.approx(w.c * w.mass(), rel=1e-9)  # steady: I = c M
    f70, f78 = euler_profile(0.7).froude, euler_profile(0.78).froude
    assert f70 < f78 < 1.2942


@pytest.mark.parametrize("theory", ["euler", "boussinesq", "grimshaw", "sgn_exact"])
def test_analytic_and_sgn_start_from_the_same_wave(theory):
    """On the paper scene the SGN grid holds the wave's mass and momentum (its flux Q) within
    0.1%, and the analytic model's surface is the same wave; the wave's centroid moves at
    momentum / mass, which for a steady theory is its crest speed."""
    sc = load_scene(ROOT / "scenarios/paper-caisson.toml", [f'wave.theory="{theory}"'])
    w = wave_of(sc)
    m = SGNModel(sc)
    flat = m.b < 1e-9  # the flat seabed, where the whole wave is at t = 0
    mass = float(np.sum((m.h + m.b - m.still)[flat]) * m.dx)
    mom = float(np.sum(m.q[flat]) * m.dx)
    assert mass == pytest.approx(w.mass(), rel=1e-3)
    assert mom == pytest.approx(w.momentum(), rel=1e-3)
    if theory != "boussinesq":
        assert mom / mass == pytest.approx(w.c, rel=1e-3)
    a = AnalyticModel(sc)
    x = m.xc[flat]
    assert np.allclose(a.eta_at(x) - a.wave.eta(2 * a.xw - x), w.eta(x), atol=1e-12)


def test_sgn_crest_moves_at_the_wave_speed():
    """SGN started from the exact Euler wave a/d = 0.3: its crest moves at the wave's speed
    within 1% over 20 depths (it settles into an SGN solitary wave of the same mass)."""
    sc = load_scene(ROOT / "scenarios/flat-channel.toml",
                    ["wave.height_m=0.3", "fluid.cell_size_m=0.05", "wave.crest_x_m=15",
                     'fluid.inlet="absorb"', "domain.length_m=80"])
    m = SGNModel(sc)

    def crest() -> float:
        z = m.zeta
        i = int(np.argmax(z))
        off = 0.5 * (z[i - 1] - z[i + 1]) / (z[i - 1] - 2 * z[i] + z[i + 1])
        return m.xc[i] + off * m.dx

    c = wave_of(sc).c
    x0 = crest()
    t_end = 20.0 / c
    m.advance(0.0, t_end)
    assert (crest() - x0) / t_end == pytest.approx(c, rel=0.01)


@needs_openfoam
@pytest.mark.parametrize("theory", ["euler", "boussinesq"])
def test_openfoam_initial_field_is_the_same_wave(tmp_path: Path, theory):
    """OpenFOAM's initial alpha and U on the paper flume (cut cells of 0.5 m at the structure,
    1 m in the far field) hold the wave's mass and momentum within 1% (alpha V and
    alpha U_x V summed over the cells)."""
    from foamlib import FoamFieldFile
    from shapely.geometry import box

    from services.fluid.models.openfoam.flume import CellSizes
    from services.fluid.models.openfoam.run import OpenFoamRun

    sc = load_scene(ROOT / "scenarios/paper-caisson.toml", [f'wave.theory="{theory}"'])
    run = OpenFoamRun(sc, tmp_path / "case", CellSizes.of(0.5, 1.0), window=0.05,
                      duration=1.0)
    run.prepare()
    run_tool(["postProcess", "-func", "writeCellVolumes", "-time", "0"], run.case, "vol")
    vol = np.asarray(FoamFieldFile(run.case / "0" / "V").internal_field, dtype=float)
    alpha = np.asarray(FoamFieldFile(run.case / "0" / "alpha.water").internal_field,
                       dtype=float)
    u = np.asarray(FoamFieldFile(run.case / "0" / "U").internal_field, dtype=float)
    w = wave_of(sc)
    fl = run.flume
    # water above the still level: the flume's fluid area below it (porous zone included)
    still_volume = fl.fluid.intersection(box(fl.x_in, -1.0, fl.x_out,
                                             sc.water.still_level)).area
    mass = float(np.sum(alpha * vol)) - still_volume
    assert mass == pytest.approx(w.mass(), rel=0.01)
    assert float(np.sum(alpha * u[:, 0] * vol)) == pytest.approx(w.momentum(), rel=0.01)
    assert run.wave.c == w.c and math.isclose(run.t_offset * w.c, run.wave.x0 - w.x0)
