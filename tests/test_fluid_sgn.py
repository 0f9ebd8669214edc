"""Validation of the Serre-Green-Naghdi model (services/fluid/models/sgn.py), issue 4 list 1-7."""

from __future__ import annotations

import math

import numpy as np
import pytest

from services.fluid.models.sgn import SGNModel
from services.fluid.models.solitary import grimshaw_speed
from services.scene import load_scene


def _scene(name: str, *overrides: str):
    return load_scene(f"scenarios/{name}.toml", list(overrides))


def _crest(m: SGNModel) -> tuple[float, float]:
    """Crest position and elevation by a parabola through the highest cell and neighbours."""
    z = m.zeta
    i = int(np.argmax(z))
    y0, y1, y2 = z[i - 1], z[i], z[i + 1]
    off = 0.5 * (y0 - y2) / (y0 - 2 * y1 + y2)
    return m.xc[i] + off * m.dx, y1 - 0.25 * (y0 - y2) * off - m.still


@pytest.mark.parametrize("e", [0.1, 0.2, 0.3])
def test_solitary_speed_and_amplitude(e):
    """Flat-bed solitary wave a/h = e over 20 depths: crest speed within 0.3 % of Grimshaw's
    (1971) third-order c^2/(g h) = 1 + e - e^2/20 - 3e^3/70, amplitude change below 1 %.
    The initial wave is the exact SGN solitary wave (Serre 1953)."""
    sc = _scene("flat-channel", f"wave.height_m={e}", "fluid.cell_size_m=0.05",
                "wave.crest_x_m=15", 'fluid.inlet="absorb"', 'wave.theory="sgn_exact"')
    m = SGNModel(sc)
    x0, a0 = _crest(m)
    t_end = 20.0 / math.sqrt(9.81 * (1 + e))
    m.advance(0.0, t_end)
    x1, a1 = _crest(m)
    c = (x1 - x0) / t_end
    assert abs(c / grimshaw_speed(e, 1.0, 9.81) - 1) < 3e-3
    assert x1 - x0 > 19.0
    assert abs(a1 / a0 - 1) < 1e-2


def test_lake_at_rest_over_mound():
    """Well-balanced scheme (Audusse et al. 2004): water at rest over the paper's mound, porous
    layer and wall stays at rest, |u| < 1e-10 m/s after 1000 steps."""
    sc = _scene("paper-caisson", 'fluid.inlet="absorb"')
    m = SGNModel(sc)
    m.h = np.maximum(m.still - m.b, 0.0)
    m.q[:] = 0.0
    assert (m.b > 0.5).any() and m.pmask.any()  # the mound and the porous layer are there
    t = 0.0
    while m.steps < 1000:
        m.advance(t, 0.01)
        t += 0.01
    assert np.abs(m.u).max() < 1e-10


def test_closed_tank_mass():
    """Closed tank (walls at both ends) with a solitary wave running up and down a beach
    (wet/dry front): mass conserved to 1e-10 relative (finite-volume flux form)."""
    sc = _scene("sloping-beach", "wave.height_m=0.1", "wave.crest_x_m=15",
                'fluid.inlet="wall"', "fluid.cell_size_m=0.05")
    m = SGNModel(sc)
    m0 = m.mass()
    t = 0.0
    for _ in range(200):
        m.advance(t, 0.1)
        t += 0.1
    assert m.shoreline() > 0.1  # it did run up the beach
    assert abs(m.mass() - m0) / m0 < 1e-10


def test_synolakis_runup():
    """Non-breaking run-up of a solitary wave on a 1:19.85 beach, H/d = 0.0185: R/d within 5 %
    of Synolakis (1987), R/d = 2.831 sqrt(cot beta) (H/d)^(5/4)."""
    sc = _scene("sloping-beach", "domain.length_m=80", "beach.toe_x_m=45", "wave.crest_x_m=20",
                "fluid.cell_size_m=0.05", 'wave.theory="sgn_exact"',
                "coupling.duration_s=25")
    m = SGNModel(sc)
    run_up, t = 0.0, 0.0
    while t < 25.0:
        m.advance(t, 0.02)
        t += 0.02
        run_up = max(run_up, m.shoreline())
    ref = 2.831 * math.sqrt(19.85) * 0.0185**1.25
    assert abs(run_up / ref - 1) < 0.05


@pytest.mark.parametrize("e", [0.1, 0.2])
def test_wall_reflection_runup(e):
    """Solitary wave reflected by a vertical wall: the maximum run-up at the wall within 2 % of
    the weakly nonlinear R/h = 2e + e^2/2 + 3e^3/4 (Su & Mirie 1980; Byatt-Smith 1971), for
    the model's own steady wave (Serre 1953)."""
    sc = _scene("wall-flat", f"wave.height_m={e}", "fluid.cell_size_m=0.05",
                'fluid.inlet="absorb"', "wave.crest_x_m=12", 'wave.theory="sgn_exact"')
    m = SGNModel(sc)
    run_up, t = 0.0, 0.0
    while t < 10.0:
        m.advance(t, 0.02)
        t += 0.02
        run_up = max(run_up, m.wall_eta())
    ref = 2 * e + e**2 / 2 + 0.75 * e**3
    assert abs(run_up / ref - 1) < 0.02


def test_porous_steady_gradient():
    """Steady flow through a porous layer filling the water column: the pressure gradient
    balances the extended Forchheimer resistance A U + B U|U| (van Gent 1995, superficial
    velocity) within 1 % (the small convective term of the momentum flux is included)."""
    sc = _scene("flat-channel", "fluid.cell_size_m=0.2", "wave.height_m=1e-9",
                'fluid.outlet="absorb"', 'fluid.inlet="generate"', "fluid.inlet_zone_depths=0")
    m = SGNModel(sc)
    a_coef, b_coef, inertia = 2.21, 9215.0, 2.76
    mask = (m.xc > 15) & (m.xc < 45)
    m.set_porous(mask, np.full(m.n, 5.0), np.zeros(m.n), a_coef, b_coef, inertia)
    m.inflow = (1.0, 0.1)
    t = 0.0
    for _ in range(400):
        m.advance(t, 0.5)
        t += 0.5
    q, h, z = m.q, m.h, m.zeta
    i = int(np.argmin(np.abs(m.xc - 30.0)))
    core = (m.xc > 20) & (m.xc < 40)
    assert np.ptp(q[core]) < 1e-3 * q[i]  # steady: uniform discharge
    zx = (z[i + 1] - z[i - 1]) / (2 * m.dx)
    conv = (q[i + 1] ** 2 / h[i + 1] - q[i - 1] ** 2 / h[i - 1]) / (2 * m.dx) / h[i]
    grad = -1025.0 * (9.81 * zx + conv)
    u = q[i] / h[i]
    assert u > 0.01
    assert abs(grad / (a_coef * u + b_coef * u * abs(u)) - 1) < 1e-2
    # outside the layer there is no resistance: the surface is flat there
    j = int(np.argmin(np.abs(m.xc - 8.0)))
    assert abs(z[j + 1] - z[j - 1]) < 1e-3 * abs(z[i + 1] - z[i - 1])


def test_grid_convergence():
    """Smooth case (solitary wave a/h = 0.2 on a flat bed, 3 s): the L2 error against the exact
    SGN solitary wave (Serre 1953) shrinks with an observed order of at least 1.5 on three
    grids (dx = 0.1, 0.05, 0.025 m)."""
    errs = []
    for dx in (0.1, 0.05, 0.025):
        sc = _scene("flat-channel", f"fluid.cell_size_m={dx}", "wave.height_m=0.2",
                    "wave.crest_x_m=15", 'fluid.inlet="absorb"', 'wave.theory="sgn_exact"')
        m = SGNModel(sc)
        m.advance(0.0, 3.0)
        exact = m.init_wave.eta(m.xc, 3.0) + m.still
        errs.append(math.sqrt(np.mean((m.zeta - exact) ** 2)))
    orders = [math.log2(errs[0] / errs[1]), math.log2(errs[1] / errs[2])]
    assert min(orders) >= 1.5


def test_wall_moves_added_mass():
    """Two-way wall: a wall starting to accelerate away from still water (flat bed, depth h)
    lowers the non-hydrostatic wall force by the SGN added mass, F_nh = -rho h^2 A / sqrt(3)
    (linear SGN: a = A exp(sqrt(3)(x - x_w)/h) in front of the wall; Westergaard's
    potential-flow value is 0.543 rho h^2); within 1 % after 0.01 s, before the surface has
    responded (sqrt(g h) t = 0.03 m, against the decay length h / sqrt(3) = 0.58 m; later
    part of the acceleration is hydrostatic and the non-hydrostatic force is smaller)."""
    sc = _scene("wall-flat", "wave.height_m=1e-9", 'fluid.inlet="absorb"',
                "fluid.cell_size_m=0.02", 'coupling.mode="two-way"')
    m = SGNModel(sc, two_way=True)
    acc, dt, t = 0.05, 0.001, 0.0
    for k in range(1, 11):
        m.advance(t, dt, wall_dx=0.5 * acc * (k * dt) ** 2)
        t += dt
    y = np.linspace(0.0, 1.2, 2401)
    zw, bw = m.wall_surface()
    p = m.wall_pressure(y)
    p_h = 1025.0 * 9.81 * np.clip(zw - y, 0.0, None)
    f_nh = np.trapezoid(p - p_h, y)
    ref = -1025.0 * (zw - bw) ** 2 * acc / math.sqrt(3.0)
    assert abs(f_nh / ref - 1) < 0.01


def test_generating_inlet_feeds_the_wave():
    """Generating-absorbing inlet (Riemann invariant + relaxation zone): the exact SGN solitary
    wave a/h = 0.2 fed through x = 0 (crest 10 m outside at t = 0) arrives 30 m inside with
    its amplitude within 1 % (Serre 1953), and Eq. 24's Boussinesq wave (paper) within 6 %
    (it reshapes into the model's own solitary wave plus a tail)."""
    for profile, tol in (("sgn_exact", 0.01), ("boussinesq", 0.06)):
        sc = _scene("flat-channel", "wave.crest_x_m=-10", 'fluid.inlet="generate"',
                    f'wave.theory="{profile}"', "fluid.cell_size_m=0.05")
        m = SGNModel(sc)
        assert m.x0 == 0.0 and m.zeta.max() - m.still < 0.01
        peak, t = 0.0, 0.0
        while t < 16.0:
            m.advance(t, 0.02)
            t += 0.02
            peak = max(peak, float(m.eta_at(np.array([30.0]))[0]))
        assert abs(peak / 0.2 - 1) < tol


def test_dispersive_acceleration_of_exact_solitary_wave():
    """The elliptic step returns the non-hydrostatic acceleration of the exact SGN solitary
    wave: a = u_t + u u_x = (u - c) u_x for a wave steady in x - ct, a_nh = a + g eta_x
    (Serre 1953), to discretisation accuracy (2nd order: error / 4 when dx / 2)."""
    errs = []
    for dx in (0.1, 0.05):
        sc = _scene("flat-channel", "wave.height_m=0.3", "wave.crest_x_m=30",
                    f"fluid.cell_size_m={dx}", 'fluid.inlet="absorb"', 'wave.theory="sgn_exact"')
        m = SGNModel(sc)
        w = m.init_wave
        x = m.xc
        h = 1e-5
        ux = (w.u_mean(x + h) - w.u_mean(x - h)) / (2 * h)
        eta_x = (w.eta(x + h) - w.eta(x - h)) / (2 * h)
        exact = (w.u_mean(x) - w.c) * ux + 9.81 * eta_x
        errs.append(np.abs(m.nonhydrostatic() - exact).max() / np.abs(exact).max())
    assert errs[0] < 5e-3
    assert errs[1] < errs[0] / 3.0
