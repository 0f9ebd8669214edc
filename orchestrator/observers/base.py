"""The observer contract: told when a run starts, after every accepted window, and when the
run ends (however it ends). An observer never steps a unit."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

from orchestrator.record import WindowRecord
from services.scene.model import Scene


@dataclass
class RunInfo:
    scene: Scene
    scenario_text: str  # the resolved scenario as TOML (replay rebuilds the scene from it)
    n_windows: int
    window_s: float
    scheme: str
    mode: str
    units: dict[str, dict[str, str]] = field(default_factory=dict)  # unit -> Ports.info


@dataclass
class RunStatus:
    status: str  # "completed" | "failed" | "interrupted"
    windows: int  # completed windows
    message: str = ""
    unit: str = ""
    signal: str = ""
    window: int = -1
    wall_s: float = 0.0


class Observer(Protocol):
    def start(self, info: RunInfo) -> None: ...

    def window(self, rec: WindowRecord) -> None: ...

    def finish(self, status: RunStatus) -> None: ...
