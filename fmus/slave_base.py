"""The FMI 2.0 co-simulation slave that wraps any Unit (pythonfmu).

The FMU carries the resolved scenario (resources/scenario.toml) and which unit to build
(resources/unit.json: "factory" = "module:Class", "kwargs"). At instantiation it builds the
scene and the unit, and registers each array port as indexed scalars `pressure[0]..`
(FMI 2 has no arrays): inputs with setters, outputs with `initial = exact` (so that
`fmpy validate` accepts the model structure, FACTS.md). State get/set is the unit's own
save/restore, so a rollback restores the whole solver, not only the registered variables.
"""

from __future__ import annotations

import importlib
import json
from pathlib import Path
from typing import Any

import numpy as np
from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Real, String

from services.protocol.codec import decode, encode


def make_unit(spec: dict[str, Any]):
    """Build the unit named by a {"factory": "module:Class", "kwargs": {...}} spec."""
    module, _, cls = spec["factory"].partition(":")
    return getattr(importlib.import_module(module), cls)(**spec.get("kwargs", {}))


class UnitSlave(Fmi2Slave):
    """Base of the generated slaves; subclasses only give the class (model) name."""

    author = "breakwater-cosim"

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        from services.scene.builder import build_scene
        from services.scene.load import parse_scenario_text

        res = Path(self.resources)
        spec = json.loads((res / "unit.json").read_text())
        text = (res / "scenario.toml").read_text()
        self.description = spec.get("description", "breakwater-cosim unit")
        self.scene = build_scene(parse_scenario_text(text, "<fmu scenario>"), text)
        self.unit = make_unit(spec)
        self.ports = self.unit.setup(self.scene)
        self.inputs = {p.name: np.zeros(p.shape) for p in self.ports.inputs}
        self.outputs = {p.name: np.zeros(p.shape) for p in self.ports.outputs}
        self.error = ""
        self.register_variable(String(
            "last_error", causality=Fmi2Causality.local, variability=Fmi2Variability.discrete,
            description="why the last doStep failed (empty when it did not)",
            getter=lambda: self.error,
        ))
        for p in self.ports.inputs:
            flat = self.inputs[p.name].reshape(-1)
            for i in range(flat.size):
                self.register_variable(Real(
                    f"{p.name}[{i}]", causality=Fmi2Causality.input,
                    variability=Fmi2Variability.continuous, start=0.0,
                    description=f"{p.description} ({p.unit})" if i == 0 else None,
                    getter=lambda f=flat, i=i: float(f[i]),
                    setter=lambda v, f=flat, i=i: f.__setitem__(i, v),
                ))
        for p in self.ports.outputs:
            for i in range(self.outputs[p.name].size):
                self.register_variable(Real(
                    f"{p.name}[{i}]", causality=Fmi2Causality.output,
                    variability=Fmi2Variability.continuous, initial=Fmi2Initial.exact, start=0.0,
                    getter=lambda n=p.name, i=i: float(self.outputs[n].reshape(-1)[i]),
                ))

    def do_step(self, current_time: float, step_size: float) -> bool:
        self.error = ""
        try:
            out = self.unit.step(current_time, step_size, self.inputs)
        except Exception as exc:
            self.error = f"{type(exc).__name__}: {exc}"
            self.log(self.error, category="logStatusError")
            return False
        for name, value in out.items():
            if name in self.outputs:
                self.outputs[name] = np.asarray(value, dtype=float).reshape(
                    self.outputs[name].shape)
        return True

    def terminate(self) -> None:
        self.unit.close()

    # Whole-solver state for fmi2GetFMUstate / fmi2SetFMUstate / (de)serialisation.
    def _get_fmu_state(self) -> dict[str, Any]:
        return {"unit": self.unit.save(),
                "inputs": {k: v.copy() for k, v in self.inputs.items()},
                "outputs": {k: v.copy() for k, v in self.outputs.items()}}

    def _set_fmu_state(self, state: dict[str, Any]) -> None:
        self.unit.restore(state["unit"])
        for k, v in state["inputs"].items():
            self.inputs[k][...] = v
        for k, v in state["outputs"].items():
            self.outputs[k] = np.array(v)

    @staticmethod
    def _fmu_state_to_bytes(state: dict[str, Any]) -> bytes:
        return encode(state)

    @staticmethod
    def _fmu_state_from_bytes(state: bytes) -> dict[str, Any]:
        return decode(bytes(state))
