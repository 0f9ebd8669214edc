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
        return zmq_units(settings or CouplingSettings(), fluid_model)
    if transport == "fmu":
        if scene is None:
            raise ValueError("the fmu transport builds its FMUs for a scene: pass scene=")
        return fmu_units(scene, fluid_model)
    raise ScenarioError("coupling.transport", f"got {transport!r}; expected inproc, zmq or fmu")


def zmq_units(cs: CouplingSettings, fluid_model: str | None = None) -> tuple[Unit, Unit]:
    """ZmqUnit clients of the two services named by coupling.fluid_endpoint / dda_endpoint,
    with CURVE keys from coupling.keys_dir (else $COSIM_KEYS_DIR, else none). Each service
    must answer a ping within PING_S and hold no other orchestrator's lease: a missing or busy
    service is one clear error naming its key, before anything of the run is written."""
    from services.protocol.client import ZmqUnit
    from services.protocol.keys import keys_dir
    from services.protocol.unit import UnitError

    keys = keys_dir(cs.keys_dir or None)
    opts = {"model": fluid_model} if fluid_model else {}
    units: list[ZmqUnit] = []
    try:
        for name, key, endpoint in (("fluid", "fluid_endpoint", cs.fluid_endpoint),
                                    ("dda", "dda_endpoint", cs.dda_endpoint)):
            try:
                unit = ZmqUnit(endpoint, name, timeout_s=PING_S,
                               options=opts if name == "fluid" else None, keys_dir=keys)
                units.append(unit)
                info = unit.ping(timeout_s=PING_S)
            except UnitError as exc:
                k = "keys_dir" if "key file" in str(exc) or "holds no" in str(exc) else key
                raise ScenarioError(f"coupling.{k}", str(exc)) from None
            if info.get("protocol") != 2:
                raise ScenarioError(f"coupling.{key}", f"the service at {endpoint} speaks "
                                    f"protocol {info.get('protocol', 1)!r}; expected 2")
            if info.get("name") != name:
                raise ScenarioError(f"coupling.{key}", f"the service at {endpoint} serves the "
                                    f"{info.get('name')!r} unit; expected {name!r}")
            if info.get("leased"):
                raise ScenarioError(f"coupling.{key}", f"the {name} service at {endpoint} is "
                                    "busy: it is serving another orchestrator (one run at a "
                                    "time per service); wait for that run or start another "
                                    "service")
    except BaseException:
        for u in units:
            u.close()
        raise
    for unit in units:
        unit.timeout_s = cs.timeout_s
    return units[0], units[1]


def fmu_units(scene: Scene, fluid_model: str | None = None) -> tuple[Unit, Unit]:
    """Both units as FMI 2.0 co-simulation FMUs (fmus.build) built for this scene into a
    temporary directory, stepped through fmpy (fmus.host.FmuUnit), one instance of each in
    this process (the FMUs allow several per process)."""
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
