"""Transports: how the orchestrator reaches a unit. Every transport hands back objects that
follow the Unit contract, so the coupling algorithms never know which one is in use.

- `inproc`: the unit objects in this process;
- `zmq`: services.protocol.client.ZmqUnit, a REQ client of a unit served by
  `python -m services.fluid|dda --bind ENDPOINT`;
- `fmu`: FMI 2.0 FMUs built by fmus.build for the scene, stepped through fmpy."""

from __future__ import annotations

from collections.abc import Callable

from services.protocol.unit import Unit
from services.scene.errors import ScenarioError
from services.scene.model import Scene
from services.scene.settings_coupling import CouplingSettings

PING_S = 5.0  # a unit service that does not answer a ping within this is not there
FluidFactory = Callable[[str | None], Unit]
DdaFactory = Callable[[], Unit]


def open_units(
    transport: str, fluid_model: str | None = None,
    fluid_factory: FluidFactory | None = None, dda_factory: DdaFactory | None = None,
    settings: CouplingSettings | None = None, scene: Scene | None = None,
) -> tuple[Unit, Unit]:
    """(fluid, dda) unit objects for `transport`; factories override the defaults (tests)."""
    if transport == "inproc":
        from orchestrator.transports import inproc

        fluid = (fluid_factory or inproc.make_fluid)(fluid_model)
        dda = (dda_factory or inproc.make_dda)()
        return fluid, dda
    if transport == "zmq":
        from services.protocol.client import ZmqUnit
        from services.protocol.unit import UnitError

        cs = settings or CouplingSettings()
        opts = {"model": fluid_model} if fluid_model else {}
        # short timeouts until each service has answered a ping: a missing service fails fast
        units = (ZmqUnit(cs.fluid_endpoint, "fluid", timeout_s=PING_S, options=opts),
                 ZmqUnit(cs.dda_endpoint, "dda", timeout_s=PING_S))
        for unit, key in zip(units, ("fluid_endpoint", "dda_endpoint"), strict=True):
            try:
                unit.ping(timeout_s=PING_S)
            except UnitError as exc:
                for u in units:
                    u.close()
                raise ScenarioError(f"coupling.{key}", str(exc)) from None
        for unit in units:
            unit.timeout_s = cs.timeout_s
        return units
    if transport == "fmu":
        if scene is None:
            raise ValueError("the fmu transport builds its FMUs for a scene: pass scene=")
        return fmu_units(scene, fluid_model)
    raise ScenarioError("coupling.transport", f"got {transport!r}; expected inproc, zmq or fmu")


def fmu_units(scene: Scene, fluid_model: str | None = None) -> tuple[Unit, Unit]:
    """Both units as FMI 2.0 co-simulation FMUs (fmus.build) built for this scene into a
    temporary directory, stepped through fmpy (fmus.host.FmuUnit). pythonfmu allows one
    instance of a model per process, which is what one `cosim run` needs."""
    import atexit
    import shutil
    import tempfile

    from fmus.build import build_fmus
    from fmus.host import FmuUnit

    out = tempfile.mkdtemp(prefix="cosim_fmus_")
    atexit.register(shutil.rmtree, out, True)
    paths = build_fmus(scene, out, fluid_model)
    g = scene.gauges.count
    return (FmuUnit(paths["fluid"], "fluid", {"velocity": (g, 2)}),
            FmuUnit(paths["dda"], "dda", {"pose": (scene.n_blocks, 3)}))
