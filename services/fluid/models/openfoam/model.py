"""The OpenFOAM model behind the fluid unit's model interface (advance, wall_pressure,
eta_at, velocity_at, get_state, set_state, plus probe_pressure and close).

One-way only: the mesh does not move with the caisson (DESIGN.md); a two-way scenario is
refused. Resolution: fluid.resolution (coarse / medium / fine) or the explicit
fluid.openfoam_near_cell_m / openfoam_far_cell_m (flume.cell_sizes). The flow is laminar
unless fluid.turbulence names a RAS model (kOmegaSST or kEpsilon: turbulence.py);
fluid.write_times_s writes the whole fields (k among them) at given scenario times.
The case is written under <output dir>/openfoam-case so a user can open it in ParaView after
the run (its log.checkMesh holds the mesh quality).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from services.fluid.models.openfoam.flume import cell_sizes
from services.fluid.models.openfoam.run import OpenFoamError, OpenFoamRun
from services.scene.errors import ScenarioError
from services.scene.model import Scene
from services.scene.paths import default_output_dir, inside


def case_directory(scene: Scene) -> Path:
    """The case folder, always inside the run's output folder (services.scene.paths)."""
    sc = scene.scenario
    out = default_output_dir(sc.output.dir, sc.meta.name)
    if sc.fluid.openfoam_case_dir:
        return inside(out, sc.fluid.openfoam_case_dir, "fluid.openfoam_case_dir")
    return out / "openfoam-case"


class OpenFoamModel:
    """interFoam run ahead in its own process, read window by window."""

    def __init__(self, scene: Scene, two_way: bool = False, case_dir: Path | None = None
                 ) -> None:
        if two_way:
            raise ScenarioError("coupling.mode", "the OpenFOAM model is one-way (its mesh does "
                                "not follow the caisson); use mode = \"one-way\", or the sgn "
                                "model for two-way coupling")
        sc = scene.scenario
        try:
            self.run = OpenFoamRun(scene, case_dir or case_directory(scene), cell_sizes(scene),
                                   sc.coupling.window_s, sc.coupling.duration_s,
                                   max_courant=min(sc.fluid.cfl, 0.9))
            self.run.prepare()
            self.run.start()
        except OpenFoamError as exc:
            raise ScenarioError("fluid.model", f"openfoam: {exc}") from None
        self.scene = scene
        self.t = 0.0
        self._t_reached = 0.0
        self._out = self.run.outputs_at(0.0)
        pr = scene.probes
        front = (np.flatnonzero((pr.block == scene.wall.block) & (pr.normals[:, 0] < -0.999))
                 if scene.wall is not None else np.zeros(0, dtype=int))
        self.front = front
        order = np.argsort(scene.probes.points[front, 1])
        self._front_y = scene.probes.points[front, 1][order]
        self._front_order = front[order]

    def advance(self, t: float, dt: float, wall_dx: float | None = None) -> None:
        self.t = t + dt
        self._t_reached = max(self._t_reached, self.t)
        try:
            self._out = self.run.outputs_at(self.t)
        except OpenFoamError as exc:
            raise FloatingPointError(str(exc)) from exc

    def probe_pressure(self) -> np.ndarray:
        """Gauge pressure at every probe of the scene (every block's patch sampled)."""
        return self._out["pressure"]

    def overtopping(self) -> np.ndarray:
        """[q, V]: discharge over the caisson's rear crest edge (m^3/s per m) at the current
        time and the volume overtopped since the start (m^3 per m)."""
        return self._out["overtopping"]

    def wall_pressure(self, y: np.ndarray) -> np.ndarray:
        p = self._out["pressure"][self._front_order]
        return np.interp(y, self._front_y, p, left=p[0] if len(p) else 0.0, right=0.0)

    def _at_gauges(self, x: np.ndarray, key: str) -> np.ndarray:
        gx = self.scene.gauges.x
        x = np.asarray(x, dtype=float)
        idx = [int(np.argmin(np.abs(gx - xi))) for xi in x.reshape(-1)]
        if any(abs(gx[i] - xi) > 1e-9 for i, xi in zip(idx, x.reshape(-1), strict=True)):
            raise ValueError("the OpenFOAM model samples the scene's gauges only")
        return self._out[key][idx]

    def eta_at(self, x: np.ndarray) -> np.ndarray:
        return self._at_gauges(x, "eta")

    def velocity_at(self, x: np.ndarray) -> np.ndarray:
        return self._at_gauges(x, "velocity")

    def get_state(self) -> dict:
        return {"t": self.t}

    def set_state(self, state: dict) -> None:
        """Rewind (or go forward again) to a time this run has already reached: the samples
        of interFoam up to there exist, so a restored time never waits on the solver."""
        from services.protocol.state import StateError, check_float, conform

        t = conform(state, self.get_state())["t"]
        t = check_float(t, "t", 0.0, self._t_reached)
        try:
            out = self.run.outputs_at(t)
        except OpenFoamError as exc:
            raise StateError(f"[t] no sample at t = {t:g} s: {exc}") from None
        self.t, self._out = t, out

    def close(self) -> None:
        self.run.close()
