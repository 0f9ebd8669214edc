"""Scenario section [dda]: numerical settings of the DDA solid unit (owned by services.dda)."""

from __future__ import annotations

from collections.abc import Iterable
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field


class DdaSettings(BaseModel):
    """Numerical parameters of the DDA block solver (Shi 1992; paper Table 1 for the penalty)."""

    model_config = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False)

    penalty_N_per_m: float = Field(
        2e8, ge=1.0, le=1e15,
        description="contact penalty spring P (Eq. 21), N/m; a warning (penalty_warning) says "
        "when it lets the heaviest block sink more than 1 mm into its support",
    )
    shear_penalty_ratio: float = Field(
        1.0, ge=1e-6, le=10.0, description="shear spring / normal spring P (Shi: 1 or 1/(2(1+nu)))"
    )
    time_step_s: float = Field(1e-3, ge=1e-9, le=1.0, description="largest DDA time step, s")
    min_time_step_s: float = Field(1e-7, ge=1e-12, le=1.0,
                                   description="smallest step before giving up, s")
    max_displacement_ratio: float = Field(
        0.01, ge=1e-6, le=0.5, description="largest displacement per step / block size (Shi's g2)"
    )
    open_close_max_iterations: int = Field(
        12, ge=1, le=200, description="open-close iterations before the step is cut"
    )
    plane: Literal["stress", "strain"] = Field("strain", description="plane stress or strain")
    contact_range_ratio: float = Field(
        0.02, ge=1e-6, le=0.5, description="contact search distance / block size"
    )
    open_close_tolerance_ratio: float = Field(
        1e-7, ge=0, le=1e-2,
        description="hysteresis of the open/close switch, as a fraction of the block size",
    )
    angle_tolerance_deg: float = Field(
        3.0, ge=0, le=30.0,
        description="angle within which a vertex counts as lying flat on an edge (contact test)",
    )
    step_growth: float = Field(
        1.25, ge=1.0, le=4.0, description="factor by which a cut time step grows back per step"
    )
    velocity_ratio: float = Field(
        1.0, ge=0, le=1.0, description="Shi's dynamic ratio: 1 fully dynamic, 0 static relaxation"
    )
    max_penetration_ratio: float = Field(
        0.5, gt=0, le=1.0,
        description="deepest contact penetration allowed, as a fraction of the contact range; "
        "beyond it the step is cut, and at the smallest step the run fails naming the blocks "
        "(a penalty too soft for the load would let a block sink through its support)",
    )
    contact_restitution: float | None = Field(
        None, ge=0, le=1.0,
        description="normal restitution e of a point impact, the same at any time step: "
        "impacts are stepped without numerical damping and a normal dashpot takes what e "
        "says (0: plastic, as Housner's rocking assumes; 1: elastic); unset: Eq. 17 as the "
        "paper states it, whose numerical damping makes the restitution depend on dt",
    )
    settle_s: float = Field(
        1.0, ge=0, le=100.0,
        description="static relaxation at set-up, before the first coupling window, under "
        "gravity and the still water's hydrostatic pressure (velocities zeroed each step: "
        "Shi's dynamic ratio 0), so the blocks start at rest on their supports and do not "
        "bounce when the wave arrives; 0: start as built",
    )
    settle_step_s: float = Field(
        0.05, ge=1e-9, le=1.0, description="time step of the static relaxation, s"
    )


# Static penetration of the heaviest block below which the penalty is taken as stiff enough.
PENETRATION_TARGET_M = 1e-3


def penalty_warning(penalty: float, blocks: Iterable, gravity: float) -> str | None:
    """The warning for a penalty P under which the heaviest movable block, resting on two
    corner contacts, sinks more than 1 mm into its support (static penetration W / (2 P),
    buoyancy left out), with the penalty that would keep it at 1 mm; None when P is stiffer.
    `blocks`: the scene's blocks (name, fixed, mass)."""
    movable = [b for b in blocks if not b.fixed]
    if not movable:
        return None
    heavy = max(movable, key=lambda b: b.mass)
    weight = heavy.mass * gravity
    sink = weight / (2.0 * penalty)
    if sink <= PENETRATION_TARGET_M:
        return None
    need = weight / (2.0 * PENETRATION_TARGET_M)
    return (f"dda.penalty_N_per_m = {penalty:.3g} N/m lets the heaviest block ({heavy.name}, "
            f"{weight / 1e6:.3g} MN/m) sink about {1e3 * sink:.1f} mm into its support "
            f"(W / 2P); under {1e3 * PENETRATION_TARGET_M:g} mm needs at least {need:.2g} N/m")
