"""DDA unit: polygon integrals, Eq. 22-23 vertex forces, the Unit contract and save/restore
(issue 3, tests 6 and 8)."""

from __future__ import annotations

import numpy as np
import pytest
from shapely.geometry import Polygon

from services.dda.blocks import mass_matrices
from services.dda.geometry import polygon_moments
from services.dda.loads import (
    ProbeLoad,
    hydrostatic_pressure,
    nodal_forces,
    probe_vertex_forces,
)
from services.dda.testing import box, scene
from services.dda.unit import DdaUnit
from services.protocol.unit import Unit
from services.scene import load_scene
from services.scene.shapes import unit_section


def _cross(r, f):
    return r[..., 0] * f[..., 1] - r[..., 1] * f[..., 0]


@pytest.mark.parametrize("shape", ["cube", "accropod", "tetrapod"])
def test_polygon_moments_exact(shape):
    """Area, centroid and second moments by Green's theorem equal a independent exact
    integration (triangle fan from the origin, each triangle by its vertex formula)."""
    v = unit_section(shape, 2.0) + np.array([3.0, 1.0])
    mom = polygon_moments(v)
    poly = Polygon(v)
    assert mom[0] == pytest.approx(poly.area, rel=1e-12)
    assert mom[1:3] == pytest.approx(np.array(poly.centroid.coords[0]), rel=1e-12)
    # triangle fan about the centroid: int x^2 over a triangle with one vertex at the origin
    # is A/6 (x1^2 + x1 x2 + x2^2)
    c = mom[1:3]
    sxx = syy = sxy = 0.0
    for i in range(len(v)):
        p, q = v[i] - c, v[(i + 1) % len(v)] - c
        a = 0.5 * (p[0] * q[1] - q[0] * p[1])
        sxx += a / 6 * (p[0] ** 2 + p[0] * q[0] + q[0] ** 2)
        syy += a / 6 * (p[1] ** 2 + p[1] * q[1] + q[1] ** 2)
        sxy += a / 12 * (2 * p[0] * p[1] + p[0] * q[1] + q[0] * p[1] + 2 * q[0] * q[1])
    assert mom[3:] == pytest.approx(np.array([sxx, syy, sxy]), rel=1e-10)
    # a rectangle's mass matrix: rotational inertia rho A (w^2 + h^2) / 12
    r = polygon_moments(box(0.0, 0.0, 2.0, 1.0))
    m = mass_matrices(r[None, :], np.array([2400.0]))[0]
    assert m[2, 2] == pytest.approx(2400 * 2.0 * (4.0 + 1.0) / 12, rel=1e-12)
    assert np.allclose(m, m.T)


def _paper():
    return load_scene("scenarios/paper-caisson.toml")


def test_eq23_vertex_forces_carry_force_and_moment():
    """Eq. 22-23: the vertex forces carry exactly the total force and the moment about any
    point of the nodal forces f_i = p_i d/2 (to 1e-12 relative)."""
    sc = _paper()
    rng = np.random.default_rng(3)
    p = rng.uniform(-2e4, 2e5, sc.probes.count)
    verts = [b.vertices for b in sc.blocks]
    pts, f = nodal_forces(verts, sc.probes, p)
    vf = probe_vertex_forces(verts, sc.probes, p)
    # the solver's flat form gives the same vertex forces
    voff = np.concatenate([[0], np.cumsum([len(v) for v in verts])])
    flat = ProbeLoad(sc.probes, voff).vertex_forces(np.vstack(verts), p)
    assert np.abs(flat - np.vstack(vf)).max() <= 1e-12 * np.abs(f).sum()
    for bi in np.unique(sc.probes.block):
        sel = sc.probes.block == bi
        total = f[sel].sum(axis=0)
        got = vf[bi].sum(axis=0)
        scale = np.abs(f[sel]).sum()
        assert np.abs(got - total).max() <= 1e-12 * scale
        for o in (np.zeros(2), np.array([123.4, -56.7]), sc.blocks[bi].centroid):
            m_nodal = _cross(pts[sel] - o, f[sel]).sum()
            m_vert = _cross(verts[bi] - o, vf[bi]).sum()
            lever = np.abs(pts[sel] - o).max()
            assert abs(m_vert - m_nodal) <= 1e-12 * scale * lever


def test_eq22_linear_pressure_integrates_exactly():
    """For a pressure varying linearly along each edge, sum f_i (trapezoidal, Eq. 22) is the
    exact integral of p over the edge: the hydrostatic force on a submerged block equals
    rho g V (Archimedes) with a zero net horizontal force."""
    v = box(1.0, 1.0, 3.0, 2.5)
    sc = scene([box(0, -1, 10, 0), v], [True, False], probe_spacing=0.3, still_level=6.0)
    p = hydrostatic_pressure(sc.probes.points, 6.0, 1025.0, 9.81)
    vf = probe_vertex_forces([b.vertices for b in sc.blocks], sc.probes, p)
    total = vf[1].sum(axis=0)
    buoy = 1025.0 * 9.81 * 2.0 * 1.5
    assert abs(total[0]) <= 1e-12 * buoy
    assert total[1] == pytest.approx(buoy, rel=1e-12)


def test_unit_ports_and_pose():
    """setup/step follow the Unit contract: ports, pose rows for all blocks, fixed rows zero."""
    sc = _paper()
    u = DdaUnit()
    assert isinstance(u, Unit)
    ports = u.setup(sc)
    assert ports.inputs[0].name == "pressure" and ports.inputs[0].shape == (sc.probes.count,)
    assert ports.outputs[0].name == "pose" and ports.outputs[0].shape == (sc.n_blocks, 3)
    out = u.step(0.0, 0.05, {"pressure": np.zeros(sc.probes.count)})
    pose = out["pose"]
    assert pose.shape == (sc.n_blocks, 3)
    fixed = np.array([b.fixed for b in sc.blocks])
    assert np.all(pose[fixed] == 0.0)
    assert np.all(pose[~fixed, 1] < 0.0)  # everything movable settles onto its support
    cs = u.contact_state()
    assert {"points", "blocks", "normal_force", "shear_force", "state", "bond"} <= set(cs)
    assert all(isinstance(v, np.ndarray) for v in cs.values())
    assert cs["points"].shape == (cs["state"].size, 2)
    assert len(u.vertices()) == sc.n_blocks
    u.close()


def test_save_restore_bit_for_bit():
    """save/restore capture the whole state: 100 steps, save, 100 steps, restore, 100 steps
    gives identical poses (and contact states)."""
    sc = _paper()
    u = DdaUnit()
    u.setup(sc)
    w = sc.water
    rng = np.random.default_rng(7)
    base_p = hydrostatic_pressure(sc.probes.points, w.still_level, w.density, w.gravity)
    t, dt = 0.0, 2e-3
    for _ in range(100):
        u.step(t, dt, {"pressure": base_p})
        t += dt
    blob = u.save()
    t_saved = t
    drive = [base_p * (1 + 0.2 * rng.standard_normal()) for _ in range(100)]
    first = []
    for k in range(100):
        first.append(u.step(t, dt, {"pressure": drive[k]})["pose"].copy())
        t += dt
    cs1 = u.contact_state()
    u.restore(blob)
    t = t_saved
    for k in range(100):
        pose = u.step(t, dt, {"pressure": drive[k]})["pose"]
        assert np.array_equal(pose, first[k])
        t += dt
    cs2 = u.contact_state()
    for key in cs1:
        assert np.array_equal(cs1[key], cs2[key])
    assert np.any(first[-1] != first[0])  # the drive did move something


def test_cli_settles_paper_scene(capsys):
    """`cosim dda` runs the solid alone under gravity and static water and prints a table."""
    from orchestrator.cli import main

    assert main(["dda", "scenarios/paper-caisson.toml", "--duration", "0.2"]) == 0
    out = capsys.readouterr().out
    assert "caisson" in out and "unit6" in out
    assert main(["dda", "scenarios/paper-caisson.toml", "--duration", "-1"]) == 2


@pytest.mark.parametrize("sliding", [0, 3])
def test_solver_paths_match_a_sparse_lu(sliding):
    """Every linear solver of the kernel solves Eq. 20 of a 30-brick wall (locked and sliding
    contacts; sliding friction is a load, so the matrix is symmetric positive definite) as
    scipy's sparse LU does, to 1e-9 relative: the direct block-profile LDL^T of small models,
    conjugate gradients under the profile LDL^T of this matrix and of an earlier one (a
    stale preconditioner, as reused from step to step), and the block-Jacobi CG of large
    models."""
    from services.dda import kernel
    from services.dda.assembly import assemble_bsr, solve_direct
    from services.dda.profile_lu import jacobi_factor, ldl_factor, lu_solve, pcg_lu
    from services.dda.testing import linear_system, model

    bricks = [box(c + 0.5 * (r % 2), 0.5 * r, c + 1 + 0.5 * (r % 2), 0.5 * (r + 1))
              for r in range(5) for c in range(6)]
    m = model([box(-2, -1, 9, 0), *bricks], [True] + [False] * 30, friction=0.4, dt_max=1e-3)
    m.advance(0.05)
    kd, gn, gs, ann, ass, asn, bv, be, midx, rhs = linear_system(m, 1e-3, sliding)
    ref = solve_direct(kd, gn, gs, ann, ass, 0.0 * asn, bv, be, midx, rhs)
    scale = np.abs(ref).max()
    x0 = np.zeros_like(ref)
    no_fac = (np.zeros(0, np.int64),) * 4 + (np.zeros(0),) * 2 + (np.zeros(1),)
    for dense_limit, n_direct in ((10**6, 10**6), (0, 10**6), (0, 0)):
        pi = np.zeros(kernel.N_PI, np.int64)
        pi[kernel.I_DENSE_LIMIT] = dense_limit
        pi[kernel.I_N_DIRECT] = n_direct
        pi[kernel.I_MAXKRYLOV] = kernel.MAX_KRYLOV
        stats = np.zeros(len(kernel.STAT_NAMES), np.int64)
        x, _fac, _ok = kernel._solve(kd, gn, gs, ann, ass, bv, be, midx, rhs, x0, pi, stats,
                                     no_fac, False)
        assert np.abs(x - ref).max() <= 1e-9 * scale, (dense_limit, n_direct)
    # a factorisation of a different matrix (a longer step, other contacts sliding)
    old = linear_system(m, 2e-3, 3 if not sliding else 0)
    fac = ldl_factor(*assemble_bsr(*old[:5], 0.0 * old[5], *old[6:9])[:3], 30)
    data, indices, indptr, _diag = assemble_bsr(kd, gn, gs, ann, ass, 0.0 * asn, bv, be, midx)
    x, its, ok = pcg_lu(data, indices, indptr, fac, np.ascontiguousarray(rhs), x0, 1e-11, 200)
    assert ok and its < 40
    assert np.abs(x - ref).max() <= 1e-9 * scale
    # block-Jacobi CG alone (the policy of large models), without the fall-back to factors
    jac = jacobi_factor(data, indices, indptr, kd.shape[0])
    x, its, ok = pcg_lu(data, indices, indptr, jac, np.ascontiguousarray(rhs), x0, 1e-11, 400)
    assert ok, its
    z = np.empty_like(ref)  # the preconditioner is the inverse of the diagonal blocks
    lu_solve(jac, np.ascontiguousarray(rhs), z)
    for r in range(kd.shape[0]):
        q = indptr[r] + int(np.flatnonzero(indices[indptr[r]:indptr[r + 1]] == r)[0])
        zr = np.linalg.solve(data[q], rhs[r])
        assert np.abs(z[r] - zr).max() <= 1e-10 * np.abs(zr).max()
    assert np.abs(x - ref).max() <= 1e-8 * scale
    # the envelope LDL^T of this matrix solves it directly
    fac = ldl_factor(data, indices, indptr, kd.shape[0])
    x = np.empty_like(ref)
    lu_solve(fac, np.ascontiguousarray(rhs), x)
    assert np.abs(x - ref).max() <= 1e-9 * scale


def test_settle_then_paper_scene_stays_put():
    """With dda.settle_s the first step starts with a static relaxation (Shi's dynamic
    ratio 0) under that step's pressure; the paper scene (caisson on the mound, six cubes,
    hydrostatic water) then stays put: every block moves less than 1e-5 m and 1e-5 rad over
    1 s. The caisson's settlement equals its submerged weight over the two corner springs,
    (W - uplift) / (2 P) (Eq. 21), within 0.5% (the caisson's own elastic shortening under
    its weight, eps h / 2 with eps ~ rho g h / 2E', adds about 0.25%)."""
    sc = load_scene("scenarios/paper-caisson.toml", ["dda.settle_s=1.0"])
    u = DdaUnit()
    u.setup(sc)
    w = sc.water
    p = hydrostatic_pressure(sc.probes.points, w.still_level, w.density, w.gravity)
    first = u.step(0.0, 0.01, {"pressure": p})["pose"].copy()
    t = 0.01
    for _ in range(100):
        pose = u.step(t, 0.01, {"pressure": p})["pose"]
        t += 0.01
    assert np.abs(pose - first).max() < 1e-5
    c = sc.block_index("caisson")
    cb = sc.blocks[c]
    base_y = cb.vertices[:, 1].min()
    width = np.ptp(cb.vertices[:, 0])
    uplift = w.density * w.gravity * (w.still_level - base_y) * width
    settle = (cb.mass * w.gravity - uplift) / (2 * sc.scenario.dda.penalty_N_per_m)
    assert -pose[c, 1] == pytest.approx(settle, rel=5e-3)


def test_save_restore_bit_for_bit_sparse_path():
    """The block-sparse iterative path (more than 16 movable blocks) restores bit for bit
    too: 50 sub-steps, save, 50, restore, 50 give identical vertices and velocities."""
    from services.dda.testing import model

    bricks = [box(c + 0.5 * (r % 2), 0.5 * r, c + 1 + 0.5 * (r % 2), 0.5 * (r + 1))
              for r in range(4) for c in range(6)]
    m = model([box(-2, -1, 9, 0), *bricks], [True] + [False] * 24, friction=0.5)
    m.advance(0.05)
    blob = m.save()
    m.advance(0.05)
    v1, w1 = m.verts.copy(), m.vel.copy()
    m.restore(blob)
    m.advance(0.05)
    assert np.array_equal(m.verts, v1)
    assert np.array_equal(m.vel, w1)


@pytest.mark.parametrize("layout", ["slope", "pyramid"])
@pytest.mark.parametrize("shape", ["cube", "accropod", "tetrapod"])
def test_paper_start_arrangement_is_stable(shape, layout):
    """The scene's start arrangement (slope: one layer along the berm, the 1:2 shoreward
    slope and the seabed; pyramid: 3-2-1 rows behind the caisson, each unit dropped onto
    what is below it) stays put under gravity and still-water pressure: over 2 s no unit
    moves more than 2 cm (the settling into the Table 1 penalty springs is about 5 mm a
    row) or turns more than 0.5 degree. Reference: static equilibrium (the paper's
    section 4.3 arranges its units "to ensure the initial position stability"); a cube on
    the 1:2 slope holds by friction, tan 26.6 deg = 0.5 < mu = 0.6."""
    from services.dda.loads import hydrostatic_pressure
    from services.dda.unit import DdaUnit

    extra = ["armour.layout=pyramid", "mound.shoreward_berm_m=9.0"] if layout == "pyramid" \
        else []
    scene = load_scene("scenarios/paper-caisson.toml", [f"armour.shape={shape}", *extra])
    unit = DdaUnit()
    unit.setup(scene)
    w = scene.water
    p = hydrostatic_pressure(scene.probes.points, w.still_level, w.density, w.gravity)
    for k in range(200):
        pose = unit.step(0.01 * k, 0.01, {"pressure": p})["pose"]
    armour = [i for i, b in enumerate(scene.blocks) if b.kind == "armour"]
    assert np.abs(pose[armour, :2]).max() < 0.02
    assert np.degrees(np.abs(pose[armour, 2])).max() < 0.5
