"""SGN at a reflecting wall (issue 10): the breaking switch does not fire for a wave that only
reflects, still fires where waves break on a beach, and the wall pressure handed to the DDA
integrates to the model's own momentum balance and converges with the grid."""

from __future__ import annotations

import math

import numpy as np
import pytest

from services.fluid.models.sgn import SGNModel
from services.fluid.unit import FluidUnit
from services.scene import load_scene

RG = 1025.0 * 9.81  # rho g, forces below in rho g h^2 on the 1 m deep wall scene


def _wall(e: float, dx: float = 0.05, *extra: str):
    """The wall scene at a/h = e; these tests check SGN's mechanics, also where its measured
    error is over the budget (a/h = 0.4), hence fluid.proceed_outside_validity."""
    return load_scene("scenarios/wall-flat.toml",
                      [f"wave.height_m={e}", f"fluid.cell_size_m={dx}", 'fluid.inlet="absorb"',
                       "wave.crest_x_m=12", "probes.spacing_m=0.05",
                       "fluid.proceed_outside_validity=true", *extra])


@pytest.mark.parametrize("e", [0.4, 0.7])
def test_reflection_at_a_wall_is_not_breaking(e):
    """Solitary waves up to a/h = 0.7 reflect from a vertical wall without breaking (fully
    nonlinear potential-flow computations of Cooker, Weidman & Bale 1997, J. Fluid Mech. 342,
    141-158, up to that amplitude); the crest-height criterion fired at the wall's run-up from
    a/h = 0.36 on (its run-up exceeds 0.8 of the depth), the criterion now used does not."""
    m = SGNModel(_wall(e))
    t, flagged, run_up = 0.0, 0, 0.0
    while t < 8.0:
        m.advance(t, 0.02)
        t += 0.02
        flagged = max(flagged, int(m.breaking.sum()))
        run_up = max(run_up, m.wall_eta())
    assert run_up > 1.8 * e  # the wave did reach the wall and run up
    assert flagged == 0
    assert float(m.omega.min()) == 1.0


@pytest.mark.parametrize("e", [0.2, 0.3])
def test_breaking_on_a_plane_beach_still_triggers(e):
    """Solitary waves that break on a 1:19.85 beach (Grilli et al. 1997: S0 = 1.521 s /
    sqrt(H/d) = 0.17 and 0.14, plunging breakers) are flagged as breaking where the still
    depth is within 15% of Grilli et al.'s breaking depth h_b / d = 0.149 S0^-0.523
    (J. Waterway Port Coastal Ocean Eng. 123, 102-112; fully nonlinear computations and
    experiments): 0.37 d and 0.42 d (the model gives 0.33 d and 0.45 d)."""
    sc = load_scene("scenarios/sloping-beach.toml",
                    [f"wave.height_m={e}", "fluid.cell_size_m=0.05", "domain.length_m=80",
                     "beach.toe_x_m=45", "wave.crest_x_m=20"])
    m = SGNModel(sc)
    t, onset = 0.0, None
    while t < 16.0 and onset is None:
        m.advance(t, 0.02)
        t += 0.02
        if m.breaking.any():
            onset = float(m.xc[m.breaking].min())
    assert onset is not None
    still_depth = float(m.still - sc.bed_level(np.array([onset]))[0])
    s0 = 1.521 / 19.85 / math.sqrt(e)
    assert still_depth == pytest.approx(0.149 * s0**-0.523, rel=0.15)


def test_wall_force_is_the_models_momentum_balance():
    """a/h = 0.4 on the wall scene, breaking switch on: the horizontal force from the probe
    pressures the DDA receives (sum p * length on the face) equals SGN's own momentum balance
    for the whole water body (rho g h_0^2 / 2 - d/dt rho sum q dx) within 1% at every window
    of the impact, and the peak within 0.2%; the model does not switch to breaking."""
    sc = _wall(0.4)
    unit = FluidUnit("sgn")
    unit.setup(sc)
    m = unit.impl
    face = unit.layout.face
    length = sc.probes.length[face]
    pose = np.zeros((sc.n_blocks, 3))
    probes, balance = [], []
    t = 0.0
    while t < 7.0 - 1e-9:
        out = unit.step(t, 0.02, {"pose": pose})
        t += 0.02
        if t > 3.0:
            probes.append(float(np.sum(out["pressure"][face] * length)))
            balance.append(m.momentum_balance_force())
    probes, balance = np.array(probes), np.array(balance)
    peak = balance.max()
    assert peak > 1.2 * 0.5 * RG  # the wave is on the wall: well above still water's force
    assert np.abs(probes - balance).max() < 0.01 * peak
    assert probes.max() == pytest.approx(peak, rel=2e-3)
    assert not m.breaking.any() and float(m.omega.min()) == 1.0


def test_wall_force_converges_with_the_grid():
    """The peak wall force of a/h = 0.4 on three grids (dx = 0.1, 0.05, 0.025 h): the
    differences shrink at an observed order of at least 1.5 and the two finest agree within
    0.1% (the two-cell curvature estimate it replaces stayed 6% above the balance on every
    grid)."""
    peaks = []
    for dx in (0.1, 0.05, 0.025):
        m = SGNModel(_wall(0.4, dx))
        t, peak = 0.0, 0.0
        while t < 6.0:
            m.advance(t, 0.01)
            t += 0.01
            if t > 4.0:
                peak = max(peak, m.wall_force())
        peaks.append(peak)
    d1, d2 = abs(peaks[0] - peaks[1]), abs(peaks[1] - peaks[2])
    assert math.log2(d1 / d2) >= 1.5
    assert d2 < 1e-3 * peaks[2]
