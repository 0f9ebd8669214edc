"""The fluid unit (Unit contract of DESIGN.md) over the reduced wave models.

FluidUnit(model) with model None (use scenario.fluid.model), "auto" (the cheapest model valid
for the scene, models/validity.py), "analytic" or "sgn". Input `pose` (n_blocks, 3): with
two-way coupling the SGN wall follows the caisson's dx; ignored in one-way mode. Outputs at
t + dt: `pressure` at the probe points (pressure.py states the assumptions), `eta` and
`velocity` (depth-averaged u, w) at the gauges.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from services.fluid.models.validity import check_model, choose_model, warnings
from services.fluid.pressure import ProbeLayout
from services.protocol.state import StateError, pack_state, unpack_state
from services.protocol.unit import (
    ETA,
    OVERTOPPING,
    POSE,
    PRESSURE,
    VELOCITY,
    Port,
    Ports,
    UnitError,
)
from services.scene.errors import ScenarioError
from services.scene.model import Scene

REDUCED = ("analytic", "sgn")
MODELS = (*REDUCED, "openfoam")


def _model_class(name: str):
    if name == "analytic":
        from services.fluid.models.analytic import AnalyticModel

        return AnalyticModel
    if name == "openfoam":
        from services.fluid.models.openfoam.model import OpenFoamModel

        return OpenFoamModel
    from services.fluid.models.sgn import SGNModel

    return SGNModel


class FluidUnit:
    """Fluid unit; see the module docstring."""

    def __init__(self, model: str | None = None) -> None:
        self.requested = model
        self.model_name: str | None = None
        self.impl = None
        self.scene: Scene | None = None

    def setup(self, scene: Scene) -> Ports:
        name = self.requested or scene.scenario.fluid.model
        if name == "auto":
            name = choose_model(scene)
        if name not in MODELS:
            raise ScenarioError("fluid.model", f"got {name!r}; expected one of "
                                f"auto, {', '.join(MODELS)}")
        check_model(name, scene)
        self.two_way = scene.scenario.coupling.mode == "two-way"
        self.impl = _model_class(name)(scene, two_way=self.two_way)
        self.model_name = name
        self.scene = scene
        self.layout = ProbeLayout(scene)
        self.n_blocks = scene.n_blocks
        n_p, n_g = scene.probes.count, scene.gauges.count
        info = {"model": name}
        notes = warnings(name, scene)
        if notes:
            info["warnings"] = "; ".join(notes)
        self.info = info
        outputs = (
            Port(PRESSURE, (n_p,), "Pa", "gauge pressure at the probe points"),
            Port(ETA, (n_g,), "m", "free-surface elevation at the gauges"),
            Port(VELOCITY, (n_g, 2), "m/s", "depth-averaged velocity (u, w) at the gauges"),
        )
        self.resolves_overtopping = hasattr(self.impl, "overtopping")
        if self.resolves_overtopping:
            outputs += (Port(OVERTOPPING, (2,), "m^3/s/m, m^3/m",
                             "discharge over the caisson crest and the overtopped volume"),)
        return Ports(
            inputs=(Port(POSE, (scene.n_blocks, 3), "m, m, rad",
                         "block centroid displacement dx, dy and rotation"),),
            outputs=outputs,
            info=info,
        )

    def _require(self):
        if self.impl is None:
            raise UnitError("fluid", "step/save/restore called before setup")
        return self.impl

    def step(self, t: float, dt: float, inputs: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        impl = self._require()
        if not dt > 0:
            raise UnitError("fluid", f"step needs dt > 0, got {dt}")
        wall_dx = None
        scene = self.scene
        if self.two_way and scene.wall is not None and POSE in inputs:
            pose = np.asarray(inputs[POSE], dtype=float)
            if pose.shape != (self.n_blocks, 3):
                raise UnitError("fluid", f"pose has shape {pose.shape}; expected "
                                f"({self.n_blocks}, 3)")
            wall_dx = float(pose[scene.wall.block, 0])
        try:
            impl.advance(float(t), float(dt), wall_dx)
        except FloatingPointError as exc:
            raise UnitError("fluid", f"{self.model_name} model diverged: {exc}") from exc
        return self.outputs()

    def outputs(self) -> dict[str, np.ndarray]:
        impl = self._require()
        gx = self.scene.gauges.x
        # A model that samples every probe itself (OpenFOAM: the caisson's front and crest)
        # gives them directly; the 1D models give a wall profile that the layout spreads.
        probe = getattr(impl, "probe_pressure", None)
        out = {
            PRESSURE: probe() if probe is not None else self.layout.assemble(impl.wall_pressure),
            ETA: np.asarray(impl.eta_at(gx), dtype=float).reshape(len(gx)),
            VELOCITY: np.asarray(impl.velocity_at(gx), dtype=float).reshape(len(gx), 2),
        }
        if self.resolves_overtopping:
            out[OVERTOPPING] = np.asarray(impl.overtopping(), dtype=float).reshape(2)
        elif self.scene.wall is not None:
            # The reduced models end at the caisson face and treat it as infinitely high: the
            # water behind it stays at rest (validity.py refuses scenes where that matters).
            behind = gx >= self.scene.wall.x
            out[ETA][behind] = 0.0
            out[VELOCITY][behind] = 0.0
        return out

    def save(self) -> bytes:
        """The model's state as data (services.protocol.state: msgpack of arrays and scalars,
        never a pickle), for rollback in-process, in an FMU or over the wire."""
        impl = self._require()
        return pack_state("fluid", {"model": self.model_name, "state": impl.get_state()})

    def restore(self, state: bytes) -> None:
        """Take over a state from `save()`; the model checks it against its own layout, so
        bytes that are not one of its states raise UnitError and change nothing."""
        impl = self._require()
        try:
            data = unpack_state(state, "fluid")
            if set(data) != {"model", "state"}:
                raise StateError("expected the keys model, state")
            if data["model"] != self.model_name:
                raise StateError(f"a state of model {data['model']!r} cannot be restored "
                                 f"into {self.model_name!r}")
            impl.set_state(data["state"])
        except StateError as exc:
            raise UnitError("fluid", f"restore: {exc}") from None

    def close(self) -> None:
        close = getattr(self.impl, "close", None)
        if close is not None:
            close()
        self.impl = None
