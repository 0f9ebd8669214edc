"""The RAS turbulence option of the interFoam case (fluid.turbulence): k-omega SST or
k-epsilon (OpenFOAM v1912's incompressible `kOmegaSST` and `kEpsilon`, solved for the
water-air mixture), or none ("laminar", the default).

What the case gets with a RAS model:
- constant/turbulenceProperties `simulationType RAS; RAS { RASModel ...; }` (v1912 reads this
  file; `momentumTransport` is the name of later versions);
- fvSchemes `div(phi,k)`, `div(phi,omega|epsilon)` (upwind, as v1912's interFoam RAS
  tutorials waterChannel and DTCHull) and `wallDist` (k-omega SST blends on the wall
  distance); fvSolution a smoothSolver for k, omega and epsilon;
- 0/k, 0/omega or 0/epsilon, 0/nut on every patch of the flume:
  the blocks (no-slip walls): kqRWallFunction, omegaWallFunction / epsilonWallFunction,
  nutkWallFunction; the free-slip flume ends and ground: zeroGradient (no wall shear, so no
  wall function), nut calculated; the open atmosphere / outflow: inletOutlet with the
  free-stream value for what flows in, nut calculated; front and back: empty.
  The flume has no inflow patch (the wave is written into the tank at t = 0 and its seaward
  end is a free-slip wall), so the free-stream values below are what the atmosphere lets in
  and what the whole domain starts with.

Free-stream (initial) values: a quiescent tank, turbulence intensity I = 0.1 % of the
long-wave speed U = sqrt(g d) and length scale l = 0.1 % of the depth d:
k = 3/2 (I U)^2, omega = sqrt(k) / (C_mu^(1/4) l), epsilon = C_mu^(3/4) k^(3/2) / l,
nut = k / omega = C_mu^(1/4) sqrt(k) l (the usual intensity / length-scale inlet
formulas, C_mu = 0.09). Both are Froude-scaled, so a model and its prototype start alike:
nut = 6.7e-7 sqrt(g) d^1.5 (2.1e-6 m^2/s in a 1 m deep flume, 1.3e-4 m^2/s at 16 m depth).
A small initial k is the usual choice for waves because standard two-equation closures are
unstable in the nearly potential flow under waves: k and nut grow exponentially from any
seed wherever the flow is strained (Larsen & Fuhrman 2018, J. Fluid Mech. 853, 419-460,
who show this for k-omega SST and k-epsilon alike and propose a stabilised k-omega that
v1912 does not have). The smaller the seed, the later that growth matters; the TKE this
model reports in the wave before it breaks is therefore an upper bound, not a measurement.
olaFlow's breakwater tutorial starts lower still (k = 1e-8 m^2/s^2, omega = 1e-3 1/s).

The porous layer's Darcy-Forchheimer drag (case.write_porosity, an explicit source in the
momentum equation) is untouched by the RAS model: v1912 adds no porous terms to k or omega
(the paper's VARANS k-epsilon has none either, Eq. 2); the turbulence inside the layer comes
from the resolved shear there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from services.fluid.models.openfoam.foam_files import write_field

RAS_MODELS = ("kOmegaSST", "kEpsilon")
C_MU = 0.09
INTENSITY = 1e-3  # of the long-wave speed sqrt(g d)
LENGTH_OF_DEPTH = 1e-3  # turbulence length scale / still-water depth


@dataclass(frozen=True)
class FreeStream:
    """Turbulence of the quiescent tank: k (m^2/s^2), omega (1/s), epsilon (m^2/s^3),
    nut (m^2/s), from an intensity of a velocity scale and a length scale."""

    k: float
    omega: float
    epsilon: float
    nut: float

    @classmethod
    def of(cls, intensity: float, velocity: float, length: float) -> FreeStream:
        k = 1.5 * (intensity * velocity) ** 2
        omega = math.sqrt(k) / (C_MU**0.25 * length)
        epsilon = C_MU**0.75 * k**1.5 / length
        return cls(k, omega, epsilon, k / omega)


def free_stream(depth: float, gravity: float) -> FreeStream:
    """The module's free-stream values for a tank of still-water depth `depth` (m)."""
    return FreeStream.of(INTENSITY, math.sqrt(gravity * depth), LENGTH_OF_DEPTH * depth)


def second_field(model: str) -> str:
    """The dissipation variable a RAS model solves for besides k."""
    if model not in RAS_MODELS:
        raise ValueError(f"fluid.turbulence: {model!r} is not a RAS model; expected one of "
                         f"{RAS_MODELS}")
    return "omega" if "Omega" in model else "epsilon"


def properties(model: str) -> dict:
    """constant/turbulenceProperties entries."""
    if model == "laminar":
        return {"simulationType": "laminar"}
    second_field(model)
    return {"simulationType": "RAS",
            "RAS": {"RASModel": model, "turbulence": True, "printCoeffs": True}}


def fv_schemes(model: str) -> dict:
    """Entries added to fvSchemes (divSchemes keys go under divSchemes)."""
    if model == "laminar":
        return {}
    return {"div": {"div(phi,k)": "Gauss upwind",
                    f"div(phi,{second_field(model)})": "Gauss upwind"},
            "wallDist": {"method": "meshWave"}}


def fv_solvers(model: str) -> dict:
    if model == "laminar":
        return {}
    return {'"(k|omega|epsilon).*"': {"solver": "smoothSolver", "smoother": "symGaussSeidel",
                                      "nSweeps": 1, "tolerance": 1e-8, "relTol": 0}}


def field_names(model: str) -> tuple[str, ...]:
    """The fields a RAS model adds to a time folder."""
    return () if model == "laminar" else ("k", second_field(model), "nut")


def boundary_conditions(model: str, kinds: dict[str, str], fs: FreeStream
                        ) -> dict[str, dict[str, dict]]:
    """field -> patch -> boundary condition, for patches of kind slip / wall / open."""
    second = second_field(model)
    s_val = fs.omega if second == "omega" else fs.epsilon
    wall_fn = "omegaWallFunction" if second == "omega" else "epsilonWallFunction"

    def inlet_outlet(v: float) -> dict:
        return {"type": "inletOutlet", "inletValue": v, "value": v}

    table = {
        "k": {"slip": {"type": "zeroGradient"},
              "wall": {"type": "kqRWallFunction", "value": fs.k},
              "open": inlet_outlet(fs.k)},
        second: {"slip": {"type": "zeroGradient"},
                 "wall": {"type": wall_fn, "value": s_val},
                 "open": inlet_outlet(s_val)},
        "nut": {"slip": {"type": "calculated", "value": fs.nut},
                "wall": {"type": "nutkWallFunction", "value": 0.0},
                "open": {"type": "calculated", "value": fs.nut}},
    }
    return {name: {p: by_kind[kind] for p, kind in kinds.items()}
            for name, by_kind in table.items()}


DIMENSIONS = {"k": [0, 2, -2, 0, 0, 0, 0], "omega": [0, 0, -1, 0, 0, 0, 0],
              "epsilon": [0, 2, -3, 0, 0, 0, 0], "nut": [0, 2, -1, 0, 0, 0, 0]}


def write_fields(case: Path, model: str, kinds: dict[str, str], fs: FreeStream,
                 empty: str = "frontAndBack") -> None:
    """0/k, 0/omega or 0/epsilon, 0/nut: uniform free-stream values inside."""

    if model == "laminar":
        return
    for name, bcs in boundary_conditions(model, kinds, fs).items():
        write_field(case / "0" / name, "volScalarField", DIMENSIONS[name], getattr(fs, name),
                    bcs, empty)


def write_fields_at(tau: float, window: float, fields: tuple[str, ...]) -> dict:
    """A writeObjects function object that writes `fields` into the time folder `tau`
    (OpenFOAM time) once: its adjustable interval is tau (the solver's step lands on it, as
    on every sampling window) and it is active only up to half a window after tau."""
    return {"type": "writeObjects", "libs": ['"libutilityFunctionObjects.so"'],
            "objects": list(fields), "writeControl": "adjustableRunTime",
            "writeInterval": tau, "timeEnd": tau + 0.5 * window}
