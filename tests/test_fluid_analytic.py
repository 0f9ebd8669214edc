"""The analytic model: Goda/Takahashi pressures against hand computations, and the wall
surface/pressure of the reflected solitary wave (services/fluid/models/analytic.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from services.fluid.models.analytic import AnalyticModel
from services.fluid.models.goda import GodaInput, goda_profile, goda_takahashi
from services.scene import load_scene

RHO, G = 1025.0, 9.81


def _rel(a: float, b: float) -> float:
    return abs(a - b) / max(abs(b), 1e-300)


def test_goda_takahashi_hand_case_impulsive():
    """Goda (2000, section 4.2) with Takahashi et al. (1994) alpha_I, worked by hand:
    H = 6, L = 100, h = 12, h' = 8, d = 6, h_c = 5, B_M = 15, h_b = 12 (CEM VI-5-139)."""
    r = goda_takahashi(GodaInput(H=6.0, L=100.0, h=12.0, h_base=8.0, d=6.0, crest=5.0,
                                 berm=15.0, h_b=12.0), RHO, G)
    x = 4 * math.pi * 12 / 100  # 1.50796...
    alpha1 = 0.6 + 0.5 * (x / math.sinh(x)) ** 2
    alpha2 = min(6.0 / 36.0 * 1.0, 2.0)  # (h_b - d)/(3 h_b) (H/d)^2 = 1/6
    alpha3 = 1 - 8 / 12 * (1 - 1 / math.cosh(2 * math.pi * 12 / 100))
    # delta11 = 0.93 (0.15 - 0.12) + 0.36 (0.5 - 0.6) = -0.0081 -> delta1 = 20 delta11
    # delta22 = -0.36 (0.03) + 0.93 (-0.1) = -0.1038 -> delta2 = 4.9 delta22
    alpha_i1 = math.cos(-0.50862) / math.cosh(-0.162)
    alpha_i = 1.0 * alpha_i1  # alpha_I0 = H/d = 1
    p1 = (alpha1 + alpha_i) * RHO * G * 6.0
    assert r.impulsive and alpha_i > alpha2
    for got, want in [(r.alpha1, alpha1), (r.alpha2, alpha2), (r.alpha3, alpha3),
                      (r.alpha_I1, alpha_i1), (r.alpha_I, alpha_i), (r.alpha_star, alpha_i),
                      (r.p1, p1), (r.p3, alpha3 * p1), (r.p4, (1 - 5 / 9) * p1),
                      (r.pu, alpha1 * alpha3 * RHO * G * 6.0), (r.eta_star, 9.0)]:
        assert _rel(got, want) < 1e-9
    # profile: p1 at still water, p3 at the base, p4 at the crest, 0 above it
    z = np.array([0.0, -8.0, 5.0, 5.5, -4.0])
    p = goda_profile(r, z, 8.0, 5.0)
    assert _rel(p[0], p1) < 1e-9 and _rel(p[1], alpha3 * p1) < 1e-9
    assert _rel(p[2], (1 - 5 / 9) * p1) < 1e-9 and p[3] == 0.0
    assert _rel(p[4], 0.5 * (p1 + alpha3 * p1)) < 1e-9


def test_goda_takahashi_hand_case_high_mound():
    """Second branch of Takahashi's alpha_I1 (delta2 > 0, delta11 > 0) and alpha_I0 = 2 when
    H > 2d: H = 3, L = 80, h = 10, d = 1, B_M = 20 (worked by hand)."""
    r = goda_takahashi(GodaInput(H=3.0, L=80.0, h=10.0, h_base=2.0, d=1.0, crest=4.0,
                                 berm=20.0, h_b=10.0), RHO, G)
    # delta11 = 0.93 * 0.13 + 0.36 * 0.3 = 0.2289 -> delta1 = 15 * 0.2289 = 3.4335
    # delta22 = -0.36 * 0.13 + 0.93 * 0.3 = 0.2322 -> delta2 = 3 * 0.2322 = 0.6966
    alpha_i1 = 1 / (math.cosh(3.4335) * math.sqrt(math.cosh(0.6966)))
    assert _rel(r.alpha_I0, 2.0) < 1e-12
    assert _rel(r.alpha_I1, alpha_i1) < 1e-9
    assert _rel(r.alpha_I, 2 * alpha_i1) < 1e-9
    alpha2 = min(9.0 / 30.0 * 9.0, 2.0 / 3.0)  # the 2d/H cap applies
    assert _rel(r.alpha2, alpha2) < 1e-9


def _wall_scene(e: float):
    return load_scene("scenarios/wall-flat.toml", [f"wave.height_m={e}", "probes.spacing_m=0.05",
                                                    'wave.theory="boussinesq"'])


@pytest.mark.parametrize("e", [0.1, 0.3])
def test_analytic_wall_runup_and_dynamic_pressure(e):
    """At the wall the analytic surface peaks at R/h = 2e + e^2/2 + 3e^3/4 (Su & Mirie 1980);
    there eta_t = 0 and the bed pressure is rho g h_w + rho G1 h_w^2 / 2 with
    G1 = eta_tt / h_w = F c^2 (-2 a k^2) / h_w (sech^2 profile, F = 2 + e/2 + 3e^2/4)."""
    sc = _wall_scene(e)
    m = AnalyticModel(sc)
    w = m.wave
    t_peak = (sc.wall.x - w.x0) / w.c
    m.t = t_peak
    r = 2 * e + e**2 / 2 + 0.75 * e**3
    assert _rel(m.wall_eta(), r * sc.wave.depth) < 1e-12
    hw = sc.wave.depth + m.wall_eta()
    g1 = (2 + e / 2 + 0.75 * e**2) * w.c**2 * (-2 * w.a * w.k**2) / hw
    p_bed = float(m.wall_pressure(np.array([0.0]))[0])
    expect = RHO * G * hw + RHO * g1 * hw**2 / 2
    assert p_bed < RHO * G * hw  # below hydrostatic at the run-up peak
    assert _rel(p_bed, expect) < 1e-5


def test_analytic_gauges_incident_plus_reflected():
    """Surface at a gauge: the incident wave of Eq. 24 plus its mirror image in the wall."""
    sc = _wall_scene(0.2)
    m = AnalyticModel(sc)
    m.advance(0.0, 2.0)
    x = np.array([8.0, 29.0])
    w = m.wave
    xc = w.x0 + w.c * 2.0
    k = math.sqrt(3 * 0.2 / 4)
    want = 0.2 / np.cosh(k * (x - xc)) ** 2 + 0.2 / np.cosh(k * (2 * 30.0 - x - xc)) ** 2
    assert np.allclose(m.eta_at(x), want, rtol=1e-12, atol=1e-15)


def test_analytic_wall_pressure_has_the_convective_vertical_acceleration():
    """Hand case while the wall surface rises (k X = 0.7 before the crest arrives): at the wall
    w = s eta_t / h, so Dw/Dt = s [(eta_t/h)_t + (eta_t/h)^2] = s eta_tt / h and the bed
    pressure is rho g h_w + rho eta_tt h_w / 2, with eta_w = F a sech^2(k X), F = 2 + e/2 +
    3e^2/4, eta_tt = F c^2 2 a k^2 S (2 - 3 S), S = sech^2(k X) (Eq. 24). Without the
    convective (eta_t/h)^2 the pressure would be lower by rho eta_t^2 / 2."""
    e = 0.3
    sc = _wall_scene(e)
    m = AnalyticModel(sc)
    w = m.wave
    kx = 0.7
    m.t = (sc.wall.x - w.x0 - kx / w.k) / w.c
    f = 2 + e / 2 + 0.75 * e**2
    s2 = 1 / math.cosh(kx) ** 2
    eta = f * w.a * s2
    eta_t = f * w.a * 2 * w.k * w.c * s2 * math.tanh(kx)
    eta_tt = f * w.c**2 * 2 * w.a * w.k**2 * s2 * (2 - 3 * s2)
    hw = sc.wave.depth + eta
    assert _rel(m.wall_eta(), eta) < 1e-12
    p_bed = float(m.wall_pressure(np.array([0.0]))[0])
    assert _rel(p_bed, RHO * G * hw + RHO * eta_tt * hw / 2) < 1e-5
    missing = RHO * eta_t**2 / 2  # what the d/dt(eta_t / h) form alone left out
    assert missing > 1e-3 * p_bed
    assert _rel(p_bed - missing, RHO * G * hw + RHO * eta_tt * hw / 2) > 1e-3
