"""Run interFoam for a scene and serve its samples window by window.

The OpenFOAM model is one-way (DESIGN.md): the mesh does not follow the blocks, so the
fluid never needs the DDA's poses and the solver runs ahead on its own process, writing a
sample of every probe at every coupling window; `outputs_at(t)` waits for the sample at t.
The fluid and the DDA therefore run concurrently on two cores, and a rollback (implicit
coupling) only rewinds which sample is read.

Time: the wave is written into the flume with its crest where its front has decayed to
1e-3 of its height at the inlet; OpenFOAM's time 0 is the scenario time at which the
scenario's wave has its crest there, so both clocks agree on when the wave hits the wall.
Before that time every probe sees still water and the gauges the incident wave.

Samples per window: p and alpha.water at the patch faces that feed the scene's probes
(sampling.py: every probe of every block, sampled or interpolated), alpha.water in a column
at each gauge (eta = bed + the water depth the column holds) and U at mid-depth, the water
flux across the overtopping section (the caisson's rear crest edge up to the top: the
overtopping discharge q, m^3/s per m; its time integral is the overtopped volume), the water
volume shoreward of that section, and OpenFOAM's own force integral on each block's patch.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from services.fluid.models.openfoam import case as foam_case
from services.fluid.models.openfoam import parallel, turbulence
from services.fluid.models.openfoam.environment import foam_env, unavailable_reason
from services.fluid.models.openfoam.fields import case_start, start_crest, wave_fields
from services.fluid.models.openfoam.flume import CellSizes, build_flume
from services.fluid.models.openfoam.mesh import MeshError, mesh_flume
from services.fluid.models.openfoam.probes import ProbeFile, read_force_dat
from services.fluid.models.openfoam.sampling import ProbeSampling
from services.fluid.models.solitary import wave_of
from services.scene.errors import ScenarioError
from services.scene.model import Scene
from services.scene.paths import fresh_dir

OVERTOPPING = "overtopping"
SHOREWARD = "shorewardWater"


class OpenFoamError(RuntimeError):
    """interFoam could not be set up or stopped before the sample asked for."""


def _wall_patch_fo(patch: str) -> str:
    return f"wall_{patch}"


class OpenFoamRun:
    """One interFoam run of a scene, sampled at every coupling window."""

    def __init__(self, scene: Scene, case_dir: Path, sizes: CellSizes, window: float,
                 duration: float, max_courant: float = 0.5, timeout_s: float = 3600.0) -> None:
        why = unavailable_reason()
        if why:
            raise OpenFoamError(why)
        self.scene = scene
        self.case = Path(case_dir)
        self.window = window
        self.timeout_s = timeout_s
        self.sizes = sizes
        wave = wave_of(scene)
        x_wall = scene.wall.x if scene.wall is not None else scene.domain[1]
        x_start, self.t_offset = case_start(wave)  # t_offset: scenario time of t = 0
        if x_start + 1.0 / wave.k > x_wall:
            raise OpenFoamError(
                f"the {wave.a:g} m solitary wave is {2 * start_crest(wave):.0f} m long and "
                f"does not fit in the {x_wall:.0f} m flume in front of the wall; "
                "lengthen the domain or move the caisson shoreward")
        self.wave = type(wave)(wave.theory, wave.a, wave.d, wave.g, x_start)
        self.incident = wave
        # One window past the end: the sample at the final time is written before the stop.
        self.end_time = max(window, duration - self.t_offset) + window
        self.max_courant = max_courant
        t_hit = max(0.0, (x_wall - x_start) / wave.c)
        try:
            self.flume = build_flume(scene, sizes, self.end_time, t_hit)
        except ValueError as exc:
            raise OpenFoamError(f"cannot build the fluid domain: {exc}") from None
        fs = scene.scenario.fluid
        self.turbulence = fs.turbulence
        self.processes = 1  # fluid.processes as a number: in prepare(), from the cell count
        self.write_taus = [t - self.t_offset for t in fs.write_times_s]
        for t, tau in zip(fs.write_times_s, self.write_taus, strict=True):
            if not 0.0 < tau <= self.end_time - window + 1e-9 * self.end_time:
                raise ScenarioError(
                    "fluid.write_times_s", f"{t:g} s is outside the OpenFOAM run, which "
                    f"covers scenario times {self.t_offset:.4g} s (the wave's start) to "
                    f"{self.t_offset + self.end_time - window:.4g} s")
        self._proc: subprocess.Popen | None = None
        self._tau_read = 0.0  # latest OpenFOAM time a sample was read at
        self.n_cells = 0

    # Case set-up -----------------------------------------------------------------------
    def _gauge_points(self, cells: list[np.ndarray]) -> None:
        """alpha at one point in every cell a gauge's vertical line crosses, weighted by the
        length of the line in that cell (the exact column integral of the cell values), and
        U at mid-depth."""
        sc = self.scene
        swl = sc.water.still_level
        x0 = np.array([c[:, 0].min() for c in cells])
        x1 = np.array([c[:, 0].max() for c in cells])
        pts, weights, col_of, beds, vel = [], [], [], [], []
        for k, xg in enumerate(sc.gauges.x):
            x = xg + 1e-4 * self.sizes.near  # off the mesh lines of the structured far field
            segs = []
            for i in np.flatnonzero((x0 < x) & (x1 > x)):
                ys = _crossings(cells[i], x)
                if len(ys) >= 2 and max(ys) > min(ys):
                    segs.append((min(ys), max(ys)))
            if not segs:
                raise OpenFoamError(f"gauge {sc.gauges.names[k]} at x = {xg:g} m is not in the "
                                    "fluid domain")
            segs.sort()
            for lo, hi in segs:
                pts.append((x, 0.5 * (lo + hi)))
                weights.append(hi - lo)
                col_of.append(k)
            bed = segs[0][0]
            beds.append(bed)
            vel.append([x, bed + 0.5 * max(swl - bed, 0.05 * self.sizes.near)])
        self.columns = np.array(pts).reshape(-1, 2)
        self.col_weight = np.array(weights)
        self.col_of = np.array(col_of, dtype=int)
        self.gauge_bed = np.array(beds)
        self.vel_points = np.array(vel).reshape(-1, 2)

    def prepare(self) -> None:
        """Write the case, mesh it, map the probes and write the initial wave."""
        fresh_dir(self.case, "fluid.openfoam_case_dir")  # replaces only a case cosim made
        (self.case / "0").mkdir()
        sc, fl = self.scene, self.flume
        settings = dict(max_courant=self.max_courant, turbulence=self.turbulence)
        foam_case.write_settings(self.case, sc.water, self.end_time, self.window,
                                 functions={}, **settings)
        try:
            mesh, self.mesh_report = mesh_flume(self.case, fl)
        except (MeshError, RuntimeError) as exc:
            raise OpenFoamError(str(exc)) from None
        self.n_cells = mesh.n_cells
        self.sampling = ProbeSampling(sc, fl, mesh)
        cells = mesh.cell_polygons()
        self._gauge_points(cells)
        w = self.window
        functions: dict = {}
        for name, pf in self.sampling.faces.items():
            functions[_wall_patch_fo(name)] = foam_case.patch_probes(pf.centres, name, w)
        functions["gaugeAlpha"] = foam_case.cell_probes(self.columns, w, ("alpha.water",))
        functions["gaugeVelocity"] = foam_case.cell_probes(self.vel_points, w, ("U",))
        if fl.section is not None:
            functions[OVERTOPPING] = foam_case.section_flux("overtopping", w)
        if "shoreward" in mesh.cell_zones:
            functions[SHOREWARD] = foam_case.zone_water("shoreward", w)
        for p in fl.walls:
            if p in mesh.patches:
                functions[f"forces_{p}"] = foam_case.patch_forces([p], w)
        fields = ("U", "p", "p_rgh", "alpha.water", *turbulence.field_names(self.turbulence))
        for i, tau in enumerate(self.write_taus):
            functions[f"writeFields{i}"] = turbulence.write_fields_at(tau, w, fields)
        foam_case.write_settings(self.case, sc.water, self.end_time, w, functions=functions,
                                 **settings)
        self.has_porous = "porous" in mesh.cell_zones
        self.porous_cells = mesh.cell_zones.get("porous", np.zeros(0, dtype=int))
        if self.has_porous:
            foam_case.write_porosity(self.case, sc)
        foam_case.write_hydrostatic_reference(self.case, sc.water.still_level)
        from services.scene.geometry import centroid

        centres = np.array([centroid(c) for c in cells])
        self.cell_areas = np.array([abs(_area(c)) for c in cells])
        alpha, u = wave_fields(centres, cells, self.wave, sc.water.still_level)
        self.initial_water = float(np.sum(alpha * self.cell_areas))
        kinds = {p: "slip" for p in mesh.patches if p != "frontAndBack"}
        kinds.update({p: "wall" for p in fl.walls if p in mesh.patches})
        kinds["atmosphere"] = "open"
        foam_case.write_initial_fields(self.case, kinds, alpha, u)
        turbulence.write_fields(self.case, self.turbulence, kinds,
                                turbulence.free_stream(sc.wave.depth, sc.water.gravity))
        self.processes = parallel.processes_for(sc.scenario.fluid.processes, self.n_cells)
        if self.processes > 1:
            try:
                parallel.decompose(self.case, self.processes)
            except RuntimeError as exc:
                raise OpenFoamError(str(exc)) from None
        self.write_metadata()

    def write_metadata(self) -> None:
        """case/cosim-case.json: what a reader of the case needs to line it up with the run
        (OpenFOAM's t = 0 is scenario time t_offset) and what the mesh is."""
        fl, rep = self.flume, self.mesh_report
        meta = {
            "t_offset_s": self.t_offset, "end_time_s": self.end_time, "window_s": self.window,
            "turbulence": self.turbulence, "processes": self.processes,
            "write_times_s": [tau + self.t_offset for tau in self.write_taus],
            "cells": self.n_cells, "near_cell_m": self.sizes.near, "far_cell_m": self.sizes.far,
            "x_in_m": fl.x_in, "x_out_m": fl.x_out, "y_top_m": fl.y_top,
            "overtopping_section": list(fl.section) if fl.section is not None else None,
            "checkmesh_ok": rep.check_ok, "max_skewness": rep.max_skewness,
            "max_non_orthogonality_deg": rep.max_non_orthogonality,
            "initial_water_m3_per_m": self.initial_water,
        }
        (self.case / "cosim-case.json").write_text(json.dumps(meta, indent=1))

    def start(self) -> None:
        """Start interFoam in the background."""
        log = open(self.case / "log.interFoam", "w")
        self._proc = subprocess.Popen(parallel.solver_command("interFoam", self.processes),
                                      cwd=self.case, env=foam_env(), stdout=log,
                                      stderr=subprocess.STDOUT, start_new_session=True)
        log.close()
        pp = self.case / "postProcessing"
        self._walls = {}
        for name, pf in self.sampling.faces.items():
            d = pp / _wall_patch_fo(name) / "0"
            self._walls[name] = (ProbeFile(d / "p", len(pf.centres)),
                                 ProbeFile(d / "alpha.water", len(pf.centres)))
        self._alpha = ProbeFile(pp / "gaugeAlpha" / "0" / "alpha.water", len(self.columns))
        self._u = ProbeFile(pp / "gaugeVelocity" / "0" / "U", len(self.vel_points),
                            vector=True)
        self._flux = (ProbeFile(pp / OVERTOPPING / "0" / "surfaceFieldValue.dat", 2)
                      if self.flume.section is not None else None)
        self._cum_t = [0.0]
        self._cum_v = [0.0]
        self._cum_q = [0.0]

    # Samples ---------------------------------------------------------------------------
    def _files(self) -> list[ProbeFile]:
        files = [f for pair in self._walls.values() for f in pair]
        files += [self._alpha, self._u]
        if self._flux is not None:
            files.append(self._flux)
        return files

    def _wait(self, tau: float) -> list[np.ndarray]:
        tol = 1e-6 * max(self.window, 1e-3)
        files = self._files()
        deadline = time.monotonic() + self.timeout_s
        while True:
            for f in files:
                f.poll()
            rows = [f.at(tau, tol) for f in files]
            if all(r is not None for r in rows):
                return rows
            if self._proc is not None and self._proc.poll() is not None:
                for f in files:
                    f.poll()
                rows = [f.at(tau, tol) for f in files]
                if all(r is not None for r in rows):
                    return rows
                raise OpenFoamError(f"interFoam stopped (exit {self._proc.returncode}) before "
                                    f"t = {tau + self.t_offset:.4g} s:\n{self.log_tail()}")
            if time.monotonic() > deadline:
                raise OpenFoamError(f"no interFoam sample for t = {tau + self.t_offset:.4g} s "
                                    f"within {self.timeout_s:g} s")
            time.sleep(0.002)

    def log_tail(self, n: int = 12) -> str:
        log = self.case / "log.interFoam"
        if not log.exists():
            return ""
        return "\n".join(log.read_text(errors="replace").splitlines()[-n:])

    def _overtopped(self, tau: float) -> tuple[float, float]:
        """Discharge over the crest at tau and its time integral from 0 (trapezoidal over
        the window samples), m^3/s and m^3 per metre of breakwater."""
        f = self._flux
        assert f is not None
        n = len(self._cum_t) - 1
        while n < len(f.times):
            t1, q1 = f.times[n], float(f.rows[n][0])
            t0, q0 = self._cum_t[-1], self._cum_q[-1]
            if t1 > t0:
                self._cum_t.append(t1)
                self._cum_q.append(q1)
                self._cum_v.append(self._cum_v[-1] + 0.5 * (q0 + q1) * (t1 - t0))
            n += 1
        q = float(np.interp(tau, self._cum_t, self._cum_q))
        return q, float(np.interp(tau, self._cum_t, self._cum_v))

    def still(self, t: float) -> dict[str, np.ndarray]:
        sc = self.scene
        rho, g_acc, swl = sc.water.density, sc.water.gravity, sc.water.still_level
        pressure = rho * g_acc * np.clip(swl - sc.probes.points[:, 1], 0.0, None)
        eta = self.incident.eta(sc.gauges.x, t)
        u = np.column_stack([self.incident.u_mean(sc.gauges.x, t), np.zeros(sc.gauges.count)])
        return {"pressure": pressure, "eta": np.asarray(eta, float), "velocity": u,
                "overtopping": np.zeros(2)}

    def outputs_at(self, t: float) -> dict[str, np.ndarray]:
        """pressure at the scene's probes, eta and velocity at the gauges, and the
        overtopping discharge and volume [q, V], at scenario time t."""
        tau = t - self.t_offset
        if tau <= 1e-9 * max(self.window, 1.0):
            return self.still(t)
        rows = self._wait(tau)
        self._tau_read = max(self._tau_read, tau)
        k = 0
        p_faces, a_faces = [], []
        for _name in self._walls:
            p_faces.append(rows[k])
            a_faces.append(rows[k + 1])
            k += 2
        alpha, uvec = rows[k], rows[k + 1]
        pressure = self.sampling.pressure(
            np.concatenate(p_faces) if p_faces else np.zeros(0),
            np.concatenate(a_faces) if a_faces else np.zeros(0))
        sc = self.scene
        ng = sc.gauges.count
        depth = np.bincount(self.col_of, weights=np.clip(alpha, 0, 1) * self.col_weight,
                            minlength=ng)
        eta = self.gauge_bed + depth - sc.water.still_level
        over = np.array(self._overtopped(tau)) if self._flux is not None else np.zeros(2)
        return {"pressure": pressure, "eta": eta, "velocity": np.asarray(uvec[:, :2], float),
                "overtopping": over}

    # Diagnostics read after (or during) a run ------------------------------------------
    def shoreward_water(self) -> tuple[np.ndarray, np.ndarray]:
        """(times, water volume shoreward of the section), m^3 per m, as written so far."""
        f = ProbeFile(self.case / "postProcessing" / SHOREWARD / "0" / "volFieldValue.dat", 1)
        f.poll()
        return np.array(f.times), np.array([r[0] for r in f.rows])

    def patch_force(self, patch: str) -> tuple[np.ndarray, np.ndarray]:
        """(times, pressure force (n, 3)) on a patch from OpenFOAM's forces function object,
        N per m (the mesh is 1 m deep), gauge: the still-air pressure is not removed."""
        return read_force_dat(self.case / "postProcessing" / f"forces_{patch}" / "0" /
                              "force.dat")

    def _solver_time(self) -> float:
        """The last `Time = ` interFoam logged (-1 before the first step)."""
        log = self.case / "log.interFoam"
        try:
            with open(log, "rb") as fh:
                fh.seek(max(0, log.stat().st_size - 8192))
                tail = fh.read().decode(errors="replace")
        except OSError:
            return -1.0
        times = [ln[7:] for ln in tail.splitlines() if ln.startswith("Time = ")]
        try:
            return float(times[-1]) if times else -1.0
        except ValueError:
            return -1.0

    def _finish_writes(self, limit_s: float = 60.0) -> None:
        """Let interFoam finish the field writes (fluid.write_times_s) due by the last sample
        read: they happen in the step that also writes that sample, so a stop right after it
        could cut a time folder short. interFoam logs the next `Time = ` only once the step's
        function objects have run."""
        due = [tau for tau in self.write_taus if tau <= self._tau_read + 1e-6 * self.window]
        proc = self._proc
        if not due or proc is None:
            return
        deadline = time.monotonic() + limit_s
        while (proc.poll() is None and self._solver_time() <= max(due)
               and time.monotonic() < deadline):
            time.sleep(0.05)

    def close(self) -> None:
        proc = self._proc
        if proc is not None and proc.poll() is None:
            self._finish_writes()
            proc.send_signal(signal.SIGTERM)
            try:
                proc.wait(5)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(5)
        self._proc = None
        if self.processes > 1 and proc is not None:
            # the fields interFoam wrote (fluid.write_times_s, the end) are in processor*/:
            # put them together in the case, where a serial run leaves them
            try:
                parallel.reconstruct(self.case)
            except (RuntimeError, subprocess.TimeoutExpired) as exc:
                print(f"cosim: warning: the OpenFOAM fields stay split in {self.case}/"
                      f"processor*: {exc}", file=sys.stderr)


def _crossings(poly: np.ndarray, x: float) -> list[float]:
    """y where the edges of a polygon cross the vertical line at x."""
    out = []
    nxt = np.roll(poly, -1, axis=0)
    for (xa, ya), (xb, yb) in zip(poly, nxt, strict=True):
        if (xa - x) * (xb - x) < 0:
            out.append(ya + (yb - ya) * (x - xa) / (xb - xa))
    return out


def _area(c: np.ndarray) -> float:
    from services.scene.geometry import signed_area

    return signed_area(c)
