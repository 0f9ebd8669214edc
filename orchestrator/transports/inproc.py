"""In-process transport: the unit objects live in the orchestrator's process (the default,
and the fastest: a step is a method call)."""

from __future__ import annotations

from services.protocol.unit import Unit


def make_fluid(model: str | None = None) -> Unit:
    from services.fluid.unit import FluidUnit

    return FluidUnit(model)


def make_dda() -> Unit:
    from services.dda.unit import DdaUnit

    return DdaUnit()
