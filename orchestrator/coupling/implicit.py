"""Implicit (strongly coupled) scheme: per window, iterate fluid and DDA from saved states
until the interface is consistent.

Iteration k: restore both units to the start of the window, step the fluid with the pose
iterate x_k, the DDA with the fluid's pressure p_k, and get H(x_k), the DDA's pose. Converged
when both relative residuals are below the tolerance:

    |H(x_k) - x_k| / max(|H(x_k)|, POSE_FLOOR)  and  |p_k - p_{k-1}| / max(|p_k|, P_FLOOR).

The accepted state is that of the last iteration (no extra pass). In one-way mode the fluid
ignores the pose, so one pass is already the fixed point. Reaching `max_iterations` fails the
run with the residuals in the message.
"""

from __future__ import annotations

import numpy as np

from orchestrator.coupling.acceleration import make_accelerator
from orchestrator.coupling.base import Coupled, CouplingAlgorithm, WindowResult
from orchestrator.errors import SignalError
from services.protocol.unit import POSE, PRESSURE

POSE_FLOOR = 1e-6  # m or rad: poses below this are judged on absolute change
P_FLOOR = 1.0  # Pa


class ConvergenceError(SignalError):
    """The per-window iterations hit the cap."""


class ImplicitScheme(CouplingAlgorithm):
    name = "implicit"

    def __init__(
        self,
        acceleration: str = "aitken",
        tolerance: float = 1e-6,
        max_iterations: int = 50,
        initial_relaxation: float = 0.5,
        two_way: bool = True,
    ) -> None:
        self.acc = make_accelerator(acceleration, initial_relaxation)
        self.tolerance = tolerance
        self.max_iterations = max_iterations
        self.two_way = two_way

    def advance(self, c: Coupled, index: int, t: float, dt: float) -> WindowResult:
        if not self.two_way:
            fo = c.step_fluid(t, dt, c.pose)
            do = c.step_dda(t, dt, fo[PRESSURE])
            return WindowResult(fo, do, c.pose, fo[PRESSURE], index)
        s_fluid, s_dda = c.fluid.save(), c.dda.save()
        shape = c.pose.shape
        x = (2.0 * c.pose - c.pose_prev).ravel()  # linear predictor
        self.acc.reset()
        p_last: np.ndarray | None = None
        rp = rx = np.inf
        for k in range(1, self.max_iterations + 1):
            if k > 1:
                c.fluid.restore(s_fluid)
                c.dda.restore(s_dda)
            pose_in = x.reshape(shape)
            fo = c.step_fluid(t, dt, pose_in)
            p = fo[PRESSURE]
            do = c.step_dda(t, dt, p)
            hx = do[POSE].ravel()
            rx = float(np.linalg.norm(hx - x)) / max(float(np.linalg.norm(hx)), POSE_FLOOR)
            if p_last is not None:
                dp = float(np.linalg.norm(p - p_last))
                rp = dp / max(float(np.linalg.norm(p)), P_FLOOR)
            else:
                rp = 0.0 if rx < self.tolerance else np.inf
            if rx < self.tolerance and rp < self.tolerance:
                return WindowResult(fo, do, pose_in, p, index, k, rx, rp, True)
            p_last = p
            x = self.acc.update(x, hx)
        raise ConvergenceError(
            "coupling", "pose,pressure",
            f"implicit coupling ({self.acc.name}) did not converge in {self.max_iterations} "
            f"iterations: pose residual {rx:.3g}, pressure residual {rp:.3g}, tolerance "
            f"{self.tolerance:g}; try a smaller coupling.window_s, a lower "
            f"coupling.initial_relaxation or coupling.acceleration = \"iqn-ils\"",
        )
