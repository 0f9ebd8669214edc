"""Scenario schema: every parameter of the paper's scene, SI units in the field names.

A scenario is a TOML file validated with pydantic. Unknown keys are errors (typos must not
pass silently); cross-field checks (a wave above the solitary breaking limit, a caisson
outside the domain, ...) run in `check_scenario` and name the key at fault.
"""

from __future__ import annotations

import math
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field

from services.scene.errors import ScenarioError
from services.scene.settings_coupling import CouplingSettings
from services.scene.settings_dda import DdaSettings
from services.scene.settings_fluid import FluidSettings

# Largest solitary wave height over depth: McCowan (1894) gives 0.78; the exact limit
# (Longuet-Higgins & Fenton 1974) is 0.827. Above 0.78 no solitary wave theory used here holds.
SOLITARY_BREAKING_LIMIT = 0.78


class _Section(BaseModel):
    # strict: no string-to-number or number-to-bool coercion; finite floats only.
    model_config = ConfigDict(extra="forbid", frozen=True, strict=True, allow_inf_nan=False)


class MetaSection(_Section):
    name: str = Field(min_length=1, description="short name of the scenario")
    description: str = ""


class WaterSection(_Section):
    density_kg_m3: float = Field(1025.0, gt=500, lt=2000)
    dynamic_viscosity_Pa_s: float = Field(1.0e-3, ge=1e-7, lt=1.0)
    gravity_m_s2: float = Field(9.81, ge=0.01, lt=100)


class WaveSection(_Section):
    """The incident solitary wave, the same in every fluid model; crest at crest_x_m when
    t = 0 (the phase shift psi of Eq. 24)."""

    kind: Literal["solitary"] = "solitary"
    theory: Literal["euler", "boussinesq", "grimshaw", "sgn_exact"] = Field(
        "euler",
        description="'euler': the exact (fully nonlinear) solitary wave of the Euler equations, "
        "steady, computed in-repo (Dutykh & Clamond 2014); 'boussinesq': the paper's Eq. 24-26 "
        "(not steady: it reshapes as it travels); 'grimshaw': Grimshaw's (1971) third order; "
        "'sgn_exact': the exact Serre-Green-Naghdi solitary wave (Serre 1953)",
    )
    height_m: float = Field(ge=1e-12, le=1e3, description="wave height h_w")
    depth_m: float = Field(ge=1e-3, le=1e4, description="still water depth d_w over the flat bed")
    crest_x_m: float = Field(0.0, ge=-1e5, le=1e5, description="crest position at t = 0")


class DomainSection(_Section):
    length_m: float = Field(ge=0.1, le=1e5,
                            description="x extent of the fluid domain from the inlet")
    seabed_thickness_m: float = Field(2.0, ge=1e-3, le=1e3,
                                      description="thickness of the fixed base block")


class BeachSection(_Section):
    """A plain impermeable slope 1:S rising from toe_x_m (run-up validation)."""

    toe_x_m: float = Field(ge=0, le=1e5)
    slope: float = Field(ge=1e-3, le=1e4,
                         description="S of the slope 1:S (horizontal over vertical)")
    crest_height_m: float = Field(ge=1e-3, le=1e4,
                                  description="height of the beach top above the seabed")


class MoundSection(_Section):
    """Rubble mound the caisson stands on: trapezoid with berms in front and behind."""

    height_m: float = Field(ge=1e-3, le=1e3)
    seaward_slope: float = Field(ge=1e-3, le=1e3, description="S of the seaward slope 1:S")
    shoreward_slope: float = Field(ge=1e-3, le=1e3, description="S of the shoreward slope 1:S")
    seaward_berm_m: float = Field(ge=0, le=1e4, description="crest width seaward of the caisson")
    shoreward_berm_m: float = Field(ge=0, le=1e4,
                                    description="crest width shoreward of the caisson")


class PorousLayerSection(_Section):
    """Porous armour layer on the seaward berm and slope of the mound; its resistance law is
    stated in services/scene/porous.py (van Gent 1995, or the paper's Eq. 4-5 and 8)."""

    thickness_m: float = Field(ge=1e-3, le=1e3,
                               description="layer thickness (vertical on the berm)")
    porosity: float = Field(ge=0.01, lt=1, description="n = V_f / V")
    d50_m: float = Field(ge=1e-5, le=100.0, description="mean diameter of the armour material")
    law: Literal["van_gent", "paper"] = Field(
        "van_gent",
        description="'van_gent': van Gent's (1995) extended Forchheimer law for the superficial "
        "velocity; 'paper': the paper's Eq. 4-5 applied to the pore velocity as in its Eq. 8 "
        "(inconsistent porosity factors, kept to reproduce the paper)",
    )
    mu1: float = Field(1000.0, ge=0, le=1e6, description="linear drag coefficient: van Gent's "
                       "alpha (mu_1 of Eq. 4)")
    mu2: float = Field(1.1, ge=0, le=1e3, description="nonlinear drag coefficient: van Gent's "
                       "beta (mu_2 of Eq. 5)")
    keulegan_carpenter: float | None = Field(
        None, ge=1e-6, le=1e6, description="KC = T_o U_M / (n D50); None: from the largest "
        "superficial velocity in the layer under the incident wave",
    )
    added_mass_gamma: float = Field(
        0.34, ge=0, le=10.0,
        description="van Gent's (1995) gamma: C_A = gamma (1 - n) / n (law van_gent)"
    )
    added_mass_CA: float = Field(0.34, ge=0, le=10.0, description="C_A of Eq. 8 (law paper)")


class CaissonSection(_Section):
    height_m: float = Field(ge=1e-3, le=1e3, description="caisson height h_c")
    width_m: float = Field(ge=1e-3, le=1e4, description="caisson width (x extent)")
    position_over_height: float = Field(
        ge=1e-4, le=1e5,
        description="x of the seaward face divided by the caisson height (paper: 15.96)"
    )
    fixed: bool = Field(False, description="a fixed wall (validation) instead of a DDA block")
    material: str = "concrete"


class ArmourSection(_Section):
    """Shoreward armour units behind the caisson (paper section 4.3, Fig. 15-16)."""

    count: int = Field(ge=0, le=200)
    shape: Literal["cube", "accropod", "tetrapod"] = "cube"
    size_m: float = Field(ge=1e-9, le=100.0, description="unit height H (cube: side)")
    material: str = "concrete"
    layout: Literal["pyramid", "row", "slope"] = Field(
        "pyramid", description="pyramid/row: rows stacked against the caisson's rear face on "
        "the shoreward berm; slope: one layer along the ground from the rear face over the "
        "berm and down the shoreward slope to the seabed (where the overtopping water lands)"
    )
    gap_m: float = Field(0.01, ge=0, le=100.0, description="clearance between units at the start")
    # a TOML array [x, y] is taken as the pair (strict mode alone would want a tuple)
    positions_m: list[Annotated[tuple[float, float], Field(strict=False)]] | None = Field(
        None, description="explicit centroid positions instead of a layout"
    )
    rotations_deg: list[float] | None = Field(None, description="rotation of each unit")


class MaterialSection(_Section):
    density_kg_m3: float = Field(ge=1.0, le=1e5)
    young_modulus_Pa: float = Field(ge=1.0, le=1e13)
    poisson_ratio: float = Field(ge=0, lt=0.5)


class ContactSection(_Section):
    """Joint properties: Mohr-Coulomb friction, and the bonds (concrete placed between units,
    section 4.3): cohesion and tension cut-off of the bonded joints."""

    friction_coefficient: float = Field(0.6, ge=0, le=10, description="tan(phi)")
    cohesion_Pa: float = Field(0.0, ge=0, le=1e10, description="cohesion C of a bonded joint")
    tensile_strength_Pa: float = Field(
        0.0, ge=0, le=1e10,
        description="tensile strength sigma_t of a bonded joint, <= C cot(phi)",
    )
    bonded_joints: Literal["armour", "all"] | Annotated[list[str], Field(max_length=10_000)] = (
        Field(
            "armour",
            description="joints bonded when C or sigma_t > 0: 'armour' (every joint of an "
            "armour unit with another unit or the mound/seabed), 'all' (every joint, the "
            "caisson's too) or a list of 'blockA/blockB' names (e.g. 'unit1/mound')",
        )
    )
    bond_distance_m: float = Field(
        0.015, gt=0, le=0.5,
        description="contacts closer than this at the start (after settling) are bonded; a "
        "little above the scene's placement clearance (units 5 mm above their support, "
        "armour.gap_m = 1 cm apart)",
    )
    bond_point_length_m: float = Field(
        0.1, gt=0, le=10.0,
        description="bond length of a point contact (a tip or corner on a face: the width of "
        "the concrete placed there); face contacts bond over their overlap",
    )


class GaugesSection(_Section):
    names: list[str] = Field(default_factory=lambda: ["P1", "P2", "P3", "P4", "P5"])
    x_over_caisson_height: list[float] | None = Field(
        None, description="gauge x / h_c (paper: 2, 11, 13, 14, 15.5)"
    )
    x_m: list[float] | None = Field(None, description="gauge x in metres")


class ProbesSection(_Section):
    spacing_m: float = Field(0.5, ge=1e-9, le=1e3,
                             description="largest probe spacing ds along an edge")


class OutputSection(_Section):
    dir: str = Field("", description="output directory; empty: out/<meta.name>")


class Scenario(_Section):
    """The whole scenario file."""

    meta: MetaSection
    water: WaterSection = WaterSection()
    wave: WaveSection
    domain: DomainSection
    beach: BeachSection | None = None
    mound: MoundSection | None = None
    porous_layer: PorousLayerSection | None = None
    caisson: CaissonSection | None = None
    armour: ArmourSection | None = None
    materials: dict[str, MaterialSection] = Field(
        default_factory=lambda: {
            "concrete": MaterialSection(
                density_kg_m3=2400.0, young_modulus_Pa=50e9, poisson_ratio=0.30
            )
        }
    )
    contact: ContactSection = ContactSection()
    gauges: GaugesSection = GaugesSection()
    probes: ProbesSection = ProbesSection()
    fluid: FluidSettings = FluidSettings()
    dda: DdaSettings = DdaSettings()
    coupling: CouplingSettings = CouplingSettings()
    output: OutputSection = OutputSection()

    def caisson_x(self) -> float | None:
        """x of the caisson's seaward face, m."""
        if self.caisson is None:
            return None
        return self.caisson.position_over_height * self.caisson.height_m

    def gauge_x(self) -> list[float]:
        g = self.gauges
        if g.x_m is not None:
            return list(g.x_m)
        if g.x_over_caisson_height is not None and self.caisson is not None:
            return [r * self.caisson.height_m for r in g.x_over_caisson_height]
        return []


def _block_names(sc: Scenario) -> set[str]:
    """Names of the blocks the scene builder makes from this scenario."""
    names = {"seabed"}
    if sc.beach is not None:
        names.add("beach")
    if sc.mound is not None:
        names.add("mound")
    if sc.caisson is not None:
        names.add("caisson")
    if sc.armour is not None:
        names |= {f"unit{i + 1}" for i in range(sc.armour.count)}
    return names


def check_scenario(sc: Scenario) -> list[ScenarioError]:
    """Cross-field checks: physically impossible or self-contradicting combinations."""
    errs: list[ScenarioError] = []

    def err(key: str, msg: str) -> None:
        errs.append(ScenarioError(key, msg))

    w = sc.wave
    if w.height_m / w.depth_m > SOLITARY_BREAKING_LIMIT:
        err(
            "wave.height_m",
            f"got {w.height_m} m on a depth of {w.depth_m} m (H/d = {w.height_m / w.depth_m:.3f}); "
            f"expected H/d <= {SOLITARY_BREAKING_LIMIT}, the breaking limit of a solitary wave",
        )
    length = sc.domain.length_m
    if w.crest_x_m > length:
        err("wave.crest_x_m", f"got {w.crest_x_m} m; expected inside the domain [<= {length} m]")

    # Structures along x.
    if sc.beach is not None:
        b = sc.beach
        if b.toe_x_m >= length:
            err("beach.toe_x_m", f"got {b.toe_x_m} m; expected < domain.length_m = {length} m")
        if b.crest_height_m <= w.depth_m:
            err(
                "beach.crest_height_m",
                f"got {b.crest_height_m} m; expected above the still water depth {w.depth_m} m "
                "(run-up needs a dry beach)",
            )
        if sc.mound is not None or sc.caisson is not None:
            err("beach", "a plain beach cannot be combined with a mound or a caisson")

    if sc.porous_layer is not None:
        if sc.mound is None:
            err("porous_layer", "a porous armour layer needs a [mound] to lie on")
        elif sc.porous_layer.thickness_m > sc.mound.height_m:
            err(
                "porous_layer.thickness_m",
                f"got {sc.porous_layer.thickness_m} m; expected at most the mound height "
                f"{sc.mound.height_m} m",
            )

    if sc.mound is not None and sc.caisson is None:
        err("mound", "a mound is the caisson's foundation: add a [caisson] section")

    if sc.caisson is not None:
        c = sc.caisson
        x0 = c.position_over_height * c.height_m
        base = sc.mound.height_m if sc.mound is not None else 0.0
        if x0 + c.width_m > length:
            err(
                "caisson.position_over_height",
                f"the caisson spans x = {x0:.2f}..{x0 + c.width_m:.2f} m; expected inside the "
                f"domain 0..{length} m",
            )
        if c.material not in sc.materials:
            err("caisson.material", f"got '{c.material}'; expected one of {sorted(sc.materials)}")
        if base + c.height_m <= w.depth_m:
            err(
                "caisson.height_m",
                f"the crest is at y = {base + c.height_m} m, below the still water level "
                f"{w.depth_m} m: expected a caisson whose crest is above water",
            )
        if base >= w.depth_m:
            err("mound.height_m",
                f"got {base} m; expected below the still water depth {w.depth_m} m")
        if sc.mound is not None:
            m = sc.mound
            toe = x0 - m.seaward_berm_m - m.seaward_slope * m.height_m
            heel = x0 + c.width_m + m.shoreward_berm_m + m.shoreward_slope * m.height_m
            if toe < 0:
                err(
                    "mound.seaward_slope",
                    f"the mound toe falls at x = {toe:.2f} m, seaward of the inlet: expected >= 0",
                )
            if heel > length:
                err(
                    "mound.shoreward_slope",
                    f"the mound ends at x = {heel:.2f} m; expected inside the domain "
                    f"(domain.length_m = {length} m)",
                )
            if w.crest_x_m > toe:
                err("wave.crest_x_m", f"got {w.crest_x_m} m; expected seaward of the mound toe")

    if sc.armour is not None and sc.armour.count > 0:
        a = sc.armour
        if sc.caisson is None:
            err("armour", "shoreward armour units are placed behind a caisson: add [caisson]")
        if a.material not in sc.materials:
            err("armour.material", f"got '{a.material}'; expected one of {sorted(sc.materials)}")
        if a.positions_m is not None and len(a.positions_m) != a.count:
            err(
                "armour.positions_m",
                f"got {len(a.positions_m)} positions; expected armour.count = {a.count}",
            )
        if a.rotations_deg is not None and len(a.rotations_deg) != a.count:
            err(
                "armour.rotations_deg",
                f"got {len(a.rotations_deg)} rotations; expected armour.count = {a.count}",
            )

    c = sc.contact
    if isinstance(c.bonded_joints, list):
        names = _block_names(sc)
        for i, pair in enumerate(c.bonded_joints):
            parts = pair.split("/")
            if len(parts) != 2 or any(p not in names for p in parts) or parts[0] == parts[1]:
                err(f"contact.bonded_joints[{i}]",
                    f"got '{pair}'; expected 'blockA/blockB' with two of {sorted(names)}")
    if c.tensile_strength_Pa > 0:
        phi = math.atan(c.friction_coefficient)
        cap = math.inf if phi == 0 else c.cohesion_Pa / math.tan(phi)
        if c.tensile_strength_Pa > cap * (1 + 1e-12):
            err(
                "contact.tensile_strength_Pa",
                f"got {c.tensile_strength_Pa:g} Pa; expected sigma_t <= C cot(phi) = {cap:g} Pa "
                "(Mohr-Coulomb with tension cut-off, paper section 4.3)",
            )

    g = sc.gauges
    if g.x_m is not None and g.x_over_caisson_height is not None:
        err("gauges", "give either x_m or x_over_caisson_height, not both")
    xs = sc.gauge_x()
    if g.x_m is None and g.x_over_caisson_height is not None and sc.caisson is None:
        err("gauges.x_over_caisson_height", "needs a [caisson]; give gauges.x_m instead")
    if xs and len(xs) != len(g.names):
        err("gauges.names", f"got {len(g.names)} names for {len(xs)} gauge positions")
    if len(set(g.names)) != len(g.names):
        err("gauges.names", f"got {g.names}; expected distinct names")
    # Gauges may stand behind the caisson: openfoam carries the water there; the reduced
    # models (which end at the wall) read the harbour at rest, and refuse the scene where
    # overtopping water would reach such a gauge (the fluid models' validity envelopes).
    for i, x in enumerate(xs):
        key = "gauges.x_m" if g.x_m is not None else "gauges.x_over_caisson_height"
        if not 0 <= x <= length:
            err(f"{key}[{i}]", f"gauge at x = {x:.2f} m; expected inside the domain 0..{length} m")

    if sc.coupling.window_s > sc.coupling.duration_s:
        err("coupling.window_s", f"got {sc.coupling.window_s} s; expected <= coupling.duration_s")
    if sc.dda.min_time_step_s > sc.dda.time_step_s:
        err("dda.min_time_step_s", "expected <= dda.time_step_s")
    if not errs:  # the work the scenario asks for (cells, probes, steps), bounded
        from services.scene.limits import work_errors

        errs += work_errors(sc)
    return errs
