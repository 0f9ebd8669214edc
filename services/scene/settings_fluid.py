"""Scenario section [fluid]: which fluid model and its resolution (owned by services.fluid)."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator


class FluidSettings(BaseModel):
    """Fluid model choice; `auto` picks the cheapest model valid for the scene."""

    model_config = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False)

    model: Literal["auto", "analytic", "sgn", "openfoam"] = Field("auto")
    cell_size_m: float = Field(
        0.5, ge=1e-9, le=1e3, description="grid spacing of the reduced models (analytic, sgn), "
        "m; the OpenFOAM mesh takes fluid.resolution and the openfoam_*_cell_m sizes",
    )
    cfl: float = Field(0.4, ge=1e-3, le=1.0, description="Courant number of the fluid model")
    proceed_outside_validity: bool = Field(
        False, description="run a model even where its validity envelope says it is not valid"
    )
    error_budget: float = Field(
        0.05, gt=0, le=1.0,
        description="largest relative error in peak force and run-up a model may have where "
        "the scene's features lie (its error measured against references of higher order by "
        "bench/envelopes.py) to be valid for the scene; auto picks the cheapest valid model",
    )
    # --- reduced models (analytic, sgn) ---
    inlet: Literal["extend", "generate", "absorb", "wall"] = Field(
        "extend",
        description="seaward boundary of the SGN model: 'extend' the domain seaward of x = 0 so "
        "the whole wave is in it at t = 0, with an absorbing inlet; 'generate' the incident "
        "wave (wave.theory) through the inlet and absorb reflected waves; only 'absorb'; or "
        "a reflecting 'wall'",
    )
    inlet_zone_depths: float = Field(
        1.5, ge=0, le=50.0,
        description="length of the SGN inlet relaxation zone in still-water depths "
        "(0: boundary condition only)",
    )
    inlet_zone_rate: float = Field(
        20.0, ge=1e-3, le=1000.0,
        description="relaxation rate at the inlet, in units of sqrt(g d) / zone length",
    )
    outlet: Literal["wall", "absorb"] = Field(
        "wall", description="shoreward end of the SGN domain when the scene has no caisson"
    )
    dispersion: bool = Field(True, description="SGN dispersive terms (False: shallow water)")
    breaking: bool = Field(
        True, description="switch dispersion off locally where the wave front breaks"
    )
    breaking_gamma: float = Field(
        0.6, ge=1e-3, le=5.0,
        description="breaking onset when |d eta/dt| > gamma sqrt(g h) (Kazolea et al. 2014)",
    )
    breaking_kappa: float = Field(
        0.8, ge=1e-3, le=10.0,
        description="breaking onset where |u| / sqrt(g h) > kappa / (1 + kappa): the kinematic "
        "form of a crest kappa times the local still depth (Tonelli & Petti 2009), which a "
        "standing crest at a wall (u = 0) does not meet",
    )
    breaking_ramp_s: float | None = Field(
        None, ge=0, le=100.0,
        description="time over which dispersion fades out/in at breaking onset/end, s "
        "(None: 0.5 sqrt(d/g))",
    )
    bed_smoothing_depths: float = Field(
        0.25, ge=0, le=5.0,
        description="width (in still-water depths) of the Gaussian smoothing of the bed seen by "
        "the SGN dispersive terms (the hydrostatic part uses the true bed)",
    )
    limiter: Literal["minmod", "vanalbada", "mc"] = Field(
        "mc", description="slope limiter of the MUSCL reconstruction"
    )
    # --- openfoam (interFoam VOF) ---
    resolution: Literal["coarse", "medium", "fine"] = Field(
        "medium",
        description="OpenFOAM mesh resolution: medium puts min(H/24, D/8) cells at the "
        "structure (H wave height, D smallest caisson or armour unit) and 4 times that in the "
        "far field; coarse and fine scale both by sqrt(2) and 1/sqrt(2)",
    )
    openfoam_near_cell_m: float | None = Field(
        None, ge=1e-4, le=1e3, description="OpenFOAM cell size at the caisson and armour "
        "units, m (None: from fluid.resolution)",
    )
    openfoam_far_cell_m: float | None = Field(
        None, ge=1e-4, le=1e3, description="OpenFOAM cell size in the far field, m (None: from "
        "fluid.resolution, or 4 times openfoam_near_cell_m when that is given)",
    )
    openfoam_max_cells: int = Field(
        2_000_000, ge=1, le=10**9, description="largest OpenFOAM mesh a run may "
        "have: a scene whose mesh (estimated before meshing) has more cells is refused, "
        "naming its cells and expected time, rather than started for days (2,000,000: three "
        "times the largest case run on the reference machine, 709,828 cells, 2 h of CPU for "
        "9 s of flow)",
    )
    turbulence: Literal["laminar", "kOmegaSST", "kEpsilon"] = Field(
        "laminar",
        description="turbulence model of the OpenFOAM case: laminar (no model), or the RAS "
        "k-omega SST or k-epsilon model (k, omega or epsilon and nut written with the fields)",
    )
    write_times_s: list[float] = Field(
        default_factory=list, max_length=100,
        description="scenario times, s, at which the OpenFOAM case writes its whole fields "
        "(U, p, alpha.water, and k, omega or epsilon, nut with a RAS model) into a time "
        "folder, besides the end; a time before the case's start or after the run's end is "
        "refused",
    )
    processes: int | Literal["auto"] = Field(
        1, description="interFoam processes (MPI ranks; the mesh is split into as many parts "
        "of equal cell count along x): 1 runs it serially; \"auto\" takes one per core, as "
        "many as the mesh has 8,000 cells for (2 ranks ran the coarse paper case 1.27 x faster); "
        "`cosim sweep` reserves as many of its --workers for each OpenFOAM variant"
    )
    np: None = Field(None, description="removed (1 is accepted and ignored, as scenarios "
                     "resolved before carry it): fluid.processes took its place")
    openfoam_case_dir: str = Field(
        "", description="where the OpenFOAM case is written, relative to the run's output "
        "folder (empty: openfoam-case); a folder there is replaced only if cosim made it"
    )

    @field_validator("np", mode="before")
    @classmethod
    def _np(cls, v: object) -> None:
        """fluid.np set the cores `cosim sweep` reserved while the run itself started
        fluid.processes ranks; np = 1 (its default, which scenarios resolved before it went
        still carry) means nothing now, any other value is an error naming its successor."""
        if v is None or (v == 1 and not isinstance(v, bool)):
            return None
        raise ValueError("no value: fluid.np is gone, fluid.processes sets the MPI ranks of "
                         "an OpenFOAM run and the cores `cosim sweep` reserves for it")

    @field_validator("processes", mode="before")
    @classmethod
    def _processes(cls, v: object) -> int | str:
        if v == "auto" or (isinstance(v, int) and not isinstance(v, bool) and 1 <= v <= 256):
            return v  # type: ignore[return-value]
        raise ValueError('a whole number of processes from 1 to 256, or "auto"')
