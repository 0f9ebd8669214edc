"""Explicit (loosely coupled) schemes: one pass of each unit per window, no rollback.

Serial (Gauss-Seidel, fluid first): the fluid steps with the pose accepted at the end of the
last window, then the DDA steps with the pressure the fluid just produced. The fluid's load
lags the structure by one window, the classic staggered scheme that is unstable once the
fluid's added mass exceeds the structure's mass (Causin, Gerbeau & Nobile 2005).

Parallel (Jacobi): both units step from the last accepted state at once, the DDA with the
pressure of the previous window. Units in other processes (zmq) step concurrently; in-process
they run one after the other, with the same result. Window 0 has no previous pressure, so it
runs serially. (Step times of concurrent units overlap: each is its own begin-to-end time.)
"""

from __future__ import annotations

from orchestrator.coupling.base import Coupled, CouplingAlgorithm, WindowResult
from services.protocol.unit import POSE, PRESSURE


class SerialScheme(CouplingAlgorithm):
    name = "serial"

    def advance(self, c: Coupled, index: int, t: float, dt: float) -> WindowResult:
        pose_in = c.pose
        fo = c.step_fluid(t, dt, pose_in)
        p = fo[PRESSURE]
        do = c.step_dda(t, dt, p)
        return WindowResult(fo, do, pose_in, p, index)


class ParallelScheme(CouplingAlgorithm):
    name = "parallel"

    def advance(self, c: Coupled, index: int, t: float, dt: float) -> WindowResult:
        if c.pressure is None:
            return SerialScheme().advance(c, index, t, dt)
        pose_in, p_in = c.pose, c.pressure
        if c.fluid.can_overlap and c.dda.can_overlap:
            c.fluid.begin_step(t, dt, {POSE: pose_in})
            c.dda.begin_step(t, dt, {PRESSURE: p_in})
            fo = c.fluid.end_step()
            do = c.dda.end_step()
            (b1, e1), (b2, e2) = c.fluid.last_interval, c.dda.last_interval
            overlap = max(0.0, min(e1, e2) - max(b1, b2))
            return WindowResult(fo, do, pose_in, p_in, index - 1, overlap_s=overlap)
        fo = c.step_fluid(t, dt, pose_in)
        do = c.step_dda(t, dt, p_in)
        return WindowResult(fo, do, pose_in, p_in, index - 1)
