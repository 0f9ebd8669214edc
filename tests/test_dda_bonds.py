"""DDA bonds (concrete placed between units, paper section 4.3) and contact identity
(issue 13): bonding by proximity in the paper scene, the extended Mohr-Coulomb criterion
with tension cut-off, corner-to-corner joints whatever the time step, point contacts."""

from __future__ import annotations

import math

import numpy as np
import pytest
from shapely.geometry import Polygon

from services.dda.joints import INTACT, SHEAR, TENSION
from services.dda.solver import DdaModel, Params
from services.dda.testing import box, model, rotated
from services.dda.unit import DdaUnit
from services.scene import load_scene
from services.scene.shapes import unit_section

G = 9.81
BONDED = ["contact.cohesion_Pa=2e6", "contact.tensile_strength_Pa=0.7e6"]  # paper Fig. 18(b)


def _expected_joints(scene, distance: float, kinds=("armour",)) -> set[tuple[str, str]]:
    """Independent count: block pairs closer than the bond distance (shapely), at least one
    of them an armour unit and the other a unit or the ground."""
    polys = [Polygon(b.vertices) for b in scene.blocks]
    out = set()
    for i, a in enumerate(scene.blocks):
        for j, b in enumerate(scene.blocks[:i]):
            pair = {a.kind, b.kind}
            if "armour" not in pair or not pair <= {"armour", "mound", "seabed"}:
                continue
            if polys[i].distance(polys[j]) < distance:
                out.add(tuple(sorted((a.name, b.name))))
    return out


PYRAMID = ["armour.layout=pyramid", "mound.shoreward_berm_m=9.0"]  # 3-2-1 rows on a 9 m berm


@pytest.mark.parametrize("layout", ["slope", "pyramid"])
@pytest.mark.parametrize("shape", ["cube", "accropod", "tetrapod"])
def test_paper_scene_bonds_every_unit_joint(shape, layout):
    """With C = 2 MPa and sigma_t = 0.7 MPa (Fig. 18(b)) every unit-unit and unit-ground joint
    of the paper scene is bonded at the start of the run, although the scene places the units
    5 mm above their support and 1 cm apart: the same set as an independent distance count
    (shapely); the caisson is bonded only with 'all'. Slope layout (the paper scenario's):
    every unit is bonded to the ground it lies on. Pyramid: 9 unit-unit and 3 unit-mound."""
    extra = PYRAMID if layout == "pyramid" else []
    sc = load_scene("scenarios/paper-caisson.toml", [f"armour.shape={shape}", *BONDED, *extra])
    assert sc.scenario.armour.layout == layout
    unit = DdaUnit()
    unit.setup(sc)
    unit.step(0.0, 0.01, {"pressure": np.zeros(sc.probes.count)})
    names = [b.name for b in sc.blocks]
    got = {tuple(sorted((names[a], names[b]))) for a, b in unit.model.bonded_joints()}
    want = _expected_joints(sc, sc.scenario.contact.bond_distance_m)
    assert got == want
    units = [b.name for b in sc.blocks if b.kind == "armour"]
    if layout == "pyramid":
        assert len(got) == 12
        assert sum("mound" in j for j in got) == 3
    else:
        on_ground = {n for j in got for n in j if {"mound", "seabed"} & set(j)} - {"mound",
                                                                                  "seabed"}
        assert on_ground == set(units)
    cs = unit.contact_state()
    assert np.all(cs["bond_mode"] == INTACT) and np.all(cs["bond_failed_t"] == -1.0)
    assert np.all(cs["bond_length"] >= sc.scenario.contact.bond_point_length_m - 1e-12)
    assert np.count_nonzero(cs["bond"] >= 0) == cs["bond_blocks"].shape[0]

    every = load_scene("scenarios/paper-caisson.toml",
                       [f"armour.shape={shape}", *BONDED, *extra, "contact.bonded_joints=all"])
    u2 = DdaUnit()
    u2.setup(every)
    u2.step(0.0, 0.01, {"pressure": np.zeros(every.probes.count)})
    got2 = {tuple(sorted((names[a], names[b]))) for a, b in u2.model.bonded_joints()}
    assert got2 == got | {("caisson", "mound"), ("caisson", "unit1")}


def test_bonded_joints_listed_by_name():
    """contact.bonded_joints as a list bonds only the named pairs; an unknown name is refused
    with the key named."""
    from services.scene.errors import ScenarioError

    sc = load_scene("scenarios/paper-caisson.toml",
                    [*BONDED, 'contact.bonded_joints=["unit1/mound", "unit4/unit5"]'])
    unit = DdaUnit()
    unit.setup(sc)
    unit.step(0.0, 0.01, {"pressure": np.zeros(sc.probes.count)})
    names = [b.name for b in sc.blocks]
    got = {tuple(sorted((names[a], names[b]))) for a, b in unit.model.bonded_joints()}
    assert got == {("mound", "unit1"), ("unit4", "unit5")}
    with pytest.raises(ScenarioError, match=r"contact\.bonded_joints\[0\]"):
        load_scene("scenarios/paper-caisson.toml",
                   [*BONDED, 'contact.bonded_joints=["unit9/mound"]'])


def _paper_pushed(cohesion: bool) -> np.ndarray:
    """The paper scene (cubes) settled in still air, then a shoreward push of 80 kN/m on the
    top of units 4 and 6 (beyond what friction and their weight hold: mu W = 56 kN/m for a
    2 m cube) for 1 s; displacement and rotation of every block from the settled pose."""
    sc = load_scene("scenarios/paper-caisson.toml", BONDED if cohesion else [])
    unit = DdaUnit()
    unit.setup(sc)
    m = unit.model
    m.settle(1.0, 0.05)
    zero = {"pressure": np.zeros(sc.probes.count)}
    unit.step(0.0, 0.01, zero)
    settled = m.pose().copy()
    loads = np.zeros_like(m.verts)
    for name in ("unit4", "unit6"):
        b = sc.block_index(name)
        v = m.verts[m.voff[b]:m.voff[b + 1]]
        top = m.voff[b] + np.argsort(v[:, 1])[-2:]
        loads[top] = (40e3, 0.0)
    m.vertex_loads = loads
    for k in range(100):
        unit.step(0.01 * (k + 1), 0.01, zero)
    return unit.model.pose() - settled


def test_paper_scene_cohesion_holds_the_units():
    """Under a strong horizontal load the bonded units (C = 2 MPa, sigma_t = 0.7 MPa) stay
    put while the unbonded ones are pushed off: the units' displacements differ."""
    free = _paper_pushed(False)
    held = _paper_pushed(True)
    sc = load_scene("scenarios/paper-caisson.toml")
    arm = [i for i, b in enumerate(sc.blocks) if b.kind == "armour"]
    assert np.abs(held[arm, :2]).max() < 2e-3
    assert np.abs(free[arm, 0]).max() > 0.05


def _stack(dt: float, width: float, height: float, c=2e5, sig=1e5, mu=0.5):
    """A block bonded corner to corner on a same-width block (resting unbonded, 20 times
    denser, on a fixed base), settled, then a horizontal load F at its top ramped over 1 s to
    1.3 times the expected strength. Returns F at the first bond failure over the expected
    strength, the failure mode, and the model.

    Expected strength (rigid blocks, the two corner contacts of the joint each with half the
    joint length L = width and half the shear): the heel's normal force is
    N = W/2 - F h / L; tension failure at N = -sigma_t L / 2, i.e. F_t = (sigma_t L + W) L /
    (2 h); shear failure at F/2 = c L/2 + mu N (extended Mohr-Coulomb, N < 0 in tension),
    i.e. F_s = (c L + mu W) / (1 + 2 mu h / L)."""
    polys = [box(-3, -1.0, 3, 0.0), box(-width / 2, 0.0, width / 2, height),
             box(-width / 2, height, width / 2, 2 * height)]
    bondable = np.zeros((3, 3), bool)
    bondable[1, 2] = bondable[2, 1] = True
    m = DdaModel(polys, [True, False, False], np.array([2400.0, 48000.0, 2400.0]),
                 np.full(3, 50e9), np.full(3, 0.3),
                 Params(friction=mu, cohesion=c, tensile=sig, dt_max=dt), bondable=bondable)
    w = 2400 * width * height * G
    f_t = (sig * width + w) * width / (2 * height)
    f_s = (c * width + mu * w) / (1 + 2 * mu * height / width)
    strength = min(f_t, f_s)
    m.settle(0.5, 0.01)
    m.advance(0.05)
    assert m.bond_blocks.shape[0] == 2  # the two corners of the joint
    top = m.voff[2] + np.array([2, 3])
    n = round(1.0 / dt)
    for k in range(n):
        f = 1.3 * strength * (k + 1) / n
        loads = np.zeros_like(m.verts)
        loads[top] = (f / 2, 0.0)
        m.vertex_loads = loads
        m.advance(dt)
        if np.any(m.bond_mode != INTACT):
            return f / strength, ("tension" if f_t < f_s else "shear"), m
    raise AssertionError("no bond failed")


@pytest.mark.parametrize("dt", [1e-3, 5e-4, 1e-4])
@pytest.mark.parametrize("shape", ["tall", "wide"])
def test_bonded_corner_joint_strength_independent_of_dt(shape, dt):
    """A bonded block on a block of the same width (the joint's two contacts are corner to
    corner, so the geometry may pick either vertex-edge candidate from step to step) under a
    load at its top holds to within 2% of the analytic strength (see _stack) at dt = 1e-3,
    5e-4 and 1e-4: in tension at the heel for a 1 x 1 m block, in shear under tension
    (extended Mohr-Coulomb) for a 2 x 0.5 m slab."""
    width, height = (1.0, 1.0) if shape == "tall" else (2.0, 0.5)
    ratio, mode, m = _stack(dt, width, height)
    assert abs(ratio - 1.0) < 0.02, ratio
    broke = m.bond_mode[m.bond_mode != INTACT]
    assert np.all(broke == (TENSION if mode == "tension" else SHEAR))
    assert np.all(m.bond_failed_t[m.bond_mode != INTACT] > 0.0)
    if shape == "tall":
        assert m.stats["transfers"] > 0  # the corner contacts did switch candidates


@pytest.mark.parametrize("frac", [0.0, 0.5, 0.9])
def test_shear_strength_under_held_pull(frac):
    """Extended Mohr-Coulomb: a joint (L = 1 m, c = 2e5 Pa, sigma_t = 1e5 Pa, tan phi = 0.5)
    held in tension by a pull sigma = frac sigma_t fails in shear at c L - |sigma| L tan(phi),
    within 1% (no gravity; the pull and the shear act without a moment)."""
    c, sig, mu = 2e5, 1e5, 0.5
    dt = 1e-3
    m = model([box(-3, -1, 3, 0), box(-0.5, 0, 0.5, 0.5)], [True, False], friction=mu,
              cohesion=c, tensile=sig, dt_max=dt, gravity=0.0)
    vb = m.voff[1]
    pull = frac * sig * 1.0
    for k in range(300):
        f = pull * min(1.0, (k + 1) / 240)
        loads = np.zeros_like(m.verts)
        loads[vb + 2] = loads[vb + 3] = (0.0, f / 2)
        m.vertex_loads = loads
        m.advance(dt)
    expected = c * 1.0 - pull * mu
    for k in range(1000):
        f = 1.2 * expected * (k + 1) / 1000
        loads = np.zeros_like(m.verts)
        loads[vb + 2] = loads[vb + 3] = (0.0, pull / 2)
        loads[vb + 0] = loads[vb + 1] = (f / 2, 0.0)
        m.vertex_loads = loads
        m.advance(dt)
        if np.any(m.bond_mode != INTACT):
            break
    assert abs(f / expected - 1.0) < 0.01, f / expected
    assert SHEAR in m.bond_mode


@pytest.mark.parametrize("load", ["pull", "shear"])
def test_tetrapod_tip_bond_carries_stated_strength(load):
    """A tetrapod leg tip 5 mm above a face (a point contact: neither adjacent edge lies on
    the face) is bonded over contact.bond_point_length_m (0.1 m), so it carries
    sigma_t x 0.1 m in tension and C x 0.1 m in shear (paper values), within 1%; the load acts
    at the tip (no moment)."""
    c, sig = 2e6, 0.7e6
    v = unit_section("tetrapod", 2.0)
    tip = 6  # the outer corner of a side leg
    v = rotated(v, math.radians(-109.9), about=v[tip])
    v = v - v[tip] + np.array([0.0, 0.005])
    assert np.argmin(v[:, 1]) == tip
    dt = 1e-3
    m = model([box(-3, -1, 3, 0), v], [True, False], friction=0.6, cohesion=c, tensile=sig,
              dt_max=dt, gravity=0.0, bond_min_length=0.1)
    m.advance(dt)
    assert m.bond_length.tolist() == [0.1]
    assert m.bond_gap[0] == pytest.approx(0.005, abs=1e-9)
    expected = (sig if load == "pull" else c) * 0.1
    vt = m.voff[1] + tip
    for k in range(1000):
        f = 1.2 * expected * (k + 1) / 1000
        loads = np.zeros_like(m.verts)
        loads[vt] = (0.0, f) if load == "pull" else (f, 0.0)
        m.vertex_loads = loads
        m.advance(dt)
        if m.bond_mode[0] != INTACT:
            break
    assert abs(f / expected - 1.0) < 0.01, f / expected
    assert m.bond_mode[0] == (TENSION if load == "pull" else SHEAR)


def test_bonds_made_after_settling_and_logged():
    """Bonds are made at the first dynamic sub-step after a static relaxation (not during
    it), at the relaxed gaps; the contact state logs each bond's blocks, length, time made,
    failure time and mode; a broken bond stays broken (friction only afterwards)."""
    c, sig, mu = 2e5, 1e5, 0.5
    m = model([box(-3, -1, 3, 0), box(-0.5, 0.004, 0.5, 0.504)], [True, False], friction=mu,
              cohesion=c, tensile=sig, dt_max=1e-3)
    m.settle(0.3, 0.01)
    assert m.bond_blocks.shape[0] == 0 and m.bond_pending
    m.advance(0.01)
    assert m.bond_blocks.shape[0] == 2 and not m.bond_pending
    assert np.all(m.bond_gap == 0.0)  # it had settled onto the base
    cs = m.contact_state()
    for key in ("bond", "bond_blocks", "bond_points", "bond_length", "bond_made_t",
                "bond_failed_t", "bond_mode"):
        assert isinstance(cs[key], np.ndarray)
    assert cs["bond_blocks"].tolist() == [[0, 1], [0, 1]]
    vb = m.voff[1]
    loads = np.zeros_like(m.verts)
    loads[vb + 2] = loads[vb + 3] = (0.0, 1e5)  # 2 sigma_t L + W: pulled off
    m.vertex_loads = loads
    m.advance(0.2)
    assert np.all(m.bond_mode == TENSION)
    assert np.all((m.bond_failed_t > 0.01) & (m.bond_failed_t < 0.03))
    m.vertex_loads = np.zeros_like(m.verts)
    m.advance(1.0)  # falls back onto the base: no bond is made again
    assert np.all(m.contact_state()["bond"] < 0)
    assert m.bond_blocks.shape[0] == 2


def test_bonds_logged_on_contacts_channel_and_summary(tmp_path):
    """A coupled run of the bonded paper scene logs each contact's bond and the bonds made on
    /dda/contacts (valid against the channel's schema, through the background MCAP writer) and
    lists the bonded joints in the summary."""
    from orchestrator.cli import main
    from orchestrator.testing import check_run_log

    out = tmp_path / "run"
    assert main(["run", "scenarios/paper-caisson.toml", "--fluid", "sgn", "--out",
                 str(out), "--set", "coupling.duration_s=0.05",
                 "--set", "fluid.proceed_outside_validity=true", *(
                     a for kv in BONDED for a in ("--set", kv))]) == 0
    check_run_log(out / "run.mcap")
    import json

    summary = json.loads((out / "summary.json").read_text())
    b = summary["bonds"]
    sc = load_scene("scenarios/paper-caisson.toml", BONDED)
    want = {"/".join(j) for j in _expected_joints(sc, sc.scenario.contact.bond_distance_m)}
    assert set(b["joints"]) == want and b["intact"] == b["bonds"] and b["failed"] == []
    assert "unit4/unit5" in b["joints"] and "mound/unit1" in b["joints"]
    from orchestrator.readback import read_run

    last = read_run(out / "run.mcap").contacts[-1]
    assert len(last["bond"]) == len(last["state"])
    assert len(last["bonds"]["blocks"]) == b["bonds"]
    assert all(t == -1.0 for t in last["bonds"]["failed_t"])
