"""Write an interFoam case (OpenFOAM v1912) for a scene, with foamlib.

Mesh (blockMesh, 2D, one cell thick): a terrain-following block from the inlet to the
caisson face whose bottom follows the impermeable ground (seabed, the mound's core under
the porous layer) up to the caisson crest; where the crest is low enough to be overtopped,
an air block above it and a block over the caisson crest with an outlet behind it. The
porous armour layer is a cellZone with a Darcy-Forchheimer drag source (Eq. 3-5 as
fvOptions `explicitPorositySource`; v1912 has no porosity in the inertia terms and no C_A).
Pressure on the caisson is sampled with patchProbes at the scene's probe points; the free
surface at the gauges from alpha.water probed in a column; all at every coupling window
(writeControl adjustableRunTime lands the solver exactly on each sample time).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from foamlib import FoamFieldFile, FoamFile

from services.scene.model import Scene

HEADER = {"version": 2.0, "format": "ascii"}


@dataclass(frozen=True)
class CaseGeometry:
    """The blocks of the fluid mesh (m) and their cell counts."""

    x_wall: float  # east end of the water column: the caisson face, or the domain end
    y_mid: float  # top of the lower block: the caisson crest (or the domain top)
    y_top: float  # top of the domain (atmosphere)
    width: float  # caisson width: the x extent of the block over the crest (0 when none)
    bottom: np.ndarray  # (m, 2) impermeable bottom from x = 0 to x_wall
    nx: int
    ny_low: int
    ny_high: int
    nx_top: int
    dx: float
    dy: float

    @property
    def overtopping(self) -> bool:
        return self.width > 0

    @property
    def n_cells(self) -> int:
        return self.nx * (self.ny_low + self.ny_high) + self.nx_top * self.ny_high


def impermeable_bottom(scene: Scene, x_end: float) -> np.ndarray:
    """Top of the solid, non-porous ground from x = 0 to x_end (the porous layer is fluid)."""
    xs = {0.0, x_end, *scene.bed[:, 0].tolist()}
    por = scene.porous
    if por is not None:
        xs.update(por.bottom[:, 0].tolist())
    x = np.array(sorted(v for v in xs if 0.0 <= v <= x_end))
    x = x[np.r_[True, np.diff(x) > 1e-9 * max(x_end, 1.0)]]  # one point per abscissa
    x[-1] = x_end
    y = scene.bed_level(x)
    if por is not None:
        lo, hi = por.bottom[0, 0], por.bottom[-1, 0]
        tol = 1e-9 * max(x_end, 1.0)
        inside = (x >= lo - tol) & (x <= hi + tol)
        y = np.where(inside, np.minimum(y, np.interp(x, por.bottom[:, 0], por.bottom[:, 1])), y)
    pts = np.column_stack([x, y])
    keep = [0]
    for i in range(1, len(pts) - 1):  # drop points on a straight run
        a, b, c = pts[keep[-1]], pts[i], pts[i + 1]
        cross = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
        if abs(cross) > 1e-9 * (np.hypot(*(c - a)) ** 2):
            keep.append(i)
    keep.append(len(pts) - 1)
    return pts[keep]


def case_geometry(scene: Scene, dx: float, dy: float) -> CaseGeometry:
    """Block layout for the scene at cell size dx x dy."""
    swl, h = scene.water.still_level, scene.wave.height
    if scene.wall is not None:
        x_wall = scene.wall.x
        crest = scene.wall.y_top
        overtopped = crest < swl + 2.5 * h
    else:
        x_wall, crest, overtopped = scene.domain[1], math.inf, False
    if overtopped:
        y_top = max(crest + 0.5 * h, swl + 1.6 * h)
        y_mid, width = crest, scene.wall.width
    else:
        y_top = y_mid = swl + 2.5 * h
        width = 0.0
    bottom = impermeable_bottom(scene, x_wall)
    nx = max(4, round(x_wall / dx))
    mean_low = y_mid - float(np.mean(bottom[:, 1]))
    ny_low = max(4, round(mean_low / dy))
    ny_high = max(2, round((y_top - y_mid) / dy)) if overtopped else 0
    nx_top = max(2, round(width / dx)) if overtopped else 0
    return CaseGeometry(x_wall, y_mid, y_top, width, bottom, nx, ny_low, ny_high, nx_top, dx, dy)


def _words(value):
    """Multi-word entries ("Gauss linear") as the token sequences foamlib writes."""
    if isinstance(value, str) and " " in value:
        return tuple(value.split())
    if isinstance(value, dict):
        return {k: _words(v) for k, v in value.items()}
    return value


def _write(path: Path, cls: str, obj: str, entries: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    f = FoamFile(path)
    with f:
        f["FoamFile"] = {**HEADER, "class": cls, "object": obj}
        for k, v in entries.items():
            f[k] = _words(v)


def write_block_mesh(case: Path, g: CaseGeometry) -> None:
    v2 = [(0.0, g.bottom[0, 1]), (g.x_wall, g.bottom[-1, 1]), (g.x_wall, g.y_mid), (0.0, g.y_mid)]
    if g.overtopping:
        v2 += [(g.x_wall, g.y_top), (0.0, g.y_top), (g.x_wall + g.width, g.y_mid),
               (g.x_wall + g.width, g.y_top)]
    n = len(v2)
    verts = [[x, y, z] for z in (0.0, 1.0) for (x, y) in v2]

    def hexa(a, b, c, d):
        return [a, b, c, d, a + n, b + n, c + n, d + n]

    def face(a, b):
        return [a, b, b + n, a + n]

    blocks = ["hex", hexa(0, 1, 2, 3), [g.nx, g.ny_low, 1], "simpleGrading", [1, 1, 1]]
    empty = [[0, 1, 2, 3][::-1], [n, n + 1, n + 2, n + 3]]
    boundary = {
        "inlet": {"type": "wall", "faces": [face(3, 0)]},
        "bottom": {"type": "wall", "faces": [face(0, 1)]},
        "caissonFront": {"type": "wall", "faces": [face(1, 2)]},
    }
    if g.overtopping:
        blocks += ["hex", hexa(3, 2, 4, 5), [g.nx, g.ny_high, 1], "simpleGrading", [1, 1, 1]]
        blocks += ["hex", hexa(2, 6, 7, 4), [g.nx_top, g.ny_high, 1], "simpleGrading", [1, 1, 1]]
        boundary["inlet"]["faces"].append(face(5, 3))
        boundary["caissonTop"] = {"type": "wall", "faces": [face(2, 6)]}
        boundary["outlet"] = {"type": "patch", "faces": [face(6, 7)]}
        boundary["atmosphere"] = {"type": "patch", "faces": [face(4, 5), face(7, 4)]}
        empty += [[3, 2, 4, 5][::-1], [3 + n, 2 + n, 4 + n, 5 + n],
                  [2, 6, 7, 4][::-1], [2 + n, 6 + n, 7 + n, 4 + n]]
    else:
        boundary["atmosphere"] = {"type": "patch", "faces": [face(2, 3)]}
    boundary["frontAndBack"] = {"type": "empty", "faces": empty}
    inner = g.bottom[1:-1]
    edges = []
    if len(inner):
        edges = ["polyLine", 0, 1, [[x, y, 0.0] for x, y in inner],
                 "polyLine", n, n + 1, [[x, y, 1.0] for x, y in inner]]
    _write(case / "system" / "blockMeshDict", "dictionary", "blockMeshDict", {
        "scale": 1, "vertices": verts, "blocks": blocks, "edges": edges,
        "boundary": list(boundary.items()), "mergePatchPairs": [],
    })


def write_settings(case: Path, scene: Scene, end_time: float, window: float, *,
                   max_courant: float, functions: dict) -> None:
    """controlDict (with the sampling function objects), fvSchemes, fvSolution, constants."""
    _write(case / "system" / "controlDict", "dictionary", "controlDict", {
        "application": "interFoam", "startFrom": "startTime", "startTime": 0,
        "stopAt": "endTime", "endTime": end_time, "deltaT": min(1e-3, window / 10),
        "writeControl": "adjustableRunTime", "writeInterval": end_time, "purgeWrite": 0,
        "writeFormat": "ascii", "writePrecision": 8, "writeCompression": False,
        "timeFormat": "general", "timePrecision": 10, "runTimeModifiable": False,
        "adjustTimeStep": True, "maxCo": max_courant, "maxAlphaCo": max_courant,
        "maxDeltaT": window, "functions": functions,
    })
    _write(case / "system" / "fvSchemes", "dictionary", "fvSchemes", {
        "ddtSchemes": {"default": "Euler"},
        "gradSchemes": {"default": "Gauss linear"},
        "divSchemes": {
            "div(rhoPhi,U)": "Gauss linearUpwind grad(U)",
            "div(phi,alpha)": "Gauss vanLeer",
            "div(phirb,alpha)": "Gauss linear",
            "div(((rho*nuEff)*dev2(T(grad(U)))))": "Gauss linear",
        },
        "laplacianSchemes": {"default": "Gauss linear corrected"},
        "interpolationSchemes": {"default": "linear"},
        "snGradSchemes": {"default": "corrected"},
    })
    _write(case / "system" / "fvSolution", "dictionary", "fvSolution", {
        "solvers": {
            '"alpha.water.*"': {"nAlphaCorr": 2, "nAlphaSubCycles": 1, "cAlpha": 1,
                                "MULESCorr": True, "nLimiterIter": 5,
                                "solver": "smoothSolver", "smoother": "symGaussSeidel",
                                "tolerance": 1e-8, "relTol": 0},
            '"pcorr.*"': {"solver": "PCG", "preconditioner": "DIC", "tolerance": 1e-5,
                          "relTol": 0},
            "p_rgh": {"solver": "PCG", "preconditioner": "DIC", "tolerance": 1e-7,
                      "relTol": 0.05},
            "p_rghFinal": {"solver": "PCG", "preconditioner": "DIC", "tolerance": 1e-7,
                           "relTol": 0},
            '"U.*"': {"solver": "smoothSolver", "smoother": "symGaussSeidel",
                      "tolerance": 1e-6, "relTol": 0},
        },
        "PIMPLE": {"momentumPredictor": False, "nOuterCorrectors": 1, "nCorrectors": 3,
                   "nNonOrthogonalCorrectors": 1},
        "relaxationFactors": {"equations": {'".*"': 1}},
    })
    w = scene.water
    _write(case / "constant" / "transportProperties", "dictionary", "transportProperties", {
        "phases": ["water", "air"],
        "water": {"transportModel": "Newtonian", "nu": w.dynamic_viscosity / w.density,
                  "rho": w.density},
        "air": {"transportModel": "Newtonian", "nu": 1.48e-5, "rho": 1.0},
        "sigma": 0.07,
    })
    _write(case / "constant" / "turbulenceProperties", "dictionary", "turbulenceProperties",
           {"simulationType": "laminar"})
    g = case / "constant" / "g"
    _write(g, "uniformDimensionedVectorField", "g",
           {"dimensions": [0, 1, -2, 0, 0, 0, 0], "value": [0.0, -w.gravity, 0.0]})


def forchheimer_coefficients(scene: Scene) -> tuple[float, float]:
    """(d, f) of OpenFOAM's DarcyForchheimer model from the scene's porous law.

    The law (services/scene/porous.py) gives -dp/dx = A u + B u|u| for the superficial
    velocity u, which is what the cell velocity is in v1912's interFoam (no porosity in its
    inertia or convection terms). v1912's source is -(mu d + rho |U| F) U with F = f / 2
    (DarcyForchheimer::calcTransformModelData: "leading 0.5 is from 1/2*rho"), so d = A / mu
    and f = 2 B / rho. The law's inertia factor has no counterpart in v1912 (it leaves the
    steady resistance unchanged).
    """
    p = scene.porous
    assert p is not None
    return p.law.darcy_forchheimer(scene.water.density, scene.water.dynamic_viscosity)


def write_porosity(case: Path, scene: Scene, zone_cells: np.ndarray) -> None:
    """The porous cellZone (constant/polyMesh/cellZones) and its fvOptions drag source."""
    cells = " ".join(str(int(c)) for c in zone_cells)
    (case / "constant" / "polyMesh" / "cellZones").write_text(
        "FoamFile\n{\n    version 2.0;\n    format ascii;\n    class regIOobject;\n"
        "    location \"constant/polyMesh\";\n    object cellZones;\n}\n\n1\n(\nporous\n{\n"
        f"    type cellZone;\n    cellLabels List<label> {len(zone_cells)}({cells});\n}}\n)\n")
    d, f = forchheimer_coefficients(scene)
    _write(case / "constant" / "fvOptions", "dictionary", "fvOptions", {
        "porousArmour": {
            "type": "explicitPorositySource", "active": True,
            "explicitPorositySourceCoeffs": {
                "selectionMode": "cellZone", "cellZone": "porous", "type": "DarcyForchheimer",
                "DarcyForchheimerCoeffs": {
                    "d": [d, d, d], "f": [f, f, f],
                    "coordinateSystem": {"type": "cartesian", "origin": [0, 0, 0],
                                         "coordinateRotation": {"type": "axesRotation",
                                                                "e1": [1, 0, 0],
                                                                "e2": [0, 1, 0]}},
                },
            },
        },
    })


def write_initial_fields(case: Path, g: CaseGeometry, alpha: np.ndarray, u: np.ndarray) -> None:
    """0/alpha.water, 0/U, 0/p_rgh with the boundary conditions of a wave flume."""
    walls = ["inlet", "bottom", "caissonFront"] + (["caissonTop"] if g.overtopping else [])
    open_ = ["atmosphere"] + (["outlet"] if g.overtopping else [])
    zero = case / "0"

    def field(name: str, cls: str, dims: list[int], internal, bcs: dict) -> None:
        f = FoamFieldFile(zero / name)
        with f:
            f["FoamFile"] = {**HEADER, "class": cls, "object": name}
            f.dimensions = dims
            f.internal_field = internal
            f.boundary_field = {**bcs, "frontAndBack": {"type": "empty"}}

    field("alpha.water", "volScalarField", [0, 0, 0, 0, 0, 0, 0], alpha,
          {**{w: {"type": "zeroGradient"} for w in walls},
           **{o: {"type": "inletOutlet", "inletValue": 0.0, "value": 0.0} for o in open_}})
    slip = {"type": "slip"}
    field("U", "volVectorField", [0, 1, -1, 0, 0, 0, 0], u,
          {"inlet": slip, "bottom": slip,
           **{w: {"type": "noSlip"} for w in walls if w.startswith("caisson")},
           **{o: {"type": "pressureInletOutletVelocity", "value": [0.0, 0.0, 0.0]}
              for o in open_}})
    field("p_rgh", "volScalarField", [1, -1, -2, 0, 0, 0, 0], 0.0,
          {**{w: {"type": "fixedFluxPressure", "value": 0.0} for w in walls},
           **{o: {"type": "totalPressure", "p0": 0.0} for o in open_}})
