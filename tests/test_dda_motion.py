"""DDA validation against analytic rigid-body results (issue 3, tests 1-3)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from services.dda.solver import OPEN, SLIDE
from services.dda.testing import box, model, rotated

G = 9.81


def _incline(theta_deg: float, phi_deg: float, dt: float = 1e-3, split: bool = False):
    th = math.radians(theta_deg)
    if split:  # the slope made of two collinear edges: the block slides across the joint
        base = rotated(np.array([[-6, -1], [6, -1], [6, 0], [0, 0], [-6, 0]], float), th)
        blk = rotated(box(0.3, 0.0, 1.3, 1.0), th)
    else:
        base = rotated(box(-6.0, -1.0, 6.0, 0.0), th)
        blk = rotated(box(-0.5, 0.0, 0.5, 1.0), th)
    return model([base, blk], [True, False], friction=math.tan(math.radians(phi_deg)),
                 dt_max=dt), th


@pytest.mark.parametrize("split", [False, True])
def test_incline_sliding_distance(split):
    """Block on an incline, phi < theta: s(t) = 1/2 g (sin th - tan phi cos th) t^2
    (Coulomb friction, rigid block; ntdda meets it within 0.3% at dt = 1e-3). Within 1% at 1 s,
    also when the slope is two edges and the block's contacts pass from one to the next."""
    m, th = _incline(30.0, 20.0, split=split)
    m.advance(1.0)
    s = float(np.linalg.norm(m.pose()[1, :2]))
    exact = 0.5 * G * (math.sin(th) - math.tan(math.radians(20.0)) * math.cos(th))
    assert abs(s / exact - 1.0) < 0.01, (s, exact)
    # it slides down the slope, not off it
    d = m.pose()[1, :2] / s
    assert d @ np.array([-math.cos(th), -math.sin(th)]) > 0.999


def test_incline_sticking():
    """Block on an incline, phi > theta (tan 35 > tan 30): static friction holds it;
    the block moves less than 1 mm in 2 s (only the elastic shear spring deflection)."""
    m, _ = _incline(30.0, 35.0)
    m.advance(2.0)
    assert float(np.linalg.norm(m.pose()[1, :2])) < 1e-3


def test_free_flight_is_ballistic():
    """No contact: the centroid follows x0 + v t, y0 + w t - g t^2/2 exactly and the block
    spins at a constant rate (Newmark beta1 = 1/2, beta2 = 1 is exact for constant
    acceleration; Eq. 17-18). Relative error below 1e-9 after 1 s."""
    tri = np.array([[0.0, 0.0], [1.2, 0.1], [0.3, 0.9]])
    m = model([tri], [False], dt_max=1e-3)
    m.vel[0, :3] = [1.5, 4.0, 0.7]
    c0 = m.cen.copy()
    m.advance(1.0)
    t = 1.0
    exact = np.array([1.5 * t, 4.0 * t - 0.5 * G * t * t, 0.7 * t])
    pose = m.pose()[0]
    assert np.allclose(m.cen[0] - c0[0], exact[:2], rtol=1e-9, atol=0)
    assert abs(pose[2] / exact[2] - 1.0) < 1e-9
    assert np.allclose(pose[:2], exact[:2], rtol=1e-9, atol=0)


def _shaken(width: float, height: float, mu: float, rate: float, t_end: float, onset):
    """Block on a level table whose acceleration ramps as a = rate (t - 0.3) after 0.3 s of
    settling. The table frame is used: the block feels the body force -m a (d'Alembert,
    exact for a rigidly translating table). Returns the table acceleration at `onset`."""
    base = box(-5.0, -1.0, 5.0, 0.0)
    blk = box(-width / 2, 0.0, width / 2, height)
    m = model([base, blk], [True, False], friction=mu, dt_max=1e-3)
    dt = 1e-3
    n = round(t_end / dt)
    for k in range(n):
        t = (k + 1) * dt
        a = rate * max(t - 0.3, 0.0)
        m.body_accel = np.array([-a, -G])
        m.advance(dt)
        if t > 0.3 and onset(m):
            return a
    return math.nan


def test_shaking_table_sliding_onset():
    """A wide block (b/h = 2 > mu) on a table shaken horizontally starts to slide when the
    table acceleration passes g tan(phi) (Coulomb). Within 2%."""
    mu = 0.3

    def sliding(m):
        st = m.contact_state()["state"]
        return st.size > 0 and np.all(st == SLIDE)

    a = _shaken(1.0, 0.5, mu, 2.0, 2.5, sliding)
    assert abs(a / (G * mu) - 1.0) < 0.02, a


def test_rocking_onset_housner():
    """A slender block (half-width b, half-height h, b/h = 0.2 < mu) on a shaken table
    starts to rock (one corner lifts) when the acceleration passes g b/h (Housner 1963).
    Within 3%."""

    def lifted(m):
        st = m.contact_state()["state"]
        return st.size > 0 and np.any(st == OPEN)

    a = _shaken(0.2, 1.0, 0.8, 1.0, 2.6, lifted)
    assert abs(a / (G * 0.2) - 1.0) < 0.03, a


@pytest.mark.parametrize("angle", [0.0, 0.3])
def test_block_at_rest_keeps_still(angle):
    """A block resting on a fixed base (level or tilted base, phi above the tilt) does not
    creep: after the elastic shear spring has taken the load (m g sin a / Ks, Eq. 21),
    the block stays put (less than 1e-7 m between 0.5 s and 1.5 s)."""
    base = rotated(box(-5.0, -1.0, 5.0, 0.0), angle)
    blk = rotated(box(-0.5, 0.0, 0.5, 0.5), angle)
    m = model([base, blk], [True, False], friction=math.tan(angle) + 0.5, dt_max=1e-3)

    def along():
        d = m.pose()[1]
        return d[0] * math.cos(angle) + d[1] * math.sin(angle)

    m.advance(0.5)
    a0 = along()
    m.advance(1.0)
    elastic = 2400 * 0.5 * G * math.sin(angle) / (m.p.penalty * m.p.shear_ratio)
    assert abs(a0) < 2.5 * elastic + 1e-9
    assert abs(along() - a0) < 1e-7


def test_step_control_cuts_and_grows_back():
    """Shi's step control: a block moving at 3 m/s would move more than
    max_displacement_ratio * size (1 mm here) in a 1 ms step, so the step is cut below
    1 mm / (3 m/s); once the block is slow the step grows back to the largest. advance(T)
    lands exactly on T whatever the sub-steps. Hitting the base at 3 m/s, the vertices stay
    within the penalty estimate v sqrt(m / 2P) of the surface (no tunnelling)."""
    base = box(-5.0, -1.0, 5.0, 0.0)
    blk = box(-0.5, 0.2, 0.5, 1.2)
    m = model([base, blk], [True, False], friction=0.6, dt_max=1e-3, max_disp_ratio=0.001,
              gravity=0.0)
    m.vel[1, 1] = -3.0
    m.advance(0.0123)
    assert m.stats["cuts"] > 0
    assert m.t == 0.0123
    assert 3.0 * m.h <= 1e-3 * (1 + 1e-9)
    m.vel[1] = 0.0
    m.advance(0.1)
    assert m.h == 1e-3
    assert abs(m.t - 0.1123) < 1e-15
    m.vel[1, 1] = -3.0
    pen_max = 3.0 * math.sqrt(2400.0 / (2 * m.p.penalty))
    assert pen_max < m.rng  # the case is inside the penalty method's range
    lowest = np.inf
    for _ in range(300):
        m.advance(1e-3)
        lowest = min(lowest, m.verts[m.voff[1]:, 1].min())
    assert -1.2 * pen_max < lowest < 0.0


@pytest.mark.parametrize("dt", [1e-3, 1e-4])
def test_rectangular_force_pulse_sliding_distance(dt):
    """A block on a level base pushed by a horizontal force P0 = 2 R0 for tau = 0.5 s
    (R0 = mu m g the Coulomb resistance; the push acts at the joint, no moment) slides
    s = (P0 - R0) tau^2 P0 / (2 m R0): accelerating at (P0 - R0)/m, then stopping under R0.
    Within 1e-3 of s. The static-friction spring stretches before the block slips, which
    adds momentum of about R0 / omega_s (omega_s = sqrt(2 Ks / m)); at a stiff penalty
    (P = E = 5e10 N/m) it is below 1e-4 of s (at the paper's 2e8, +0.25%)."""
    mu, tau = 0.5, 0.5
    m = model([box(-3, -1, 20, 0), box(-0.5, 0, 0.5, 0.5)], [True, False], friction=mu,
              dt_max=dt, penalty=5e10)
    mass = 2400 * 0.5
    r0 = mu * mass * G
    p0 = 2.0 * r0
    m.settle(0.5, 0.01)
    m.advance(0.01)
    x0 = m.pose()[1, 0]
    vb = m.voff[1]
    loads = np.zeros_like(m.verts)
    loads[vb + 0] = loads[vb + 1] = (p0 / 2, 0.0)
    m.vertex_loads = loads
    m.advance(tau)
    m.vertex_loads = np.zeros_like(m.verts)
    v = (p0 - r0) * tau / mass
    m.advance(1.2 * v / (mu * G) + 0.1)
    s = m.pose()[1, 0] - x0
    exact = (p0 - r0) * tau**2 * p0 / (2 * mass * r0)
    assert abs(s / exact - 1.0) < 1e-3, s / exact - 1.0
    assert abs(m.vel[1, 0]) < 1e-3  # it has stopped


def test_too_soft_penalty_fails_clearly(capsys):
    """A penalty far too soft for the caisson (3e7 N/m: it would sink 61 mm on two corner
    springs and, below about 6e7 N/m, fall through the mound) stops the run: `cosim dda`
    exits non-zero naming the caisson and the mound, and a coupled `cosim run` fails the
    same way; the message says which penalty would do."""
    from orchestrator.cli import main

    assert main(["dda", "scenarios/paper-caisson.toml", "--duration", "2",
                 "--set", "dda.penalty_N_per_m=3e7"]) == 1
    err = capsys.readouterr().err
    assert "caisson" in err and "mound" in err and "penalty" in err
    assert "needs at least" in err  # the penalty that would do


def test_too_soft_penalty_fails_the_coupled_run(tmp_path, capsys):
    """`cosim run` with the too-soft penalty exits non-zero with the blocks named."""
    from orchestrator.cli import main

    code = main(["run", "scenarios/paper-caisson.toml", "--fluid", "sgn", "--out",
                 str(tmp_path / "run"), "--no-progress", "--set", "coupling.duration_s=1",
                 "--set", "fluid.proceed_outside_validity=true",
                 "--set", "dda.penalty_N_per_m=3e7"])
    err = capsys.readouterr().err
    assert code != 0
    assert "caisson" in err and "mound" in err


def test_penalty_warning_threshold():
    """The scenario's penalty warning: W / (2 P) over 1 mm for the heaviest movable block
    warns and names the penalty that keeps it at 1 mm; a stiffer penalty does not warn."""
    from services.scene import load_scene
    from services.scene.settings_dda import penalty_warning

    sc = load_scene("scenarios/paper-caisson.toml")
    c = sc.blocks[sc.block_index("caisson")]
    need = c.mass * sc.water.gravity / 2e-3
    warn = penalty_warning(2e8, sc.blocks, sc.water.gravity)
    assert warn and "caisson" in warn and f"{need:.2g}" in warn
    assert penalty_warning(1.01 * need, sc.blocks, sc.water.gravity) is None


def test_rest_before_the_wave():
    """With the default settling (dda.settle_s = 1 s of static relaxation at set-up under
    gravity and still water), the paper scene's caisson is at rest from the first window:
    over 5 s of still water it moves less than 1e-5 m (without settling it bounces on its
    contact springs by millimetres, and the units drop their 5 mm)."""
    from services.dda.loads import hydrostatic_pressure
    from services.dda.unit import DdaUnit
    from services.scene import load_scene

    def run(overrides):
        sc = load_scene("scenarios/paper-caisson.toml", overrides)
        u = DdaUnit()
        u.setup(sc)
        w = sc.water
        c = sc.block_index("caisson")
        ys = []
        for k in range(500):
            p = hydrostatic_pressure(u.probe_points(), w.still_level, w.density, w.gravity)
            ys.append(u.step(0.01 * k, 0.01, {"pressure": p})["pose"][c, 1])
        return np.array(ys)

    settled = run([])
    assert np.ptp(settled) < 1e-5
    raw = run(["dda.settle_s=0"])
    assert np.ptp(raw) > 1e-3
