"""Benchmark: the error of every fluid model against references of higher order, per point.

Each model runs alone through the fluid unit's public interface (`FluidUnit`, what
`cosim fluid --model M` runs) on scenes built from the scenario files, and its figures are
read from the unit's outputs only (eta at gauges, pressure at the probes), so the same code
measures any mesh or grid behind a model:

- wall reflection (scenarios/wall-flat.toml, h = 1 m, wall at 30 h, crest at 8 h, flat bed),
  a/h = 0.05 .. 0.50: maximum run-up at the wall (a gauge 1e-4 h in front of the face: the
  model's wall-adjacent value) and peak excess force on the face (F - rho g h^2 / 2, the
  probes 0.01 h apart) against the fully nonlinear potential-flow reflection
  (services.fluid.references.data.wall_runup / wall_peak_force, tests/data/
  wall_reflection_fnpf.csv);
- propagation over the flat part of the same runs: crest speed between gauges 10 h and 20 h
  (the exact solitary wave's, data.solitary_celerity) and the crest height at 20 h (an exact
  solitary wave keeps its height);
- run-up on a plane 1:19.85 beach (scenarios/sloping-beach.toml), non-breaking H/d <= 0.044
  and breaking H/d above it, against Synolakis's (1987) laboratory run-up
  (data.beach_runup, a power-law fit to his points; its scatter is in the table): the highest
  gauge of a dense row over the swash zone that holds water deeper than 1e-4 d;
- the same wave on the flat channel (scenarios/flat-channel.toml) at a/h = 0.6 and 0.7,
  beyond the wall table, for the propagation figures.

Every peak is taken over the unit's outputs at every window (0.01 sqrt-free seconds at
h = 1 m, about a tenth of the rise time of the smallest run-up) and refined by the parabola
through the three samples around it, so the time sampling adds less than 1e-4 of the peak.

Models and resolutions: analytic (no grid); sgn at its default (cell h/20, the scenarios'
and the paper scene's ratio), a fine (h/40) and a coarse (h/10) grid; openfoam coarse and
medium. OpenFOAM is
asked for through the public scenario keys: `fluid.resolution` when the model has it, else
the mesh of this checkout (fluid.cell_size_m and fluid.openfoam_cell_height_m, sizes below);
the JSON records which mesh and commit each OpenFOAM point came from.

Writes bench/results/envelopes.json (every point: the model's figures, the reference, the
errors, wall time, cells, steps) and services/fluid/models/envelope_table.py (the measured
errors validity.py draws the envelopes from, and a cost per cell-step per model for
`cosim advise`). Never fails on time.

    OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/envelopes.py [--only analytic,sgn]
        [--openfoam wall,beach] [--merge]

The committed table's OpenFOAM points came from, one point at a time (--at), on the cut-cell
mesh of this checkout (fluid.resolution): coarse wall a/h = 0.1, 0.2, 0.3 and 0.4 and medium
wall a/h = 0.4,
    OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/envelopes.py --only openfoam:coarse
        --openfoam wall --at 0.4 --merge          (and --at 0.3, --at 0.2, --at 0.1)
    OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/envelopes.py --only openfoam:medium
        --openfoam wall --at 0.4 --merge
and, on the blockMesh flume before it (flagged previous_mesh), beach H/d = 0.3 (--only
openfoam:coarse --openfoam beach --merge) and medium wall a/h = 0.2. The cut-cell mesh's
cells scale as 1/H^2 (near cells H/24 at medium, sqrt 2 H/24 at coarse), so the small waves
are the costly points: coarse at a/h = 0.1 meshed to 709,828 cells and took 1,921 steps,
7,497 s of CPU (2 h, sharing the machine with a second OpenFOAM run); medium at 0.2 meshes to
337,664 cells and had reached 7.9 of its 9.3 s after 75 min when it was stopped (its steps
slowed fourfold as the wave met the wall): not re-run yet.

--merge keeps the existing JSON's points that are not run this time (OpenFOAM is costly: the
reduced models can be re-measured alone, and the reverse). The JSON is written after every
point. An OpenFOAM point measured on another mesh than the one its configuration asks for in
this checkout is flagged `previous_mesh` (the blockMesh flume's points, before the cut-cell
mesh), listed in the table module and the --summary table, and left out of the cost figures
once a point of the current mesh exists; `--only none --merge` re-writes the flags and the
table module without running anything.
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import subprocess
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from services.fluid.models.validity import grid
from services.fluid.references import data as ref
from services.fluid.unit import FluidUnit
from services.scene import load_scene
from services.scene.settings_fluid import FluidSettings

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "bench" / "results" / "envelopes.json"
TABLE_MODULE = ROOT / "services" / "fluid" / "models" / "envelope_table.py"
COMMAND = "OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/envelopes.py"

WALL_AH = (0.05, 0.10, 0.15, 0.20, 0.25, 0.30, 0.35, 0.40, 0.45, 0.50)
FLAT_AH = (0.01, 0.02, 0.60, 0.70)
BEACH_NONBREAKING = (0.01, 0.02, 0.03, 0.04)
BEACH_BREAKING = (0.05, 0.10, 0.20, 0.30, 0.40, 0.50)
OPENFOAM_WALL_AH = (0.10, 0.20, 0.30, 0.40)
OPENFOAM_BEACH_HD = (0.30,)

WINDOW = 0.01  # s, at h = 1 m
WET = 1e-3  # water deeper than WET * d counts as wet (beach shoreline)


@dataclass(frozen=True)
class Config:
    """A model at one resolution, as scenario overrides."""

    model: str
    resolution: str
    overrides: tuple[str, ...] = ()
    mesh: str = ""  # how the OpenFOAM mesh was asked for

    @property
    def label(self) -> str:
        return f"{self.model}:{self.resolution}"


def _openfoam_config(resolution: str) -> Config:
    """OpenFOAM at `resolution` through the public keys of this checkout."""
    if "resolution" in FluidSettings.model_fields:
        return Config("openfoam", resolution, (f'fluid.resolution="{resolution}"',),
                      f"fluid.resolution = {resolution}")
    # The blockMesh flume of this checkout: uniform cells, dx horizontally and dy vertically
    # from the bed to 2.5 H above still water (services/fluid/models/openfoam/case.py).
    dx, dy = {"coarse": (0.2, 0.04), "medium": (0.1, 0.02)}[resolution]
    return Config("openfoam", resolution,
                  (f"fluid.cell_size_m={dx}", f"fluid.openfoam_cell_height_m={dy}"),
                  f"blockMesh flume, dx = {dx} h, dy = {dy} h")


def configs() -> dict[str, Config]:
    out = [Config("analytic", "default"),
           Config("sgn", "coarse", ("fluid.cell_size_m=0.1",)),
           Config("sgn", "default", ("fluid.cell_size_m=0.05",)),
           Config("sgn", "fine", ("fluid.cell_size_m=0.025",)),
           _openfoam_config("coarse"), _openfoam_config("medium")]
    return {c.label: c for c in out}


# ---- measuring --------------------------------------------------------------------------

def peak(values: np.ndarray, times: np.ndarray) -> tuple[float, float]:
    """(value, time) of the maximum of a sampled signal, refined by the parabola through the
    sample at the maximum and its two neighbours."""
    k = int(np.argmax(values))
    if k == 0 or k == len(values) - 1:
        return float(values[k]), float(times[k])
    y0, y1, y2 = values[k - 1], values[k], values[k + 1]
    den = y0 - 2.0 * y1 + y2
    if den >= 0:
        return float(y1), float(times[k])
    delta = 0.5 * (y0 - y2) / den
    dt = times[k + 1] - times[k]
    return float(y1 - 0.25 * (y0 - y2) * delta), float(times[k] + delta * dt)


@dataclass
class Run:
    """What one run of the unit gave: time series at every window, and its cost."""

    t: np.ndarray
    eta: np.ndarray  # (n_windows, n_gauges)
    force: np.ndarray  # horizontal force of the water on the seaward face, N/m
    wall_s: float
    cpu_s: float  # CPU seconds (this process, and interFoam's own): steadier on a shared machine
    cells: int
    steps: int
    scene: object = None
    wall_eta: np.ndarray | None = None  # the model's own run-up at the wall, if it states one
    # per window, the largest still-water depth at which the model's breaking switch is on
    # (seaward of the still shoreline; 0 where none is): SGN's, for the beach breaking check
    breaking_depth: np.ndarray | None = None


def _breaking_depth(impl) -> float | None:
    """Largest still-water depth (m) over the cells SGN flags as breaking seaward of the still
    shoreline (its Kazolea / Tonelli-Petti switch); None for a model without one."""
    flags = getattr(impl, "breaking", None)
    if flags is None:
        return None
    depth = impl.still - impl.b
    on = flags & (depth > 0)
    return float(depth[on].max()) if on.any() else 0.0


def _cells_of_case(case: Path) -> int:
    """Cell count of an OpenFOAM case from its mesh (owner list: one entry per face, the
    largest owner label + 1 is the number of cells), whichever tool wrote the mesh."""
    owner = case / "constant" / "polyMesh" / "owner"
    text = owner.read_text(errors="replace")
    body = text[text.index("(", text.index("}")) + 1: text.rindex(")")]
    return int(np.fromstring(body, dtype=np.int64, sep=" ").max()) + 1


def _log_of_case(case: Path) -> tuple[int, float]:
    """(time steps, CPU seconds) of interFoam from its log (ExecutionTime is CPU time)."""
    log = case / "log.interFoam"
    if not log.exists():
        return 0, 0.0
    steps, cpu = 0, 0.0
    for ln in log.read_text(errors="replace").splitlines():
        if ln.startswith("Time = "):
            steps += 1
        elif ln.startswith("ExecutionTime = "):
            cpu = float(ln.split()[2])
    return steps, cpu


def run_unit(config: Config, scenario: str, overrides: list[str], duration: float) -> Run:
    """Run the fluid unit alone (fixed structure) and record its outputs at every window."""
    with tempfile.TemporaryDirectory(prefix="envelopes-") as tmp:
        case = Path(tmp) / "openfoam-case"
        ov = [f"coupling.duration_s={duration}", f"coupling.window_s={WINDOW}",
              "fluid.proceed_outside_validity=true", f'output.dir="{tmp}"', *config.overrides,
              *overrides]
        scene = load_scene(ROOT / scenario, ov)
        unit = FluidUnit(config.model)
        t0, c0 = time.perf_counter(), time.process_time()
        unit.setup(scene)
        face = unit.layout.face
        nx = scene.probes.normals[face, 0]
        lengths = scene.probes.length[face]
        pose = np.zeros((scene.n_blocks, 3))
        n = round(duration / WINDOW)
        times = (np.arange(n) + 1) * WINDOW
        eta = np.empty((n, scene.gauges.count))
        force = np.zeros(n)
        # the model's own surface at the wall face where it states one (the analytic model's
        # gauges in front of the wall are the linear superposition; its wall value is not)
        wall_eta_of = getattr(unit.impl, "wall_eta", None) if scene.wall is not None else None
        wall_eta = np.empty(n) if wall_eta_of is not None else None
        brk = np.zeros(n) if _breaking_depth(unit.impl) is not None else None
        for k in range(n):
            out = unit.step(k * WINDOW, WINDOW, {"pose": pose})
            eta[k] = out["eta"]
            if wall_eta is not None:
                wall_eta[k] = wall_eta_of()
            if brk is not None:
                brk[k] = _breaking_depth(unit.impl)
            if face.any():
                force[k] = float(np.sum(-out["pressure"][face] * nx * lengths))
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        impl = unit.impl
        unit.close()
        if config.model == "openfoam":
            cells = _cells_of_case(case)
            steps, solver_cpu = _log_of_case(case)
            cpu += solver_cpu
        elif config.model == "sgn":
            cells, steps = int(impl.n), int(impl.steps)
        else:
            cells, steps = 0, n
    return Run(times, eta, force, wall, cpu, cells, steps, scene, wall_eta, brk)


def _cost(run: Run, duration: float, model: str) -> dict:
    """Wall and CPU time, cells and steps of a run, and the cost figures `cosim advise`
    scales (from CPU time: the machine is shared, and a user's is not)."""
    out = {"wall_s": run.wall_s, "cpu_s": run.cpu_s, "cells": run.cells, "steps": run.steps,
           "simulated_s": duration}
    if run.cells and run.steps:
        sc = run.scene
        _cells, size = grid(model, sc)
        cfl = sc.scenario.fluid.cfl
        out["s_per_cell_step"] = run.cpu_s / (run.cells * run.steps)
        out["s_per_cell_second"] = run.cpu_s / (run.cells * duration)
        out["cell_m"] = size
        out["courant_factor"] = run.steps * cfl * size / (
            duration * math.sqrt(sc.water.gravity * sc.wave.depth))
    elif run.steps:  # no grid (analytic): the cost is the outputs it evaluates per window
        outputs = run.scene.probes.count + run.scene.gauges.count
        out["s_per_output_window"] = run.cpu_s / (run.steps * outputs)
    return out



G = 9.81


def start_crest(a_over_h: float, h: float = 1.0) -> float:
    """Crest position at t = 0: 8 h, or further from the inlet where the wave's front would
    still be above 1e-3 of its height at x = 0 (the OpenFOAM flume's inlet is a wall, and the
    wave must start inside it: the same start for every model)."""
    from services.fluid.models.solitary import SolitaryWave

    wave = SolitaryWave("euler", a_over_h * h, h, G, 0.0)
    return round(max(8.0 * h, wave.distance_to(1e-3) + 0.5 * h), 2)


WALL_TRAVEL = 22.0  # h from the start crest to the wall (wall-flat.toml: crest 8 h, face 30 h)
PROP_A, PROP_B = 2.0, 12.0  # propagation gauges, h beyond the start crest


def wall_point(config: Config, a: float) -> dict:
    """Solitary wave a/h reflected by the vertical wall of scenarios/wall-flat.toml (h = 1 m),
    WALL_TRAVEL depths from its start; peak run-up at the wall and peak excess force."""
    h = 1.0
    x0 = start_crest(a, h)
    x_wall = x0 + WALL_TRAVEL * h
    c = float(ref.solitary_celerity(a)) * math.sqrt(G * h)
    duration = round(WALL_TRAVEL * h / c + 3.0 * math.sqrt(h / G) * 3.0, 2)
    gauges = [x0 + PROP_A * h, x0 + PROP_B * h, x_wall - 1e-4 * h]
    run = run_unit(config, "scenarios/wall-flat.toml",
                   [f"wave.height_m={a * h}", f"wave.crest_x_m={x0}",
                    f"caisson.position_over_height={x_wall / 2.0}",
                    f"domain.length_m={x_wall + 10.0 * h}", "probes.spacing_m=0.01",
                    f"gauges.x_m={gauges}", 'gauges.names=["A", "B", "W"]'], duration)
    rho_g = run.scene.water.density * run.scene.water.gravity
    wall_eta = run.wall_eta if run.wall_eta is not None else run.eta[:, 2]
    runup, t_runup = peak(wall_eta, run.t)
    force, t_force = peak(run.force - 0.5 * rho_g * h**2, run.t)
    r_ref, f_ref = float(ref.wall_runup(a)), float(ref.wall_peak_force(a))
    # gauges A and B see the incident crest before it reaches the wall
    before = run.t < WALL_TRAVEL * h / c
    return {"case": "wall", "a_over_h": a, "start_crest_m": x0, "wall_x_m": x_wall,
            "runup": runup / h, "runup_reference": r_ref, "runup_error": runup / h / r_ref - 1,
            "runup_from": "wall_eta" if run.wall_eta is not None else "gauge",
            "t_runup_s": t_runup, "force": force / (rho_g * h**2), "force_reference": f_ref,
            "force_error": force / (rho_g * h**2) / f_ref - 1, "t_force_s": t_force,
            **_propagation(run.t[before], run.eta[before], a, h),
            **_cost(run, duration, config.model)}


def _propagation(t: np.ndarray, eta: np.ndarray, a: float, h: float) -> dict:
    """Crest speed between gauges A and B (PROP_B - PROP_A depths apart) and crest height at
    B, from the first two columns of eta, against the exact solitary wave (which keeps its
    height and speed)."""
    _va, ta = peak(eta[:, 0], t)
    vb, tb = peak(eta[:, 1], t)
    froude = (PROP_B - PROP_A) * h / (tb - ta) / math.sqrt(G * h)
    f_ref = float(ref.solitary_celerity(a))
    return {"froude": froude, "froude_reference": f_ref, "celerity_error": froude / f_ref - 1,
            "crest_height": vb / h, "amplitude_error": vb / (a * h) - 1,
            "travel_h": PROP_B}


def flat_point(config: Config, a: float) -> dict:
    """Propagation of the solitary wave a/h over scenarios/flat-channel.toml (h = 1 m)."""
    h = 1.0
    x0 = start_crest(a, h)
    c = float(ref.solitary_celerity(a)) * math.sqrt(G * h)
    duration = round((PROP_B + 3.0) * h / c, 2)
    run = run_unit(config, "scenarios/flat-channel.toml",
                   [f"wave.height_m={a * h}", f"wave.crest_x_m={x0}",
                    f"domain.length_m={x0 + (PROP_B + 15.0) * h}",
                    f"gauges.x_m={[x0 + PROP_A * h, x0 + PROP_B * h]}",
                    'gauges.names=["A", "B"]'], duration)
    return {"case": "flat", "a_over_h": a, "start_crest_m": x0,
            **_propagation(run.t, run.eta, a, h), **_cost(run, duration, config.model)}


BEACH_COT = ref.SYNOLAKIS_COT


def _openfoam_top(scene) -> float:
    """Top of this checkout's OpenFOAM domain over a beach scene, m above the seabed."""
    if "resolution" not in FluidSettings.model_fields:
        # the blockMesh flume: one terrain-following block up to 2.5 H above still water
        return scene.water.still_level + 2.5 * scene.wave.height
    from services.fluid.models.openfoam.flume import domain_top
    return domain_top(scene)


def beach_point(config: Config, hd: float) -> dict:
    """Run-up of a solitary wave H/d on a plane 1:19.85 beach (scenarios/sloping-beach.toml,
    d = 1 m) in Synolakis's set-up: the toe X_0 = arccosh(sqrt(20)) / gamma shoreward of the
    start crest, gamma = sqrt(3H/4d) (the front is 5 % of H at the toe). Run-up: the highest
    surface level over the gauges that hold water deeper than WET d, at every window."""
    d = 1.0
    breaking = hd > ref.SYNOLAKIS_BREAKING_HD
    r_ref = float(ref.beach_runup(hd, BEACH_COT, breaking))
    x0 = start_crest(hd, d)
    toe = x0 + math.acosh(math.sqrt(20.0)) / math.sqrt(0.75 * hd) * d
    crest_h = d + max(3.0 * r_ref, 0.1 * d)
    capped = False
    wave = [f"wave.height_m={hd * d}", f"wave.crest_x_m={x0}", f"beach.toe_x_m={toe:.6f}"]
    if config.model == "openfoam":
        # the beach must end below the top of the OpenFOAM domain (its air space), or the
        # gauges beyond the line where it meets the top would stand outside the fluid
        top = _openfoam_top(load_scene(ROOT / "scenarios/sloping-beach.toml", wave))
        if crest_h > top - 0.05 * d:
            crest_h, capped = top - 0.05 * d, True
    length = toe + crest_h * BEACH_COT + 2.0 * d
    x_shore = toe + d * BEACH_COT
    x_top = x_shore + (crest_h - d) * BEACH_COT
    xg = np.linspace(x_shore - 0.5 * r_ref * BEACH_COT, x_top, 500)
    c = float(ref.solitary_celerity(hd)) * math.sqrt(G * d)
    # to the toe at the crest speed, up the slope at sqrt(g h) (2 S sqrt(d/g)), then the
    # climb of the run-up tongue
    duration = round((toe - x0) / c + (2.0 * BEACH_COT + 30.0) * math.sqrt(d / G), 2)
    names = [f"S{i}" for i in range(len(xg))]
    run = run_unit(config, "scenarios/sloping-beach.toml",
                   [*wave, f"beach.crest_height_m={crest_h:.6f}",
                    f"domain.length_m={length:.6f}", f"gauges.x_m={xg.round(6).tolist()}",
                    f"gauges.names={json.dumps(names)}"], duration)
    sc = run.scene
    bed = sc.bed_level(sc.gauges.x) - sc.water.still_level  # bed above still water
    wet = run.eta - bed[None, :] > WET * d
    shore = np.where(wet.any(axis=1), np.max(np.where(wet, run.eta, -np.inf), axis=1),
                     -np.inf)
    runup, t_runup = peak(shore, run.t)
    over = runup >= (crest_h - d) - 1e-3 * d  # the tongue reached the top of the beach
    # the model's own breaking criterion against the laboratory onset: how deep the water is
    # where its breaking switch turns on before the peak run-up
    switch = ({} if run.breaking_depth is None else {"model_breaking_depth_over_d": float(
        run.breaking_depth[run.t <= t_runup + 1e-9].max(initial=0.0)) / d})
    return {"case": "beach", "H_over_d": hd, "slope": BEACH_COT, "breaking": breaking,
            "start_crest_m": x0, "toe_x_m": toe, "beach_top_over_d": crest_h / d - 1,
            "beach_top_capped": capped, "runup": runup / d, "runup_reference": r_ref,
            "runup_reference_scatter": float(ref.beach_runup_uncertainty(
                hd, BEACH_COT, breaking)) / r_ref,
            "runup_error": runup / d / r_ref - 1, "runup_is_lower_bound": bool(over),
            "peak_at_end": bool(t_runup > duration - 2 * WINDOW), "t_runup_s": t_runup,
            "gauge_spacing_m": float(xg[1] - xg[0]), **switch, **_cost(run, duration, config.model)}


# ---- the whole table --------------------------------------------------------------------

def plan(labels: list[str], openfoam_cases: set[str]) -> list[tuple[str, str, float]]:
    """(config label, case, parameter) of every point to run."""
    out: list[tuple[str, str, float]] = []
    for label in labels:
        model = label.split(":")[0]
        if model == "openfoam":
            if "wall" in openfoam_cases:
                out += [(label, "wall", a) for a in OPENFOAM_WALL_AH]
            if "beach" in openfoam_cases:
                out += [(label, "beach", hd) for hd in OPENFOAM_BEACH_HD]
            continue
        out += [(label, "wall", a) for a in WALL_AH]
        out += [(label, "flat", a) for a in FLAT_AH]
        if model != "analytic":  # the analytic model has no beach (its envelope says so)
            out += [(label, "beach", hd) for hd in (*BEACH_NONBREAKING, *BEACH_BREAKING)]
    return out


POINT = {"wall": wall_point, "flat": flat_point, "beach": beach_point}


def _key(p: dict) -> tuple:
    return (p["config"], p["case"], p.get("a_over_h", p.get("H_over_d")))


def _git(*args: str) -> str:
    try:
        return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True,
                              timeout=10, check=True).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return ""


# what the measured figures depend on: the models, the unit, the scene (not the envelopes)
MODEL_PATHS = ("services", ":!services/fluid/models/validity.py",
               ":!services/fluid/models/envelope_table.py")


def provenance() -> dict:
    """The commit the figures came from (+dirty: the model code differed from it)."""
    dirty = bool(_git("status", "--porcelain", "--", *MODEL_PATHS))
    foam = _git("log", "-1", "--format=%h", "--", "services/fluid/models/openfoam")
    return {"commit": _git("rev-parse", "--short", "HEAD") + ("+dirty" if dirty else ""),
            "openfoam_code_commit": foam}


def run_points(todo: list[tuple[str, str, float]], cfgs: dict[str, Config],
               done=None) -> list[dict]:
    """Run every point; `done(rows)` after each (the caller saves as it goes)."""
    rows = []
    prov = provenance()
    for label, case, x in todo:
        cfg = cfgs[label]
        try:
            row = POINT[case](cfg, x)
        except Exception as exc:  # a failed point is recorded, not hidden
            row = {"case": case, ("H_over_d" if case == "beach" else "a_over_h"): x,
                   "failed": f"{type(exc).__name__}: {str(exc).splitlines()[0][:300]}"}
        row = {"config": label, "model": cfg.model, "resolution": cfg.resolution,
               "overrides": list(cfg.overrides), **row, **prov}
        if cfg.model == "openfoam":
            row["mesh"] = cfg.mesh
        rows.append(row)
        _print_row(row)
        if done is not None:
            done(rows)
    return rows


def _pct(v) -> str:
    return f"{100 * v:+7.2f}%" if isinstance(v, float) and math.isfinite(v) else "      -"


def _print_row(r: dict) -> None:
    x = r.get("a_over_h", r.get("H_over_d"))
    head = f"{r['config']:<16} {r['case']:<5} {x:5.3f}"
    if "failed" in r:
        print(f"{head}  failed: {r['failed']}", flush=True)
        return
    cost = (f"{r['wall_s']:7.1f} s wall {r.get('cpu_s', 0):7.1f} s cpu  {r['cells']:6d} cells "
            f"{r['steps']:6d} steps")
    if r["case"] == "wall":
        print(f"{head}  run-up {_pct(r['runup_error'])}  force {_pct(r['force_error'])}  "
              f"speed {_pct(r['celerity_error'])}  height {_pct(r['amplitude_error'])}  {cost}",
              flush=True)
    elif r["case"] == "flat":
        print(f"{head}  speed {_pct(r['celerity_error'])}  height {_pct(r['amplitude_error'])}"
              f"  {cost}", flush=True)
    else:
        flag = " (lower bound: reached the beach top)" if r["runup_is_lower_bound"] else ""
        print(f"{head}  beach run-up {_pct(r['runup_error'])} (lab scatter "
              f"{100 * r['runup_reference_scatter']:.1f}%){flag}  {cost}", flush=True)


def cost_summary(points: list[dict]) -> dict:
    """Cost per model for `cosim advise`: median CPU seconds per cell-step and per
    cell-second (cells x simulated seconds; the analytic model: per probe or gauge and
    window), and the Courant factor of the time step,
    k = steps * cfl * dx_min / (duration * sqrt(g d)), so that a scene's steps are estimated as
    k * duration * sqrt(g d) / (cfl * dx_min)."""
    out: dict[str, dict] = {}
    for model in ("analytic", "sgn", "openfoam"):
        rows = [p for p in points if p["model"] == model and "failed" not in p]
        # a mesh of this checkout's where one is measured: an earlier mesh's Courant factor
        # belongs to its own cell sizes
        rows = [p for p in rows if not p.get("previous_mesh")] or rows
        if not rows:
            continue
        if model == "analytic":
            out[model] = {"s_per_output_window": float(np.median(
                [p["s_per_output_window"] for p in rows])), "points": len(rows)}
            continue
        per_step = [p["s_per_cell_step"] for p in rows]
        per_second = [p["s_per_cell_second"] for p in rows]
        courant = [p["courant_factor"] for p in rows if "courant_factor" in p]
        out[model] = {"s_per_cell_step": float(np.median(per_step)),
                      "s_per_cell_second": float(np.median(per_second)),
                      "courant_factor": float(np.median(courant)) if courant else math.nan,
                      "points": len(rows)}
    return out


def _intersect(a: list[tuple[float, float]], b: list[tuple[float, float]]) -> list:
    out = []
    for lo0, hi0 in a:
        for lo1, hi1 in b:
            lo, hi = max(lo0, lo1), min(hi0, hi1)
            if hi >= lo:
                out.append((lo, hi))
    return out


def _limit_text(config: str, features: tuple[tuple[str, str], ...], budget: float) -> str:
    """Where the features are inside the budget, and the measured errors that bound it."""
    from services.fluid.models import envelope_table as table
    from services.fluid.models.validity import valid_ranges

    pts = {f: dict(table.ERRORS.get(f, {}).get(config, ())) for f, _ in features}
    if not any(pts.values()):
        return "not measured"
    ranges = None
    for f, _ in features:
        r = valid_ranges(f, config, budget)
        ranges = r if ranges is None else _intersect(ranges, r)
    xs = sorted(set().union(*(p.keys() for p in pts.values())))
    span = f"measured {xs[0]:g}-{xs[-1]:g}" if xs[-1] > xs[0] else f"measured at {xs[0]:g}"

    def more(x: float) -> str:  # a beach run-up that reached the beach top: a lower bound
        return " or more" if (config, x) in set(table.LOWER_BOUND) else ""

    if not ranges:
        worst = max(((abs(e), x, name, e) for f, name in features for x, e in pts[f].items()
                     if x == xs[0]), default=None)
        return (f"none ({span}; {worst[2]} {100 * worst[3]:+.1f} %{more(worst[1])} at "
                f"{worst[1]:g})" if worst else f"none ({span})")
    text = ", ".join(f"{lo:.3g}-{hi:.3g}" if hi > lo + 5e-4 else f"{lo:.3g}"
                     for lo, hi in ranges)
    # the measured point just past the last range: what ends the envelope
    hi = ranges[-1][1]
    beyond = [x for x in xs if x > hi + 1e-9]
    if beyond:
        x = beyond[0]
        bad = [(abs(pts[f][x]), name, pts[f][x]) for f, name in features if x in pts[f]]
        _, name, e = max(bad)
        text += f" ({name} {100 * e:+.1f} %{more(x)} at {x:g})"
    else:
        text += f" (the whole {span})"
    return text


def summary(budget: float = 0.05) -> str:
    """The README's model table: per measured configuration, where each feature is inside the
    budget and the measured error that ends it."""
    from services.fluid.models import envelope_table as table

    rows = ["| model (grid) | wall reflection, a/h at the wall | propagation, a/h | "
            "beach run-up, non-breaking H/d | beach run-up, breaking H/d |",
            "|---|---|---|---|---|"]
    previous: dict[str, dict[str, list]] = {}
    for config, case, x, mesh, commit in getattr(table, "PREVIOUS_MESH", ()):
        previous.setdefault(config, {}).setdefault(f"{mesh}, commit {commit}", []).append(
            f"{case} {x:g}")
    for config, ov in table.CONFIGS.items():
        grid = ", ".join(o.split(".", 1)[1] for o in ov) or "no grid"
        if config in previous:
            grid += "; on the previous mesh, not re-measured: " + "; ".join(
                f"{', '.join(where)} ({mesh})" for mesh, where in previous[config].items())
        beach = ["not modelled"] * 2 if config.startswith("analytic") else [
            _limit_text(config, (("beach_runup_nonbreaking", "run-up"),), budget),
            _limit_text(config, (("beach_runup_breaking", "run-up"),), budget)]
        cells = [_limit_text(config, (("wall_runup", "run-up"), ("wall_force", "force")),
                             budget),
                 _limit_text(config, (("propagation_height", "crest height"),), budget),
                 *beach]
        rows.append(f"| {config} ({grid}) | " + " | ".join(cells) + " |")
    return "\n".join(rows)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", default="analytic,sgn,openfoam",
                    help="models or model:resolution labels to run (comma-separated; "
                    "default all), e.g. openfoam:coarse")
    ap.add_argument("--openfoam", default="wall,beach",
                    help="OpenFOAM cases to run: wall, beach (comma-separated)")
    ap.add_argument("--at", default="",
                    help="only these a/h or H/d (comma-separated), e.g. 0.2,0.4")
    ap.add_argument("--merge", action="store_true",
                    help="keep the existing JSON's points that are not run now")
    ap.add_argument("--json", type=Path, default=RESULTS,
                    help=f"where to write the points (default {RESULTS.relative_to(ROOT)}; "
                    "the table module is written only for the default)")
    ap.add_argument("--combine", type=Path, action="append", default=[],
                    help="also keep the points of this JSON (repeatable; newer wins)")
    ap.add_argument("--summary", action="store_true",
                    help="print the README's model table from the committed table; no runs")
    args = ap.parse_args()
    if args.summary:
        print(summary())
        return 0
    cfgs = configs()
    models = set(filter(None, args.only.split(",")))
    labels = [lb for lb, c in cfgs.items() if c.model in models or lb in models]
    if any(lb.startswith("openfoam") for lb in labels):
        from services.fluid.models.openfoam.environment import unavailable_reason

        why = unavailable_reason()
        if why:
            print(f"OpenFOAM not run: {why}")
            labels = [lb for lb in labels if not lb.startswith("openfoam")]
    if any(lb.startswith("sgn") for lb in labels):  # numba compiles on the first run
        run_unit(cfgs["sgn:default"], "scenarios/wall-flat.toml", [], 0.2)
    out_json: Path = args.json
    old = json.loads(out_json.read_text())["points"] if args.merge and out_json.exists() else []
    for extra in args.combine:
        add = json.loads(extra.read_text())["points"]
        keys = {_key(p) for p in add}
        old = [p for p in old if _key(p) not in keys] + add
    todo = plan(labels, set(args.openfoam.split(",")))
    if args.at:
        at = [float(v) for v in args.at.split(",")]
        todo = [t for t in todo if any(abs(t[2] - v) < 1e-9 for v in at)]
    state: dict = {}

    def save(rows: list[dict]) -> None:
        keys = {_key(p) for p in rows}
        points = mark_previous_meshes([p for p in old if _key(p) not in keys] + rows, cfgs)
        points.sort(key=lambda p: (list(cfgs).index(p["config"]) if p["config"] in cfgs
                                   else 99, p["case"], p.get("a_over_h", p.get("H_over_d"))))
        state["doc"] = {"meta": meta, "points": points, "cost": cost_summary(points)}
        out_json.parent.mkdir(parents=True, exist_ok=True)
        out_json.write_text(json.dumps(state["doc"], indent=1) + "\n")

    meta = {"command": COMMAND, "date": time.strftime("%Y-%m-%d"),
            "machine": platform.platform(), "python": platform.python_version(),
            "window_s": WINDOW, "wet_depth_over_d": WET, "wall_travel_h": WALL_TRAVEL,
            "configs": {lb: {"model": c.model, "resolution": c.resolution,
                             "overrides": list(c.overrides), "mesh": c.mesh}
                        for lb, c in cfgs.items()},
            "references": {
                "wall": "fully nonlinear potential flow, tests/data/wall_reflection_fnpf.csv",
                "propagation": "exact solitary wave, tests/data/solitary_wave_fnpf.csv",
                "beach": "Synolakis (1987) laboratory run-up on 1:19.85, power-law fits "
                         "(services/fluid/references/data.py)"}}
    run_points(todo, cfgs, save)
    if "doc" not in state:
        save([])
    print(f"wrote {out_json}")
    if out_json.resolve() == RESULTS.resolve():
        write_table_module(state["doc"])
        print(f"wrote {TABLE_MODULE.relative_to(ROOT)}")
    return 0


def mark_previous_meshes(points: list[dict], cfgs: dict[str, Config]) -> list[dict]:
    """Flag every OpenFOAM point measured on another mesh than the one its configuration asks
    for in this checkout (`previous_mesh`: that mesh and commit), e.g. the blockMesh flume's
    points after the cut-cell mesh replaced it; a point re-measured here carries no flag."""
    for p in points:
        p.pop("previous_mesh", None)
        cfg = cfgs.get(p["config"])
        if p["model"] == "openfoam" and cfg is not None and p.get("mesh") != cfg.mesh:
            p["previous_mesh"] = (f"{p.get('mesh', '?')}, commit {p.get('commit', '?')} "
                                  f"(openfoam code {p.get('openfoam_code_commit', '?')}); this "
                                  f"checkout meshes {cfg.mesh}: not re-measured on it")
    return points


def _errors(points: list[dict], case: str, column: str, x: str, **match) -> dict:
    """config -> ((x, error), ...) sorted by x, of the points of one case that did not fail."""
    out: dict[str, list] = {}
    for p in points:
        if p["case"] != case or "failed" in p or any(p.get(k) != v for k, v in match.items()):
            continue
        out.setdefault(p["config"], []).append((round(p[x], 6), round(p[column], 6)))
    return {k: tuple(sorted(v)) for k, v in out.items()}


def write_table_module(doc: dict) -> None:
    """services/fluid/models/envelope_table.py: what validity.py draws the envelopes from (a
    module, so the fluid service needs no file outside the package)."""
    pts, meta = doc["points"], doc["meta"]
    errors = {
        "wall_runup": _errors(pts, "wall", "runup_error", "a_over_h"),
        "wall_force": _errors(pts, "wall", "force_error", "a_over_h"),
        "propagation_height": {**_merge(_errors(pts, "wall", "amplitude_error", "a_over_h"),
                                        _errors(pts, "flat", "amplitude_error", "a_over_h"))},
        "propagation_speed": {**_merge(_errors(pts, "wall", "celerity_error", "a_over_h"),
                                       _errors(pts, "flat", "celerity_error", "a_over_h"))},
        "beach_runup_nonbreaking": _errors(pts, "beach", "runup_error", "H_over_d",
                                           breaking=False),
        "beach_runup_breaking": _errors(pts, "beach", "runup_error", "H_over_d", breaking=True),
    }
    lower = sorted({(p["config"], p["H_over_d"]) for p in pts
                    if p["case"] == "beach" and p.get("runup_is_lower_bound")})
    commits = sorted({f"{p['config']}: {p.get('commit', '?')}" for p in pts})
    meshes = sorted({f"{p['config']}: {p.get('mesh', '')} (openfoam code "
                     f"{p.get('openfoam_code_commit', '?')})" for p in pts
                     if p["model"] == "openfoam"})
    configs_ = {k: v["overrides"] for k, v in meta["configs"].items()}
    previous = sorted({(p["config"], p["case"], p.get("a_over_h", p.get("H_over_d")),
                        p.get("mesh", ""), p.get("commit", "?"))
                       for p in pts if p.get("previous_mesh")})
    text = f'''"""Measured errors of the fluid models against references of higher order.

GENERATED by bench/envelopes.py from bench/results/envelopes.json: do not edit, re-run
    {meta["command"]}
Errors are signed, relative: model / reference - 1. Features: wall run-up and peak excess
force (a/h, fully nonlinear potential flow), propagation crest height and speed after
{PROP_B:g} depths (a/h, exact solitary wave), beach run-up on 1:19.85 (H/d, Synolakis 1987
laboratory fits; non-breaking H/d <= 0.044, breaking above).
"""

DATE = {meta["date"]!r}
COMMITS = {tuple(commits)!r}
OPENFOAM_MESHES = {tuple(meshes)!r}
CONFIGS = {configs_!r}
# feature -> "model:resolution" -> ((x, error), ...)
ERRORS = {errors!r}
# beach points whose tongue reached the top of the beach: their error is a lower bound
LOWER_BOUND = {tuple(lower)!r}
COST = {doc["cost"]!r}
# OpenFOAM points measured on an earlier mesh than this checkout's (config, case, a/h or H/d,
# mesh, commit): not re-measured yet
PREVIOUS_MESH = {tuple(previous)!r}
'''
    TABLE_MODULE.write_text(text)
    subprocess.run([str(ROOT / ".venv" / "bin" / "ruff"), "format", "-q", str(TABLE_MODULE)],
                   check=False, timeout=60)


def _merge(a: dict, b: dict) -> dict:
    out = {k: list(v) for k, v in a.items()}
    for k, v in b.items():
        out.setdefault(k, []).extend(v)
    return {k: tuple(sorted(v)) for k, v in out.items()}


if __name__ == "__main__":
    raise SystemExit(main())
