"""DDA impacts: restitution that does not depend on the time step (issue 13) and Housner's
free rocking (issue 12)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad

from services.dda.testing import box, model, rotated

G = 9.81


def _diamond_bounce(dt: float, restitution: float | None, v0: float = 1.0) -> float:
    """A square standing on a corner (a diagonal vertical, so the contact normal passes
    through the centroid and the impact moves no rotation) hits a fixed base at v0 without
    gravity; returns the rebound velocity over v0 once the contact has opened."""
    dia = np.array([[0.0, 0.01], [0.5, 0.51], [0.0, 1.01], [-0.5, 0.51]])
    m = model([box(-3, -1, 3, 0), dia], [True, False], friction=0.6, dt_max=dt, gravity=0.0,
              restitution=restitution)
    m.vel[1, 1] = -v0
    touched = 0.0
    for _ in range(round(0.3 / dt)):
        m.advance(dt)
        closed = np.any(m.contact_state()["state"] > 0)
        touched += dt if closed else 0.0
        if (touched and not closed) or touched > 0.05:  # rebounded, or stays (plastic)
            break
    assert touched
    return float(m.vel[1, 1] / v0)


@pytest.mark.parametrize("e", [1.0, 0.5, 0.0])
def test_restitution_as_set_at_any_time_step(e):
    """With dda.contact_restitution = e, a point impact at 1 m/s rebounds at e v within 2%
    of v (1e-3 / 1e-4 / 1e-5 s steps, the paper's penalty 2e8 N/m): impacts are stepped
    without numerical damping and the dashpot takes (1 - e^2) of the energy (linear
    spring-dashpot, e = exp(-pi zeta / sqrt(1 - zeta^2)))."""
    for dt in (1e-3, 1e-4, 1e-5):
        r = _diamond_bounce(dt, e)
        assert abs(r - e) < 0.02 * max(e, 1.0) if e == 0.0 else abs(r / e - 1.0) < 0.02, (dt, r)


def test_restitution_of_eq17_depends_on_the_step():
    """Without a restitution set, the impact is stepped by Eq. 17 as the paper states it,
    whose numerical damping takes about exp(-pi omega h / 4): the rebound depends on dt
    (this is what contact_restitution removes)."""
    coarse, fine = _diamond_bounce(1e-3, None), _diamond_bounce(1e-5, None)
    assert coarse < 0.9 < 0.99 < fine


def _rocking(dt: float, penalty: float, restitution: float | None, first_only=False):
    """A slender block (half-width b = 0.2 m, half-height h = 1 m, so alpha = atan(b/h))
    tilted by alpha/2 onto its right corner and released from rest. Returns (time of the
    first impact over the exact rigid-block time, rocking restitution over Housner's
    1 - 1.5 sin^2 alpha). The exact time is the quadrature of the rigid block's energy
    equation, theta'' = -p^2 sin(alpha - theta), p^2 = 3 g / (4 R); the restitution is taken
    from the largest tilt theta1 after the impact, e_r^2 = (cos(alpha - theta1) - cos alpha)
    / (cos(alpha - theta0) - cos alpha) (energy of the rigid block about its new pivot;
    Housner 1963)."""
    b, hh = 0.2, 1.0
    alpha = math.atan(b / hh)
    p2 = 3 * G / (4 * math.hypot(b, hh))
    th0 = 0.5 * alpha
    blk = rotated(box(-b, 0.0, b, 2 * hh), -th0, about=(b, 0.0))
    m = model([box(-3, -1, 3, 0), blk], [True, False], friction=0.8, dt_max=dt,
              penalty=penalty, restitution=restitution)
    t1, _ = quad(lambda th: 1 / math.sqrt(2 * p2 * (math.cos(alpha - th0)
                                                    - math.cos(alpha - th))), 0, th0)
    tilt, times = [], []
    out = 1e-3
    for k in range(round(2.5 * t1 / out)):
        m.advance(out)
        tilt.append(th0 - m.pose()[1, 2])
        times.append((k + 1) * out)
        if first_only and tilt[-1] < 0.0:
            break
    tilt = np.array(tilt)
    i = int(np.argmax(tilt <= 0.0))
    t_hit = times[i - 1] + out * tilt[i - 1] / (tilt[i - 1] - tilt[i])
    if first_only:
        return t_hit / t1, math.nan
    th1 = -tilt[i:].min()
    e_r = math.sqrt((math.cos(alpha - th1) - math.cos(alpha))
                    / (math.cos(alpha - th0) - math.cos(alpha)))
    return t_hit / t1, e_r / (1.0 - 1.5 * math.sin(alpha) ** 2)


@pytest.mark.parametrize("dt", [1e-3, 1e-4])
def test_housner_time_to_first_impact(dt):
    """Free rocking of a slender block (Housner 1963): the time to the first impact is within
    0.5% of the exact rigid-block solution, with the paper's penalty."""
    t_ratio, _ = _rocking(dt, 2e8, None, first_only=True)
    assert abs(t_ratio - 1.0) < 0.005, t_ratio


def test_housner_rocking_restitution():
    """At a stiff penalty (E = 50 GPa, P = 5e10 N/m) and with the plastic corner impact
    Housner assumes (contact_restitution = 0), the time to the first impact is within 0.5% of
    the rigid block's and the rocking restitution within 2% of 1 - 1.5 sin^2(alpha)."""
    t_ratio, e_ratio = _rocking(1e-3, 5e10, 0.0)
    assert abs(t_ratio - 1.0) < 0.005, t_ratio
    assert abs(e_ratio - 1.0) < 0.02, e_ratio
