"""What every coupling algorithm shares: the pair of guarded units, the accepted interface
state between windows, and the result of one window. An algorithm steps units; it knows
nothing of logging, progress or transports."""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field

import numpy as np

from orchestrator.guard import GuardedUnit
from services.protocol.unit import POSE, PRESSURE


@dataclass
class Coupled:
    """The two units and the interface state accepted at the end of the last window."""

    fluid: GuardedUnit
    dda: GuardedUnit
    pose: np.ndarray  # (n_blocks, 3) accepted pose at the end of the last window
    pose_prev: np.ndarray  # the one before (for the predictor)
    pressure: np.ndarray | None = None  # last accepted fluid pressure (None before window 0)
    fluid_out: dict[str, np.ndarray] = field(default_factory=dict)

    def step_fluid(self, t: float, dt: float, pose: np.ndarray) -> dict[str, np.ndarray]:
        return self.fluid.step(t, dt, {POSE: pose})

    def step_dda(self, t: float, dt: float, pressure: np.ndarray) -> dict[str, np.ndarray]:
        return self.dda.step(t, dt, {PRESSURE: pressure})


@dataclass
class WindowResult:
    """Accepted outputs of one window."""

    fluid_out: dict[str, np.ndarray]  # pressure, eta, velocity at t + dt
    dda_out: dict[str, np.ndarray]  # pose at t + dt
    pose_in: np.ndarray  # pose the fluid was driven with
    pressure_in: np.ndarray  # pressure the DDA was driven with
    pressure_from: int  # index of the window whose fluid pressure drove the DDA
    iterations: int = 1
    residual_pose: float = 0.0
    residual_pressure: float = 0.0
    converged: bool = True
    overlap_s: float = 0.0  # time both units were stepping at once (counted in both)


class CouplingAlgorithm(ABC):
    """Advances both units over one window [t, t + dt] and returns the accepted result."""

    name: str = ""

    @abstractmethod
    def advance(self, c: Coupled, index: int, t: float, dt: float) -> WindowResult: ...

    def accept(self, c: Coupled, res: WindowResult) -> None:
        """Make `res` the interface state the next window starts from."""
        c.pose_prev = c.pose
        c.pose = res.dda_out[POSE]
        c.pressure = res.fluid_out[PRESSURE]
        c.fluid_out = res.fluid_out
