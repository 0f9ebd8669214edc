"""What one coupling window produced: the exchanged signals, the iteration count, the
interface residuals and the wall time spent in each unit. Algorithms fill it, observers read
it; neither knows the other."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class WindowRecord:
    """The accepted state at the end of window `index`, spanning [t, t + dt]."""

    index: int
    t: float
    dt: float
    pressure: np.ndarray  # (n_probes,) Pa, the fluid's pressure at t + dt
    eta: np.ndarray  # (n_gauges,) m
    velocity: np.ndarray  # (n_gauges, 2) m/s
    pose: np.ndarray  # (n_blocks, 3) dx, dy, rotation at t + dt
    pose_in: np.ndarray  # (n_blocks, 3) the pose the fluid unit was driven with
    pressure_from: int = -1  # window whose fluid pressure drove the DDA (lagged in Jacobi)
    iterations: int = 1
    residual_pose: float = 0.0
    residual_pressure: float = 0.0
    converged: bool = True
    contacts: dict[str, np.ndarray] | None = None
    wall: dict[str, float] = field(default_factory=dict)  # fluid, dda, save_restore, orchestrator
    overtopping: np.ndarray | None = None  # (2,) q (m^3/s per m), V (m^3 per m); openfoam only

    @property
    def t_end(self) -> float:
        return self.t + self.dt
