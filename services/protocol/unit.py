"""The Unit contract every solver implements (DESIGN.md): setup / step / save / restore / close.

A unit never knows whether it runs in-process, inside an FMU or behind a socket. Signals are
numpy float64 arrays in SI units; shapes are declared by `setup` as Ports.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

from services.scene.model import Scene


@dataclass(frozen=True)
class Port:
    """One signal: its name, array shape, SI unit and meaning."""

    name: str
    shape: tuple[int, ...]
    unit: str
    description: str = ""

    @property
    def size(self) -> int:
        return int(np.prod(self.shape)) if self.shape else 1


@dataclass(frozen=True)
class Ports:
    """What a unit reads and writes each step."""

    inputs: tuple[Port, ...] = ()
    outputs: tuple[Port, ...] = ()
    info: dict[str, str] = field(default_factory=dict)  # model name, version, ...

    def input(self, name: str) -> Port:
        return next(p for p in self.inputs if p.name == name)

    def output(self, name: str) -> Port:
        return next(p for p in self.outputs if p.name == name)


class UnitError(RuntimeError):
    """A unit failed; `unit` names it (e.g. "fluid", "dda")."""

    def __init__(self, unit: str, message: str) -> None:
        self.unit = unit
        super().__init__(f"unit '{unit}': {message}")


@runtime_checkable
class Unit(Protocol):
    """A co-simulation unit. `step` advances exactly from t to t + dt."""

    def setup(self, scene: Scene) -> Ports: ...

    def step(self, t: float, dt: float, inputs: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        ...

    def save(self) -> bytes: ...

    def restore(self, state: bytes) -> None: ...

    def close(self) -> None: ...


# Signal names shared by the units and the orchestrator (DESIGN.md, "Signals").
PRESSURE = "pressure"  # fluid -> dda, [n_probes] Pa, gauge pressure at probe points
POSE = "pose"  # dda -> fluid, [n_blocks, 3]: dx, dy (m), rotation (rad) of each block centroid
ETA = "eta"  # fluid diagnostic, [n_gauges] m, free-surface elevation above still water
VELOCITY = "velocity"  # fluid diagnostic, [n_gauges, 2] m/s
# fluid diagnostic, [2]: discharge over the caisson crest (m^3/s per m) and the volume
# overtopped since the start (m^3 per m); only from models that resolve overtopping
OVERTOPPING = "overtopping"
