"""Write an interFoam case (OpenFOAM v1912) with foamlib: settings, porous drag, boundary
conditions, initial fields and the sampling function objects.

The mesh comes from mesh.py (the whole flume, every loaded block a wall patch). The porous
armour layer is the cellZone `porous` with a Darcy-Forchheimer drag source (Eq. 3-5 as
fvOptions `explicitPorositySource`; v1912 has no porosity in the inertia terms and no C_A).

Open boundaries do not depend on elevation: `prghTotalPressure` with p0 = 0 fixes the
pressure p (not p_rgh) to zero where fluid leaves and to zero total pressure where air comes
in, so water crossing a patch at any height sees the atmosphere (p_rgh = 0 there would impose
p = -rho g y: about 160 kPa of suction at a 16 m crest). hRef is the still water level, so
p_rgh is small across the interface.

The flow is laminar unless fluid.turbulence names a RAS model (kOmegaSST or kEpsilon,
turbulence.py: turbulenceProperties, k / omega or epsilon / nut on every patch, their schemes
and solvers). Laminar, the run-up jet and the overtopping tongue are resolved by the mesh and
their turbulence (TKE, turbulent dissipation) is not modelled.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from services.fluid.models.openfoam import turbulence as turb
from services.fluid.models.openfoam.foam_files import write_dict, write_field
from services.scene.model import Scene, Water


def write_settings(case: Path, water: Water, end_time: float, window: float, *,
                   max_courant: float, functions: dict, turbulence: str = "laminar") -> None:
    """controlDict (with the sampling function objects), fvSchemes, fvSolution, constants;
    `turbulence` is fluid.turbulence (laminar, or the RAS model's schemes and solvers)."""
    ras_schemes = turb.fv_schemes(turbulence)
    write_dict(case / "system" / "controlDict", "dictionary", "controlDict", {
        "application": "interFoam", "startFrom": "startTime", "startTime": 0,
        "stopAt": "endTime", "endTime": end_time, "deltaT": min(1e-3, window / 10),
        "writeControl": "adjustableRunTime", "writeInterval": end_time, "purgeWrite": 0,
        "writeFormat": "ascii", "writePrecision": 8, "writeCompression": False,
        "timeFormat": "general", "timePrecision": 10, "runTimeModifiable": False,
        "adjustTimeStep": True, "maxCo": max_courant, "maxAlphaCo": max_courant,
        "maxDeltaT": window, "functions": functions,
    })
    write_dict(case / "system" / "fvSchemes", "dictionary", "fvSchemes", {
        "ddtSchemes": {"default": "Euler"},
        "gradSchemes": {"default": "Gauss linear"},
        "divSchemes": {
            "div(rhoPhi,U)": "Gauss linearUpwind grad(U)",
            "div(phi,alpha)": "Gauss vanLeer",
            "div(phirb,alpha)": "Gauss linear",
            "div(((rho*nuEff)*dev2(T(grad(U)))))": "Gauss linear",
            **ras_schemes.get("div", {}),
        },
        "laplacianSchemes": {"default": "Gauss linear corrected"},
        "interpolationSchemes": {"default": "linear"},
        # The buoyancy flux ghf snGrad(rho) without the non-orthogonal correction: with the
        # still level on cell faces and hRef there, still water is then an exact discrete
        # equilibrium on any mesh (the correction lets spurious air currents grow on the
        # unstructured cells near the structure).
        "snGradSchemes": {"default": "corrected", "snGrad(rho)": "uncorrected"},
        **{k: v for k, v in ras_schemes.items() if k != "div"},
    })
    write_dict(case / "system" / "fvSolution", "dictionary", "fvSolution", {
        "solvers": {
            '"alpha.water.*"': {"nAlphaCorr": 2, "nAlphaSubCycles": 1, "cAlpha": 1,
                                "MULESCorr": True, "nLimiterIter": 5,
                                "solver": "smoothSolver", "smoother": "symGaussSeidel",
                                "tolerance": 1e-8, "relTol": 0},
            '"pcorr.*"': {"solver": "PCG", "preconditioner": "DIC", "tolerance": 1e-5,
                          "relTol": 0},
            # GAMG rather than DIC-PCG: the same tolerances, 10 % less CPU on the paper
            # scene (coarse, 22,932 cells, first 11 s: 149 s against 164 s) and its peak
            # caisson force within 1e-5 of PCG's
            "p_rgh": {"solver": "GAMG", "smoother": "DIC", "tolerance": 1e-7,
                      "relTol": 0.05},
            "p_rghFinal": {"solver": "GAMG", "smoother": "DIC", "tolerance": 1e-7,
                           "relTol": 0},
            '"U.*"': {"solver": "smoothSolver", "smoother": "symGaussSeidel",
                      "tolerance": 1e-6, "relTol": 0},
            **turb.fv_solvers(turbulence),
        },
        "PIMPLE": {"momentumPredictor": False, "nOuterCorrectors": 1, "nCorrectors": 3,
                   "nNonOrthogonalCorrectors": 1},
        "relaxationFactors": {"equations": {'".*"': 1}},
    })
    w = water
    write_dict(case / "constant" / "transportProperties", "dictionary", "transportProperties", {
        "phases": ["water", "air"],
        "water": {"transportModel": "Newtonian", "nu": w.dynamic_viscosity / w.density,
                  "rho": w.density},
        "air": {"transportModel": "Newtonian", "nu": 1.48e-5, "rho": 1.0},
        "sigma": 0.07,
    })
    write_dict(case / "constant" / "turbulenceProperties", "dictionary", "turbulenceProperties",
           turb.properties(turbulence))
    g = case / "constant" / "g"
    write_dict(g, "uniformDimensionedVectorField", "g",
           {"dimensions": [0, 1, -2, 0, 0, 0, 0], "value": [0.0, -w.gravity, 0.0]})


def write_decomposition(case: Path, n: int) -> None:
    """system/decomposeParDict: n parts of equal cell count along x (the `simple` method;
    Debian's v1912 has no scotch)."""
    write_dict(case / "system" / "decomposeParDict", "dictionary", "decomposeParDict", {
        "numberOfSubdomains": n, "method": "simple", "coeffs": {"n": [n, 1, 1]},
    })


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


def write_porosity(case: Path, scene: Scene) -> None:
    """The fvOptions drag source on the porous cellZone (the mesh names the zone)."""
    d, f = forchheimer_coefficients(scene)
    write_dict(case / "constant" / "fvOptions", "dictionary", "fvOptions", {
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


BOUNDARY_KINDS = ("slip", "wall", "open")


def write_hydrostatic_reference(case: Path, level: float) -> None:
    """constant/hRef: p_rgh = p - rho g (y - hRef), so p_rgh stays small across the still
    water surface."""
    write_dict(case / "constant" / "hRef", "uniformDimensionedScalarField", "hRef",
           {"dimensions": [0, 1, 0, 0, 0, 0, 0], "value": float(level)})


def write_initial_fields(case: Path, patches: dict[str, str], alpha: np.ndarray,
                         u: np.ndarray, empty: str = "frontAndBack") -> None:
    """0/alpha.water, 0/U, 0/p_rgh. `patches` maps each patch to its kind: "slip" (free-slip
    wall: the flume ends and the ground), "wall" (no-slip: the blocks) or "open"
    (atmosphere or outflow, prghTotalPressure with p0 = 0)."""
    bad = {k: v for k, v in patches.items() if v not in BOUNDARY_KINDS}
    if bad:
        raise ValueError(f"unknown boundary kinds {bad}; expected {BOUNDARY_KINDS}")
    zero = case / "0"

    def field(name: str, cls: str, dims: list[int], internal, bcs: dict) -> None:
        write_field(zero / name, cls, dims, internal, bcs, empty)

    alpha_bc = {"slip": {"type": "zeroGradient"}, "wall": {"type": "zeroGradient"},
                "open": {"type": "inletOutlet", "inletValue": 0.0, "value": 0.0}}
    u_bc = {"slip": {"type": "slip"}, "wall": {"type": "noSlip"},
            "open": {"type": "pressureInletOutletVelocity", "value": [0.0, 0.0, 0.0]}}
    p_bc = {"slip": {"type": "fixedFluxPressure", "value": 0.0},
            "wall": {"type": "fixedFluxPressure", "value": 0.0},
            "open": {"type": "prghTotalPressure", "p0": ("uniform", 0.0), "value": 0.0}}
    field("alpha.water", "volScalarField", [0, 0, 0, 0, 0, 0, 0], alpha,
          {k: alpha_bc[v] for k, v in patches.items()})
    field("U", "volVectorField", [0, 1, -1, 0, 0, 0, 0], u,
          {k: u_bc[v] for k, v in patches.items()})
    field("p_rgh", "volScalarField", [1, -1, -2, 0, 0, 0, 0], 0.0,
          {k: p_bc[v] for k, v in patches.items()})


def patch_probes(points: np.ndarray, patch: str, window: float, fields=("p", "alpha.water")
                 ) -> dict:
    """patchProbes on one patch at the given points (face centres), every window."""
    return {"type": "patchProbes", "libs": ['"libsampling.so"'], "patches": [patch],
            "fields": list(fields), "probeLocations": [[x, y, 0.5] for x, y in points],
            "writeControl": "adjustableRunTime", "writeInterval": window}


def cell_probes(points: np.ndarray, window: float, fields=("alpha.water", "U", "p")) -> dict:
    return {"type": "probes", "libs": ['"libsampling.so"'], "fields": list(fields),
            "probeLocations": [[x, y, 0.5] for x, y in points],
            "writeControl": "adjustableRunTime", "writeInterval": window}


def section_flux(zone: str, window: float) -> dict:
    """Water and total volume flux through a faceZone (alphaPhi0.water is interFoam's own
    MULES water flux, the one that advects alpha), m^3/s per m, every window."""
    return {"type": "surfaceFieldValue", "libs": ['"libfieldFunctionObjects.so"'],
            "regionType": "faceZone", "name": zone, "operation": "sum",
            "fields": ["alphaPhi0.water", "phi"], "writeFields": False, "log": False,
            "writeControl": "adjustableRunTime", "writeInterval": window}


def zone_water(zone: str, window: float) -> dict:
    """Water volume in a cellZone (the integral of alpha.water), m^3 per m, every window."""
    return {"type": "volFieldValue", "libs": ['"libfieldFunctionObjects.so"'],
            "regionType": "cellZone", "name": zone, "operation": "volIntegrate",
            "fields": ["alpha.water"], "writeFields": False, "log": False,
            "writeControl": "adjustableRunTime", "writeInterval": window}


def patch_forces(patches: list[str], window: float) -> dict:
    """OpenFOAM's own force integral over patches (pressure and viscous parts), every window."""
    return {"type": "forces", "libs": ['"libforces.so"'], "patches": patches, "rho": "rho",
            "p": "p", "U": "U", "CofR": [0.0, 0.0, 0.0], "log": False,
            "writeControl": "adjustableRunTime", "writeInterval": window}
