"""Scenario section [fluid]: which fluid model and its resolution (owned by services.fluid)."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field


class FluidSettings(BaseModel):
    """Fluid model choice; `auto` picks the cheapest model valid for the scene."""

    model_config = ConfigDict(extra="forbid")

    model: Literal["auto", "analytic", "sgn", "openfoam"] = Field("auto")
    cell_size_m: float = Field(0.5, gt=0, description="grid spacing of the fluid model, m")
    cfl: float = Field(0.4, gt=0, le=1.0, description="Courant number of the fluid model")
    proceed_outside_validity: bool = Field(
        False, description="run a model even where its validity envelope says it is not valid"
    )
