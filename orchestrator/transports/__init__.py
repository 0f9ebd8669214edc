"""Transports: how the orchestrator reaches a unit. Every transport hands back objects that
follow the Unit contract, so the coupling algorithms never know which one is in use.

`inproc` is built; `fmu` (pythonfmu + fmpy) and `zmq` (REQ/REP service) plug in here."""

from __future__ import annotations

from collections.abc import Callable

from services.protocol.unit import Unit
from services.scene.errors import ScenarioError

FluidFactory = Callable[[str | None], Unit]
DdaFactory = Callable[[], Unit]


def open_units(
    transport: str, fluid_model: str | None = None,
    fluid_factory: FluidFactory | None = None, dda_factory: DdaFactory | None = None,
) -> tuple[Unit, Unit]:
    """(fluid, dda) unit objects for `transport`; factories override the defaults (tests)."""
    if transport == "inproc":
        from orchestrator.transports import inproc

        fluid = (fluid_factory or inproc.make_fluid)(fluid_model)
        dda = (dda_factory or inproc.make_dda)()
        return fluid, dda
    raise ScenarioError(
        "coupling.transport",
        f"got {transport!r}; only 'inproc' is built so far (fmu and zmq come next)",
    )
