"""DDA contact validation: resting stack, cohesion and tension cut-off, concave units
(issue 3, tests 4, 5 and 7)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from shapely.geometry import Point, Polygon

from services.dda.solver import LOCK, OPEN, SLIDE
from services.dda.testing import box, model
from services.scene.shapes import unit_section

G = 9.81


def test_stack_of_five_at_rest():
    """Five blocks stacked on a fixed base (Shi 1992's static-stability check): after the
    penalty springs have taken the weight, drift < 1e-4 m over 10 s and no open-close
    chatter (no contact changes state once settled). The stacked corners meet corner to
    corner: each vertex-vertex pair gives exactly one vertex-edge contact (Shi's entrance
    rule), two per joint."""
    base = box(-3.0, -1.0, 3.0, 0.0)
    blocks = [box(-0.5, 0.5 * k, 0.5, 0.5 * (k + 1)) for k in range(5)]
    m = model([base, *blocks], [True] + [False] * 5, friction=0.6, dt_max=1e-3)
    m.advance(1.0)
    p1 = m.pose().copy()
    st1 = m.contact_state()["state"].copy()
    changes = m.stats["state_changes"]
    m.advance(9.0)
    p10 = m.pose()
    assert np.abs(p10[1:, 0]).max() < 1e-4  # no sideways drift from the start
    assert np.abs(p10[1:, :2] - p1[1:, :2]).max() < 1e-4
    assert np.abs(p10[1:, 2]).max() < 1e-6
    assert m.stats["state_changes"] == changes  # no chatter after settling
    assert np.array_equal(m.contact_state()["state"], st1)
    assert np.all(st1 == LOCK)
    # each joint carries the weight above it: N = k m g per joint (two contacts)
    cs = m.contact_state()
    w = 2400 * 0.5 * G
    for k in range(5):
        sel = (cs["blocks"][:, 0] == k + 1) & (cs["blocks"][:, 1] == k) | (
            (cs["blocks"][:, 0] == k) & (cs["blocks"][:, 1] == k + 1))
        assert cs["normal_force"][sel].sum() == pytest.approx((5 - k) * w, rel=1e-3)
        assert sel.sum() == 2


def _bonded(load: str, factor: float):
    """Block (L = 1 m joint) bonded to a fixed base: c = 2e5 Pa, sigma_t = 1e5 Pa,
    phi = atan 0.5. Load ramped over 0.6 s to `factor` times the joint strength, then held."""
    c, sig, mu = 2e5, 1e5, 0.5
    base = box(-3.0, -1.0, 3.0, 0.0)
    blk = box(-0.5, 0.0, 0.5, 0.5)
    g = 0.0 if load == "pull" else G
    m = model([base, blk], [True, False], friction=mu, cohesion=c, tensile=sig, dt_max=1e-3,
              gravity=g)
    m.advance(0.2)
    weight = 2400 * 0.5 * g
    strength = sig * 1.0 if load == "pull" else c * 1.0 + mu * weight
    vb = m.voff[1]  # vertices of the block: 0, 1 bottom; 2, 3 top
    for k in range(800):
        f = factor * strength * min(1.0, (k + 1) / 600)
        loads = np.zeros_like(m.verts)
        if load == "pull":
            loads[vb + 2] = loads[vb + 3] = (0.0, f / 2)  # vertical pull, no moment
        else:
            loads[vb + 0] = loads[vb + 1] = (f / 2, 0.0)  # shear along the joint
        m.vertex_loads = loads
        m.advance(1e-3)
    return m


@pytest.mark.parametrize("load", ["pull", "shear"])
def test_cohesion_and_tension_cutoff(load):
    """Mohr-Coulomb with tension cut-off (Shi 1992; paper section 4.3): a bonded joint of
    length L holds a pull up to sigma_t L and a shear up to c L + N tan(phi), and lets go
    beyond (the bond breaks: open under the pull, sliding under the shear)."""
    held = _bonded(load, 0.95)
    assert np.abs(held.pose()[1, :2]).max() < 1e-3
    assert np.all(held.contact_state()["state"] == LOCK)
    broke = _bonded(load, 1.05)
    d = broke.pose()[1]
    st = broke.contact_state()["state"]
    if load == "pull":
        assert d[1] > 1e-2
        assert np.all(st == OPEN)
    else:
        assert d[0] > 1e-2
        assert np.all(st == SLIDE)
    assert np.all(broke.hbond < 0) and np.all(broke.bond_mode > 0)


@pytest.mark.parametrize("shape", ["accropod", "tetrapod"])
def test_concave_unit_comes_to_rest(shape):
    """A concave armour section (services.scene.shapes, paper Fig. 15) dropped from 5 cm onto
    a fixed block comes to rest: penetration below 1e-3 of its size and no vertex of either
    block deeper than that inside the other (penalty contact, Eq. 21)."""
    h = 2.0
    v = unit_section(shape, h) + np.array([0.0, 0.05])
    base = box(-4.0, -1.0, 4.0, 0.0)
    m = model([base, v], [True, False], friction=0.6, dt_max=1e-3)
    m.advance(3.0)
    assert np.abs(m.vel[1, :3]).max() < 1e-3  # at rest
    assert m.pose()[1, 1] < -0.04  # it did fall onto the base
    size = h
    cs = m.contact_state()
    closed = cs["state"] != OPEN
    assert closed.sum() >= 2
    pen = np.maximum(0.0, -np.asarray(m.last["gap"]))
    assert pen.max() < 1e-3 * size
    verts = m.vertices()
    polys = [Polygon(p) for p in verts]
    for a, b in ((0, 1), (1, 0)):
        inner = polys[b].buffer(-1e-3 * size)
        assert not any(inner.contains(Point(p)) for p in verts[a])
    # resting on its lowest points: it stands on the base, not sunk into it
    assert verts[1][:, 1].min() > -1e-3 * size
    assert math.isfinite(float(m.pose()[1, 2]))
