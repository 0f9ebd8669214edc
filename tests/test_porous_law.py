"""The porous layer's law (services/scene/porous.py) and the models that derive from it: hand
values of van Gent (1995) and of the paper's Eq. 4-5/8, KC from the velocity in the layer, and
the same steady pressure gradient in SGN and OpenFOAM (v1912 DarcyForchheimer, which halves f)
through the same layer at the same superficial velocity."""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from services.fluid.models.openfoam.environment import run_tool, unavailable_reason
from services.scene import load_scene
from services.scene.porous import coefficients, layer_velocity, porous_law

ROOT = Path(__file__).resolve().parents[1]
MISSING = unavailable_reason()
needs_openfoam = pytest.mark.skipif(
    MISSING is not None and not os.environ.get("CI"), reason=f"OpenFOAM: {MISSING}")
RHO, MU, G = 1025.0, 1.0e-3, 9.81


def test_van_gent_and_paper_coefficients_by_hand() -> None:
    """van Gent (1995) for the superficial velocity: A = alpha (1-n)^2/n^3 mu/D^2,
    B = beta (1 + 7.5/KC) (1-n)/n^3 rho/D, inertia (1 + gamma (1-n)/n)/n. The paper's
    Eq. 4-5 used as its Eq. 8 does (on <U>/n): A/n, B/n^2 and inertia 1 + C_A. At the same
    KC the paper's quadratic term is 1/n times van Gent's (10.54 against 5.16 1/m per unit
    mass for the paper's layer at the free-stream KC = 90.7)."""
    n, d, kc = 0.49, 1.0, 90.7
    a, b, m = coefficients("van_gent", n, d, 1000.0, 1.1, kc, RHO, MU, 0.34 * (1 - n) / n)
    assert a == pytest.approx(1000.0 * (1 - n) ** 2 / n**3 * MU / d**2, rel=1e-14)
    assert b == pytest.approx(1.1 * (1 + 7.5 / kc) * (1 - n) / n**3 * RHO / d, rel=1e-14)
    assert m == pytest.approx((1 + 0.34 * (1 - n) / n) / n, rel=1e-14)
    assert b / RHO == pytest.approx(5.16, abs=0.005)
    ap, bp, mp = coefficients("paper", n, d, 1000.0, 1.1, kc, RHO, MU, 0.34)
    assert ap == pytest.approx(1000.0 * (1 - n) ** 3 / n**2 * MU / d**2 / n, rel=1e-14)
    assert bp == pytest.approx(1.1 * (1 + 7.5 / kc) * (1 - n) / n**2 * RHO / d / n**2,
                               rel=1e-14)
    assert mp == pytest.approx(1.34, rel=1e-14)
    assert bp / RHO == pytest.approx(10.54, abs=0.005)
    assert bp / b == pytest.approx(1 / n, rel=1e-12)
    with pytest.raises(ValueError, match="unknown porous law"):
        coefficients("engelund", n, d, 1000.0, 1.1, kc, RHO, MU, 0.34)


def test_layer_velocity_against_an_independent_integration() -> None:
    """U_M of m u' = -g eta_x(t) - a u - b u|u| under the sech^2 wave (Eq. 24), against
    scipy's adaptive RK45 at rtol 1e-10: within 1e-4."""
    height, depth, a, b, m = 6.0, 10.0, 2.2 / RHO, 9215.0 / RHO, 2.76
    k = math.sqrt(3 * height / (4 * depth**3))
    c = math.sqrt(G * (depth + height))

    def rate(t, u):
        kx = -k * c * t
        return [(2 * G * height * k * np.tanh(kx) / np.cosh(kx) ** 2
                 - a * u[0] - b * u[0] * abs(u[0])) / m]

    span = 8.0 / (k * c)
    sol = solve_ivp(rate, (-span, span), [0.0], rtol=1e-10, atol=1e-12, dense_output=True)
    ref = np.abs(sol.sol(np.linspace(-span, span, 20001))[0]).max()
    assert layer_velocity(height, depth, G, a, b, m) == pytest.approx(ref, rel=1e-4)


@pytest.mark.parametrize("b", [0.0, 5e-324, 1e-300, 1e-12])
def test_layer_velocity_without_quadratic_drag(b: float) -> None:
    """As b -> 0 the trapezoidal step's quadratic tends to a linear one: U_M is continuous
    there (a subnormal B once gave 0/0 and a failed KC solve, found by the fuzz test), and
    equals the purely linear layer's within 1e-9."""
    height, depth, a, m = 6.0, 10.0, 2.2 / RHO, 2.76
    linear = layer_velocity(height, depth, G, a, 0.0, m)
    assert linear > 0
    assert layer_velocity(height, depth, G, a, b, m) == pytest.approx(linear, rel=1e-9)
    law = porous_law("van_gent", 0.49, 1.0, 1000.0, b, 0.34, 0.34, None, 6.0, 10.0, RHO, MU, G)
    assert law.keulegan_carpenter > 0 and math.isfinite(law.keulegan_carpenter)


def test_kc_from_the_velocity_in_the_layer() -> None:
    """KC = T_o U_M / (n D50) with U_M the layer's own largest superficial velocity: a fixed
    point of the law (B depends on KC); for the paper's layer it is 8.5, not the 90.7 of the
    free-stream crest velocity."""
    law = porous_law("van_gent", 0.49, 1.0, 1000.0, 1.1, 0.34, 0.34, None, 6.0, 10.0, RHO, MU,
                     G)
    k = math.sqrt(3 * 6.0 / (4 * 10.0**3))
    t_o = 2 * math.pi / (k * math.sqrt(G * 16.0))
    assert law.keulegan_carpenter == pytest.approx(t_o * law.layer_velocity / 0.49, rel=1e-6)
    assert 7.0 < law.keulegan_carpenter < 10.0
    given = porous_law("van_gent", 0.49, 1.0, 1000.0, 1.1, 0.34, 0.34, 90.7, 6.0, 10.0, RHO,
                       MU, G)
    assert given.keulegan_carpenter == 90.7
    assert law.quadratic / given.quadratic == pytest.approx(
        (1 + 7.5 / law.keulegan_carpenter) / (1 + 7.5 / 90.7), rel=1e-12)
    # the scene carries it, and OpenFOAM's coefficients come from it (v1912 halves f)
    scene = load_scene(ROOT / "scenarios/paper-caisson.toml")
    p = scene.porous
    assert p.law.keulegan_carpenter == pytest.approx(law.keulegan_carpenter, rel=1e-12)
    d, f = p.law.darcy_forchheimer(RHO, MU)
    for u in (0.01, 0.3, 2.0):
        assert MU * d * u + RHO * f / 2 * u * u == pytest.approx(float(p.law.gradient(u)),
                                                                rel=1e-13)
    paper = load_scene(ROOT / "scenarios/paper-caisson.toml", ['porous_layer.law="paper"'])
    assert paper.porous.law.inertia == pytest.approx(1.34)


def _sgn_gradient(law, length: float) -> tuple[float, float]:
    """(superficial velocity, -dp/dx) of SGN's steady flow through a layer of this length
    filling the water column (flat channel 1 m deep, inflow state h = 1 m, u = 0.1 m/s, which
    the layer chokes): -rho (g zeta_x + (q^2/h)_x / h - a_nh) in the layer's middle (x = 30 m),
    a_nh the model's non-hydrostatic acceleration (its pressure beyond hydrostatic)."""
    from services.fluid.models.sgn import SGNModel

    sc = load_scene(ROOT / "scenarios/flat-channel.toml",
                    ["fluid.cell_size_m=0.2", "wave.height_m=1e-9", 'fluid.outlet="absorb"',
                     'fluid.inlet="generate"', "fluid.inlet_zone_depths=0"])
    m = SGNModel(sc)
    mask = np.abs(m.xc - 30.0) < length / 2
    m.set_porous(mask, np.full(m.n, 5.0), np.zeros(m.n), law.linear, law.quadratic,
                 law.inertia)
    m.inflow = (1.0, 0.1)
    t = 0.0
    for _ in range(400):
        m.advance(t, 0.5)
        t += 0.5
    q, h, z = m.q, m.h, m.zeta
    i = int(np.argmin(np.abs(m.xc - 30.0)))
    core = np.abs(m.xc - 30.0) < length / 2 - 1.0  # 5 cells from the layer's ends
    assert np.ptp(q[core]) < 1e-3 * q[i]  # steady: uniform discharge
    zx = (z[i + 1] - z[i - 1]) / (2 * m.dx)
    conv = (q[i + 1] ** 2 / h[i + 1] - q[i - 1] ** 2 / h[i - 1]) / (2 * m.dx) / h[i]
    a_nh = m.nonhydrostatic()[i]  # the layer's ends curve the surface: SGN's own pressure
    return q[i] / h[i], -RHO * (G * zx + conv - a_nh)


def _openfoam_gradient(tmp: Path, scene, u0: float) -> float:
    """-dp/dx of interFoam (v1912) in a closed, water-filled 2D channel 12 x 1 m whose middle
    6 m are the scene's porous zone (its fvOptions as the model writes them), inflow u0."""
    from foamlib import FoamFieldFile

    from services.fluid.models.openfoam import case as foam_case
    from services.fluid.models.openfoam import foam_files

    case = tmp / "channel"
    (case / "0").mkdir(parents=True)
    nx, ny = 48, 4
    verts = [[x, y, z] for z in (0.0, 1.0) for x, y in ((0, 0), (12, 0), (12, 1), (0, 1))]
    foam_files.write_dict(case / "system" / "blockMeshDict", "dictionary", "blockMeshDict", {
        "scale": 1, "vertices": verts,
        "blocks": ["hex", [0, 1, 2, 3, 4, 5, 6, 7], [nx, ny, 1], "simpleGrading", [1, 1, 1]],
        "edges": [], "mergePatchPairs": [],
        "boundary": [("inlet", {"type": "patch", "faces": [[0, 4, 7, 3]]}),
                     ("outlet", {"type": "patch", "faces": [[1, 2, 6, 5]]}),
                     ("walls", {"type": "wall", "faces": [[0, 1, 5, 4], [3, 7, 6, 2]]}),
                     ("frontAndBack", {"type": "empty", "faces": [[0, 3, 2, 1], [4, 5, 6, 7]]})],
    })
    foam_case.write_settings(case, scene.water, 0.5, 0.05, max_courant=0.5, functions={})
    run_tool(["blockMesh"], case, "blockMesh")
    xc = (np.arange(nx) + 0.5) * 12.0 / nx
    cells = np.arange(nx * ny)
    x_cell = xc[cells % nx]
    # the model's fvOptions act on the cellZone "porous" (the mesher names it): x 3..9 m
    (case / "system" / "topoSetDict").write_text(
        "FoamFile { version 2.0; format ascii; class dictionary; object topoSetDict; }\n"
        "actions (\n"
        "  { name porousSet; type cellSet; action new; source boxToCell;\n"
        "    sourceInfo { box (3 -1 -1) (9 2 2); } }\n"
        "  { name porous; type cellZoneSet; action new; source setToCellZone;\n"
        "    sourceInfo { set porousSet; } }\n"
        ");\n")
    run_tool(["topoSet"], case, "topoSet")
    foam_case.write_porosity(case, scene)

    def field(name, cls, dims, internal, bcs):
        f = FoamFieldFile(case / "0" / name)
        with f:
            f["FoamFile"] = {**foam_files.HEADER, "class": cls, "object": name}
            f.dimensions = dims
            f.internal_field = internal
            f.boundary_field = {**bcs, "frontAndBack": {"type": "empty"}}

    zg = {"type": "zeroGradient"}
    field("alpha.water", "volScalarField", [0, 0, 0, 0, 0, 0, 0], 1.0,
          {"inlet": {"type": "fixedValue", "value": 1.0}, "outlet": zg, "walls": zg})
    field("U", "volVectorField", [0, 1, -1, 0, 0, 0, 0], [u0, 0.0, 0.0],
          {"inlet": {"type": "fixedValue", "value": [u0, 0.0, 0.0]}, "outlet": zg,
           "walls": {"type": "slip"}})
    field("p_rgh", "volScalarField", [1, -1, -2, 0, 0, 0, 0], 0.0,
          {"inlet": {"type": "fixedFluxPressure", "value": 0.0},
           "outlet": {"type": "fixedValue", "value": 0.0},
           "walls": {"type": "fixedFluxPressure", "value": 0.0}})
    run_tool(["interFoam"], case, "interFoam", timeout_s=300)
    last = max((p for p in case.iterdir() if p.name.replace(".", "").isdigit()
                and float(p.name) > 0), key=lambda p: float(p.name))
    p = np.asarray(FoamFieldFile(last / "p_rgh").internal_field, dtype=float)
    u = np.asarray(FoamFieldFile(last / "U").internal_field, dtype=float)
    inside = (x_cell > 4.0) & (x_cell < 8.0)
    # incompressible: the superficial velocity is u0 (away from the zone's ends, where the
    # jump in the explicit drag source makes the cell velocities wiggle by a few %)
    assert np.allclose(u[inside, 0], u0, rtol=1e-3)
    return -float(np.polyfit(x_cell[inside], p[inside], 1)[0])


@needs_openfoam
@pytest.mark.parametrize("d50, length", [(1.0, 30.0), (0.02, 3.0)])
def test_sgn_and_openfoam_same_steady_gradient(tmp_path: Path, d50: float, length: float
                                               ) -> None:
    """The same steady pressure gradient through the same layer at the same superficial
    velocity in SGN and in OpenFOAM, within 2% of each other and of the law (van Gent 1995):
    the paper's layer, where the quadratic term is over 90% of the resistance (checks v1912's
    f/2), and a 2 cm gravel, where both terms count (checks d with f)."""
    scene = load_scene(ROOT / "scenarios/paper-caisson.toml", [f"porous_layer.d50_m={d50}"])
    law = scene.porous.law
    u, grad_sgn = _sgn_gradient(law, length)
    grad_foam = _openfoam_gradient(tmp_path, scene, u)
    expect = float(law.gradient(u))
    linear_share = law.linear * u / expect
    assert linear_share < 0.1 if d50 > 0.1 else 0.2 < linear_share < 0.8
    assert grad_sgn == pytest.approx(expect, rel=0.02)
    print(f"d50 {d50}: u {u:.5f} m/s, SGN {grad_sgn:.2f}, OpenFOAM {grad_foam:.2f}, law "
          f"{expect:.2f} Pa/m, linear share {linear_share:.2f}")
    assert grad_foam == pytest.approx(expect, rel=0.02)
    assert grad_foam == pytest.approx(grad_sgn, rel=0.02)
