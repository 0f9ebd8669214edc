"""Run interFoam for a scene and serve its samples window by window.

The OpenFOAM model is one-way (DESIGN.md): the mesh does not follow the blocks, so the
fluid never needs the DDA's poses and the solver runs ahead on its own process, writing a
sample of every probe at every coupling window; `outputs_at(t)` waits for the sample at t.
The fluid and the DDA therefore run concurrently on two cores, and a rollback (implicit
coupling) only rewinds which sample is read.

Time: the wave is written into the flume with its crest where its front has decayed to
1e-3 of its height at the inlet; OpenFOAM's time 0 is the scenario time at which the
scenario's wave has its crest there, so both clocks agree on when the wave hits the wall.
Before that time the caisson sees still water and the gauges the incident wave.
"""

from __future__ import annotations

import math
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
from foamlib import FoamFieldFile
from matplotlib.path import Path as PolyPath

from services.fluid.models.openfoam import case as foam_case
from services.fluid.models.openfoam.environment import foam_env, run_tool, unavailable_reason
from services.fluid.models.openfoam.fields import start_crest, wave_fields
from services.fluid.models.openfoam.probes import ProbeFile
from services.fluid.models.solitary import wave_of
from services.fluid.pressure import ProbeLayout
from services.scene.model import Scene
from services.scene.paths import fresh_dir


class OpenFoamError(RuntimeError):
    """interFoam could not be set up or stopped before the sample asked for."""


class OpenFoamRun:
    """One interFoam run of a scene, sampled at every coupling window."""

    def __init__(self, scene: Scene, case_dir: Path, dx: float, dy: float, window: float,
                 duration: float, max_courant: float = 0.5, timeout_s: float = 3600.0) -> None:
        why = unavailable_reason()
        if why:
            raise OpenFoamError(why)
        self.scene = scene
        self.case = Path(case_dir)
        self.window = window
        self.timeout_s = timeout_s
        self.geometry = foam_case.case_geometry(scene, dx, dy)
        wave = wave_of(scene)
        x_start = max(wave.x0, start_crest(wave))
        if x_start + 1.0 / wave.k > self.geometry.x_wall:
            raise OpenFoamError(
                f"the {wave.a:g} m solitary wave is {2 * start_crest(wave):.0f} m long and "
                f"does not fit in the {self.geometry.x_wall:.0f} m flume in front of the wall; "
                "lengthen the domain or move the caisson shoreward")
        self.t_offset = (x_start - wave.x0) / wave.c  # scenario time of OpenFOAM's t = 0
        self.wave = type(wave)(wave.theory, wave.a, wave.d, wave.g, x_start)
        self.incident = wave
        # One window past the end: the sample at the final time is written before the stop.
        self.end_time = max(window, duration - self.t_offset) + window
        self.max_courant = max_courant
        self._proc: subprocess.Popen | None = None
        self._classify_probes()

    # Geometry of the samples ----------------------------------------------------------
    def _classify_probes(self) -> None:
        sc, pr = self.scene, self.scene.probes
        wall = sc.wall
        on_wall = pr.block == (wall.block if wall is not None else -1)
        self.front = np.flatnonzero(on_wall & (pr.normals[:, 0] < -0.999))
        top = on_wall & (pr.normals[:, 1] > 0.999)
        self.top = np.flatnonzero(top) if self.geometry.overtopping else np.zeros(0, int)
        self._layout = ProbeLayout(sc)
        g = self.geometry
        self.gauge_bed = np.interp(sc.gauges.x, g.bottom[:, 0], g.bottom[:, 1])
        self.n_column = max(8, math.ceil((g.y_mid - float(g.bottom[:, 1].min())) / g.dy))
        self.air_point = np.array([0.5 * g.dx, g.y_top - 0.5 * g.dy])
        # Face centres of the caisson-front patch (a uniform column from the bottom to y_mid).
        y_b = float(g.bottom[-1, 1])
        h = (g.y_mid - y_b) / g.ny_low
        j = np.clip(np.floor((sc.probes.points[self.front, 1] - y_b) / h), 0, g.ny_low - 1)
        self._front_face_y = y_b + (j + 0.5) * h
        self._front_cell_h = h

    def _gauge_points(self) -> tuple[np.ndarray, np.ndarray]:
        g, sc = self.geometry, self.scene
        top = g.y_mid if not g.overtopping else g.y_top
        cols, vel = [], []
        for x, yb in zip(sc.gauges.x, self.gauge_bed, strict=True):
            dz = (top - yb) / self.n_column
            cols.append(np.column_stack([np.full(self.n_column, x),
                                         yb + dz * (np.arange(self.n_column) + 0.5)]))
            vel.append([x, yb + 0.5 * (sc.water.still_level - yb)])
        return (np.vstack(cols) if cols else np.zeros((0, 2))), np.array(vel).reshape(-1, 2)

    # Case set-up -----------------------------------------------------------------------
    def prepare(self) -> None:
        """Write the case, mesh it, mark the porous zone and write the initial wave."""
        fresh_dir(self.case, "fluid.openfoam_case_dir")  # replaces only a case cosim made
        (self.case / "0").mkdir()
        g = self.geometry
        foam_case.write_block_mesh(self.case, g)
        columns, vel = self._gauge_points()
        self._columns = columns
        functions = {}
        # The probes at the caisson's crest corner belong to both patches: nudge each set
        # onto its own face so patchProbes does not snap it to the other patch.
        wall_pts = np.vstack([self.scene.probes.points[self.front] - [0.0, 0.01 * g.dy],
                              self.scene.probes.points[self.top] + [0.01 * g.dx, 0.0]])
        if len(wall_pts):
            patches = ["caissonFront"] + (["caissonTop"] if len(self.top) else [])
            functions["wallPressure"] = {
                "type": "patchProbes", "libs": ['"libsampling.so"'], "patches": patches,
                "fields": ["p"], "probeLocations": [[x, y, 0.5] for x, y in wall_pts],
                "writeControl": "adjustableRunTime", "writeInterval": self.window,
            }
        points = np.vstack([columns, vel, self.air_point[None, :]])
        functions["gauges"] = {
            "type": "probes", "libs": ['"libsampling.so"'], "fields": ["alpha.water", "U", "p"],
            "probeLocations": [[x, y, 0.5] for x, y in points],
            "writeControl": "adjustableRunTime", "writeInterval": self.window,
        }
        foam_case.write_settings(self.case, self.scene, self.end_time, self.window,
                                 max_courant=self.max_courant, functions=functions)
        run_tool(["blockMesh"], self.case, "blockMesh")
        run_tool(["postProcess", "-func", "writeCellCentres", "-time", "0"], self.case,
                 "writeCellCentres")
        centres = np.asarray(FoamFieldFile(self.case / "0" / "C").internal_field, dtype=float)
        for extra in ("C", "Cx", "Cy", "Cz"):
            (self.case / "0" / extra).unlink(missing_ok=True)
        self.n_cells = len(centres)
        if self.scene.porous is not None:
            inside = PolyPath(self.scene.porous.polygon).contains_points(centres[:, :2])
            self.porous_cells = np.flatnonzero(inside)
            if len(self.porous_cells):
                foam_case.write_porosity(self.case, self.scene, self.porous_cells)
        alpha, u = wave_fields(centres, g, self.wave, self.scene.water.still_level)
        foam_case.write_initial_fields(self.case, g, alpha, u)

    def start(self) -> None:
        """Start interFoam in the background."""
        log = open(self.case / "log.interFoam", "w")
        self._proc = subprocess.Popen(["interFoam"], cwd=self.case, env=foam_env(), stdout=log,
                                      stderr=subprocess.STDOUT, start_new_session=True)
        log.close()
        pp = self.case / "postProcessing"
        n_wall = len(self.front) + len(self.top)
        self._wall = ProbeFile(pp / "wallPressure" / "0" / "p", n_wall) if n_wall else None
        n_pts = len(self._columns) + self.scene.gauges.count + 1
        self._alpha = ProbeFile(pp / "gauges" / "0" / "alpha.water", n_pts)
        self._u = ProbeFile(pp / "gauges" / "0" / "U", n_pts, vector=True)
        self._p = ProbeFile(pp / "gauges" / "0" / "p", n_pts)

    # Samples ---------------------------------------------------------------------------
    def _wait(self, tau: float) -> tuple[np.ndarray | None, np.ndarray, np.ndarray, np.ndarray]:
        tol = 1e-6 * max(self.window, 1e-3)
        files = [f for f in (self._wall, self._alpha, self._u, self._p) if f is not None]
        deadline = time.monotonic() + self.timeout_s
        while True:
            for f in files:
                f.poll()
            rows = [f.at(tau, tol) for f in files]
            if all(r is not None for r in rows):
                break
            if self._proc is not None and self._proc.poll() is not None:
                for f in files:
                    f.poll()
                rows = [f.at(tau, tol) for f in files]
                if all(r is not None for r in rows):
                    break
                raise OpenFoamError(f"interFoam stopped (exit {self._proc.returncode}) before "
                                    f"t = {tau + self.t_offset:.4g} s:\n{self.log_tail()}")
            if time.monotonic() > deadline:
                raise OpenFoamError(f"no interFoam sample for t = {tau + self.t_offset:.4g} s "
                                    f"within {self.timeout_s:g} s")
            time.sleep(0.002)
        if self._wall is None:
            return None, rows[0], rows[1], rows[2]
        return rows[0], rows[1], rows[2], rows[3]

    def log_tail(self, n: int = 12) -> str:
        log = self.case / "log.interFoam"
        if not log.exists():
            return ""
        return "\n".join(log.read_text(errors="replace").splitlines()[-n:])

    def outputs_at(self, t: float) -> dict[str, np.ndarray]:
        """pressure at the scene's probes, eta and velocity at the gauges, at scenario time t."""
        sc = self.scene
        rho, g_acc, swl = sc.water.density, sc.water.gravity, sc.water.still_level
        pr = sc.probes
        still = rho * g_acc * np.clip(swl - pr.points[:, 1], 0.0, None)
        tau = t - self.t_offset
        if tau <= 1e-9 * max(self.window, 1.0):
            eta = self.incident.eta(sc.gauges.x, t)
            u = np.column_stack([self.incident.u_mean(sc.gauges.x, t),
                                 np.zeros(sc.gauges.count)])
            return {"pressure": still, "eta": np.asarray(eta, float), "velocity": u}
        wall, alpha, uvec, pnt = self._wait(tau)
        n_col, ng = self.n_column, sc.gauges.count
        p_air = pnt[-1]  # pressure in the air under the top boundary: the reference
        pressure = still.copy()
        if wall is not None:
            rho_air = 1.0
            y = pr.points[np.r_[self.front, self.top], 1]
            gauge = wall - (p_air + rho_air * g_acc * (self.air_point[1] - y))
            front = gauge[: len(self.front)]
            # patchProbes returns the nearest face's value: move it hydrostatically from that
            # face centre to the probe where the face is under water.
            y_front = pr.points[self.front, 1]
            offset = self._front_face_y - y_front
            wet = front > 0.5 * rho * g_acc * self._front_cell_h
            pressure[self.front] = np.maximum(front + wet * rho * g_acc * offset, 0.0)
            pressure[self.top] = np.maximum(gauge[len(self.front):], 0.0)
        if len(self.front):
            # Base uplift and the still-water rest: the same layout the 1D models use, fed
            # with the sampled face profile; the sampled crest pressures are kept as they are.
            order = np.argsort(pr.points[self.front, 1])
            y_face, p_face = pr.points[self.front, 1][order], pressure[self.front][order]
            crest = pressure[self.top]
            pressure = self._layout.assemble(lambda y: np.interp(y, y_face, p_face))
            pressure[self.top] = crest
        eta = np.empty(ng)
        top = self.geometry.y_mid if not self.geometry.overtopping else self.geometry.y_top
        for k in range(ng):
            col = alpha[k * n_col:(k + 1) * n_col]
            dz = (top - self.gauge_bed[k]) / n_col
            eta[k] = self.gauge_bed[k] + float(np.clip(col, 0, 1).sum()) * dz - swl
        vel = uvec[n_col * ng: n_col * ng + ng, :2]
        return {"pressure": pressure, "eta": eta, "velocity": np.asarray(vel, float)}

    def close(self) -> None:
        proc = self._proc
        if proc is not None and proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
            try:
                proc.wait(5)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(5)
        self._proc = None
