"""The higher-order references (services/fluid/references/, issue 11 phase 1).

The fully nonlinear tables (tests/data/*_fnpf.csv) are computed in this repository by the
conformal-mapping potential-flow solver; these tests check them against the published values
they can be checked against (Fenton's 1972 ninth-order celerity, the maximum Froude number of
Longuet-Higgins & Fenton 1974, the third-order wall run-up of Su & Mirie 1980 at small
amplitude), check that a fresh solver run reproduces committed rows, and check the loaders.
"""

from __future__ import annotations

import re

import numpy as np
import pytest

from services.fluid.references import data
from services.fluid.references.conformal import Collision, solve_solitary
from services.fluid.references.tables import solitary_period, wall_grid_step, wall_run


def _sol():
    return data.load_table(data.SOLITARY_TABLE)


def _wall():
    return data.load_table(data.WALL_TABLE)


# -- solitary wave -------------------------------------------------------------------------


def test_solitary_celerity_matches_fenton_ninth_order_at_small_amplitude():
    """c^2/(g h) of the table against Fenton's (1972) ninth-order series: the series is
    asymptotic, so the two must agree to its truncation error, O(e^10), for a/h <= 0.3."""
    t = _sol()
    a = t["a_over_h"]
    m = a <= 0.3 + 1e-9
    diff = np.abs(t["froude"][m] ** 2 - data.fenton_celerity_squared(a[m]))
    assert diff.max() < 2e-6
    # and it departs from it beyond, where the series is known to be poor
    assert abs(t["froude"][a == 0.7][0] ** 2 - data.fenton_celerity_squared(0.7)) > 1e-4


def test_solitary_maximum_froude_number():
    """Longuet-Higgins & Fenton (1974) found the solitary wave's speed to peak at
    F = c/sqrt(g h) = 1.294 near a/h = 0.79, below the highest wave (Hunter & Vanden-Broeck
    1983: F = 1.2909 at a/h = 0.8332): the table rises to 1.294 and levels off there."""
    t = _sol()
    f = t["froude"]
    assert abs(f.max() - 1.294) < 5e-4
    assert t["a_over_h"][np.argmax(f)] >= 0.78
    assert np.all(np.diff(f[t["a_over_h"] <= 0.79]) > 0)


def test_solitary_mass_and_energy_have_their_maxima_before_the_highest_wave():
    """Longuet-Higgins & Fenton (1974) showed that mass and energy, like the speed, reach
    maxima below the highest wave; in this table mass peaks near a/h = 0.75 and energy near
    0.78, before the speed."""
    t = _sol()
    a = t["a_over_h"]
    assert 0.7 <= a[np.argmax(t["mass"])] <= 0.77
    assert 0.75 <= a[np.argmax(t["kinetic"] + t["potential"])] <= 0.79


def test_solitary_table_numerical_error_is_small():
    """The fine-coarse differences committed with the table, and the flux check (trough flux
    = flux of the steady frame for a solitary wave), stay tiny."""
    t = _sol()
    ok = t["a_over_h"] <= 0.75 + 1e-9  # above, the crest sharpens towards the highest wave
    assert t["froude_err"][ok].max() < 1e-7 and t["froude_err"].max() < 1e-4
    assert t["mass_err"][ok].max() < 1e-7 and t["mass_err"].max() < 1e-4
    assert t["flux_mismatch"].max() < 1e-7


@pytest.mark.parametrize("a", [0.2, 0.5])
def test_fresh_steady_solve_reproduces_the_table(a):
    """A fresh Newton solve (the table's period, half its points) reproduces the committed
    row."""
    w = None
    for aa in [*np.arange(0.05, a, 0.1), a]:
        w = solve_solitary(float(aa), period=solitary_period(a), n=2048, guess=w)
    assert abs(w.froude - data.solitary_celerity(a)) < 1e-7
    assert abs(w.integrals()["mass"] - data.solitary_integrals(a)["mass"]) < 1e-6


# -- wall reflection -----------------------------------------------------------------------


def test_wall_runup_matches_su_mirie_at_small_amplitude():
    """Su & Mirie's (1980) run-up 2e + e^2/2 + 3e^3/4 is exact to third order: the fully
    nonlinear run-up must agree with it to O(e^4) for small e; beyond, the formula is high
    by 0.4-0.8 % for 0.2 <= a/h <= 0.4 (and crosses below the exact run-up by a/h = 0.45)."""
    t = _wall()
    a = t["a_over_h"]
    m = a <= 0.15 + 1e-9
    assert np.all(np.abs(t["runup"][m] - data.su_mirie_runup(a[m])) < 3.0 * a[m] ** 4)
    big = (a >= 0.2 - 1e-9) & (a <= 0.4 + 1e-9)
    assert np.all(data.su_mirie_runup(a[big]) / t["runup"][big] - 1 > 4e-3)


def test_wall_table_force_two_ways_and_conservation():
    """The wall force from the pressure (Bernoulli in the fluid) agrees with the force from
    the half domain's momentum balance, energy is conserved, and the two resolutions agree."""
    t = _wall()
    rel = np.abs(t["force"] - t["force_momentum"]) / t["force"]
    assert rel.max() < 2e-3
    ok = t["a_over_h"] <= 0.45 + 1e-9  # at 0.5 the sharp run-up is resolved to ~0.1 %
    assert t["energy_drift"].max() < 1e-6
    assert np.all(t["runup_err"][ok] < 1e-3 * t["runup"][ok])
    assert np.all(t["runup_err"] < 2e-3 * t["runup"])
    assert np.all(t["force_err"] < 1e-4 * t["force"])


def test_wall_force_history_splits_at_large_amplitude():
    """Cooker, Weidman & Bale (1997): the wall force of a large solitary wave has two maxima,
    with a dip near the time of maximum run-up, and its peak comes before the maximum run-up;
    small waves have one, at the time of maximum run-up."""
    t = _wall()
    a = t["a_over_h"]
    assert np.all(t["force_maxima"][a <= 0.4 + 1e-9] == 1)
    assert np.all(t["force_maxima"][a >= 0.45 - 1e-9] == 2)
    big = a >= 0.4 - 1e-9
    assert np.all(t["t_force"][big] < t["t_runup"][big] - 0.3)


@pytest.mark.slow
def test_fresh_wall_run_reproduces_the_table():
    """A fresh collision run at a/h = 0.3 at the table's coarse resolution reproduces the
    committed run-up and force within their error estimates; the surface pressure it computes
    at the wall's top vanishes (the dynamic condition) and energy is conserved."""
    a = 0.3
    r = wall_run(a, 2 * wall_grid_step(a), 0.02)
    assert abs(r.max_runup - data.wall_runup(a)) < 1e-4
    assert abs(r.max_force - data.wall_peak_force(a)) < 1e-4
    assert r.surface_pressure.max() < 1e-6
    assert r.energy_drift < 1e-6 and r.mass_drift < 1e-6


def test_collision_initial_state_is_two_mirror_waves():
    """The initial state: the steady wave's surface twice, at -+L/4, with even surface and
    potential about the wall, and at rest at the wall."""
    w = solve_solitary(0.2, period=40.0, n=512)
    c = Collision(w)
    n = c.n
    mirror = (n - np.arange(n)) % n
    assert np.allclose(c.y0, c.y0[mirror], atol=1e-12)
    assert np.allclose(c.phi0, c.phi0[mirror], atol=1e-12)
    y_t, _phi_t, _ = c.rhs(c.y0, c.phi0)
    # the tails of the two waves overlap there: exp(-kappa L/4) ~ 1e-6 at this period
    assert abs(c.y0[n // 2] - w.trough_y) < 1e-8 and abs(y_t[n // 2]) < 2e-6
    assert abs(c.y0[n // 4] - w.y[w.n // 2]) < 1e-12  # crest at xi = -L/4


# -- loaders -------------------------------------------------------------------------------


@pytest.mark.parametrize("fn,col,path", [
    (data.wall_runup, "runup", data.WALL_TABLE),
    (data.wall_peak_force, "force", data.WALL_TABLE),
    (data.solitary_celerity, "froude", data.SOLITARY_TABLE),
])
def test_interpolation_reproduces_nodes_and_leave_one_out(fn, col, path):
    """The spline passes through the tabulated points, and dropping an interior point the
    spline through the others predicts it within 0.2 % (the interpolation error bound)."""
    from scipy.interpolate import CubicSpline

    t = data.load_table(path)
    a, v = t["a_over_h"], t[col]
    assert np.allclose(fn(a), v, rtol=1e-12, atol=0)
    worst = 0.0
    for i in range(2, a.size - 2):
        keep = np.arange(a.size) != i
        worst = max(worst, abs(CubicSpline(a[keep], v[keep])(a[i]) / v[i] - 1))
    assert worst < 2e-3


def test_loaders_numpy_in_and_out_and_refuse_outside_range():
    x = np.array([[0.1, 0.2], [0.3, 0.4]])
    assert data.wall_runup(x).shape == (2, 2)
    assert np.ndim(data.solitary_celerity(0.3)) == 0
    with pytest.raises(ValueError, match=re.escape("a_over_h = 0.9")):
        data.wall_runup(0.9)
    with pytest.raises(ValueError, match=re.escape("a_over_h = 0.001")):
        data.solitary_celerity([0.001, 0.2])


# -- plane beach ---------------------------------------------------------------------------


def test_beach_breaking_fit_matches_synolakis_printed_fit():
    """Synolakis (1987) fitted his breaking run-up on 1:19.85 by R/d = 1.109 (H/d)^0.582; the
    committed laboratory fit agrees with it within 2.1 % over his range."""
    hd = np.linspace(data.SYNOLAKIS_BREAKING_HD, data.SYNOLAKIS_RANGE[1], 50)
    r = data.beach_runup(hd, 19.85, breaking=True)
    assert np.abs(r / (1.109 * hd**0.582) - 1).max() < 0.021


def test_beach_nonbreaking_agrees_with_runup_law_where_the_law_holds():
    """For small waves (H/d = 0.01) the laboratory fit and Synolakis's run-up law agree within
    the laboratory scatter; at H/d = 0.04 the law is far above the measurements (the case of
    issue 11: more than 30 %)."""
    lab = data.beach_runup(0.01, 19.85, breaking=False)
    law = data.synolakis_runup_law(0.01, 19.85)
    assert abs(law / lab - 1) < data.LAB_FIT_NONBREAKING[2]
    assert data.synolakis_runup_law(0.04, 19.85) / data.beach_runup(0.04, 19.85, False) > 1.3


def test_beach_refusals():
    with pytest.raises(ValueError, match=re.escape("1:19.85")):
        data.beach_runup(0.1, 10.0, breaking=True)
    with pytest.raises(ValueError, match=re.escape("H_over_d = 0.1")):
        data.beach_runup(0.1, 19.85, breaking=False)
    with pytest.raises(ValueError, match=re.escape("H_over_d = 0.02")):
        data.beach_runup(0.02, 19.85, breaking=True)
    # other slopes: the law, up to Synolakis's non-breaking criterion 0.818 cot^(-10/9)
    s = 10.0
    lim = 0.818 * s ** (-10 / 9)
    assert data.beach_runup(0.5 * lim, s, False) == pytest.approx(
        2.831 * np.sqrt(s) * (0.5 * lim) ** 1.25)
    with pytest.raises(ValueError):
        data.beach_runup(1.1 * lim, s, False)


@pytest.mark.parametrize("a", [0.1, 0.4, 0.7])
def test_models_exact_solitary_wave_matches_the_table(a):
    """The fluid models' exact solitary wave (wave.theory = "euler", services/fluid/models/
    solitary.py, issue 10) against the committed fully nonlinear table: crest speed within
    1e-7 of sqrt(g h) and mass within 1e-5 h^2."""
    from services.fluid.models.solitary import SolitaryWave

    g, d = 9.81, 1.0
    w = SolitaryWave("euler", a, d, g)
    assert abs(w.c / np.sqrt(g * d) - data.solitary_celerity(a)) < 1e-7
    x = np.linspace(-60.0, 60.0, 24001)
    mass = np.trapezoid(w.eta(x, 0.0), x)
    assert abs(mass - data.solitary_integrals(a)["mass"]) < 1e-5


def test_wall_run_refuses_to_return_a_blown_up_solution():
    """Beyond its reach (a/h = 0.6 on a coarse grid) the run stops with a clear error instead
    of tabulating NaN."""
    with pytest.raises(RuntimeError, match="lost smoothness"):
        wall_run(0.6, 0.12, 0.02)
