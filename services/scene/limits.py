"""Bounds on the work a scenario asks for, checked before anything is built.

Every value that sizes the work (the domain against the cell size, the probe spacing against
the loaded edges, the armour size against the drop that places each unit, the windows, the DDA
steps, the settling steps) is finite and bounded by the schema; these checks bound their
combinations, so a scenario that passes validation cannot exhaust the memory or hang the scene
builder. Each error states the work the scenario would take and what would be accepted."""

from __future__ import annotations

import math

from services.scene.errors import ScenarioError

MAX_WINDOWS = 10_000_000  # coupling windows of a run (one record per signal each)
MAX_DDA_STEPS = 1_000_000_000  # DDA sub-steps at the largest step over the whole run
MAX_SETTLE_STEPS = 1_000_000
MAX_FLUID_CELLS = 2_000_000  # SGN grid cells (a few tens of arrays of that length)
MAX_FOAM_CELLS = 20_000_000  # OpenFOAM cells (about 1 GB of memory per million for interFoam)
MAX_PROBES = 20_000  # probe points (every window logs a pressure for each)
MAX_DROP_STEPS = 1000  # placement steps of one armour unit (each a polygon intersection test)
DROP_STEP_FRACTION = 16  # the builder lowers a unit by size/16 per step (builder._drop)


def _n(x: float) -> str:
    return f"{x:.3g}"


def work_errors(sc) -> list[ScenarioError]:
    """The scenario's work checked against the bounds above (see the module docstring)."""
    errs: list[ScenarioError] = []
    cp = sc.coupling
    windows = cp.duration_s / cp.window_s
    if windows > MAX_WINDOWS:
        errs.append(ScenarioError(
            "coupling.window_s",
            f"got {cp.window_s:g} s for coupling.duration_s = {cp.duration_s:g} s: "
            f"{_n(windows)} windows; expected at most {MAX_WINDOWS:.0e} (window_s >= "
            f"{cp.duration_s / MAX_WINDOWS:.3g} s)"))
    dda = sc.dda
    steps = cp.duration_s / dda.time_step_s
    if steps > MAX_DDA_STEPS:
        errs.append(ScenarioError(
            "dda.time_step_s",
            f"got {dda.time_step_s:g} s: {_n(steps)} DDA steps for {cp.duration_s:g} s "
            f"simulated; expected at most {MAX_DDA_STEPS:.0e}"))
    settle = dda.settle_s / dda.settle_step_s if dda.settle_s > 0 else 0.0
    if settle > MAX_SETTLE_STEPS:
        errs.append(ScenarioError(
            "dda.settle_step_s",
            f"got {dda.settle_step_s:g} s: {_n(settle)} settling steps for dda.settle_s = "
            f"{dda.settle_s:g} s; expected at most {MAX_SETTLE_STEPS:.0e}"))
    errs += _fluid_errors(sc)
    errs += _probe_errors(sc)
    errs += _armour_errors(sc)
    return errs


def _fluid_errors(sc) -> list[ScenarioError]:
    fs, w = sc.fluid, sc.wave
    if fs.model == "analytic":
        return []
    wall = sc.caisson_x()
    x1 = wall if wall is not None else sc.domain.length_m
    # the SGN grid starts seaward of x = 0 by the wave's extent (models/sgn.py, inlet "extend")
    x0 = min(0.0, w.crest_x_m - 40.0 * w.depth_m - fs.inlet_zone_depths * w.depth_m)
    cells = (x1 - x0) / fs.cell_size_m
    errs = []
    if fs.model in ("auto", "sgn") and cells > MAX_FLUID_CELLS:
        errs.append(ScenarioError(
            "fluid.cell_size_m",
            f"got {fs.cell_size_m:g} m over a {x1 - x0:.4g} m grid: {_n(cells)} cells; "
            f"expected at most {MAX_FLUID_CELLS:.0e} (cell_size_m >= "
            f"{(x1 - x0) / MAX_FLUID_CELLS:.3g} m)"))
    if fs.model == "openfoam":
        near, far = _foam_sizes(sc)
        top = w.depth_m + 3 * w.height_m
        blocks = 0.0  # width of the structure zone meshed at the near size
        if sc.caisson is not None:
            base = sc.mound.height_m if sc.mound is not None else 0.0
            top = max(top, 1.5 * (base + sc.caisson.height_m))
            blocks = sc.caisson.width_m + 4 * sc.caisson.height_m
        if sc.armour is not None and sc.armour.count > 0:
            blocks += 2 * sc.armour.count * sc.armour.size_m
        # the flume may run up to twice the domain shoreward (the outflow end)
        foam = 2 * sc.domain.length_m * top / far**2 + blocks * top / near**2
        if foam > MAX_FOAM_CELLS:
            errs.append(ScenarioError(
                "fluid.openfoam_near_cell_m",
                f"got cells of {near:.3g} m at the structure and {far:.3g} m in the far field "
                f"over {sc.domain.length_m:g} x {top:.3g} m: about {_n(foam)} OpenFOAM cells; "
                f"expected at most {MAX_FOAM_CELLS:.0e} (larger openfoam_near_cell_m / "
                "openfoam_far_cell_m or a coarser fluid.resolution)"))
    return errs


RESOLUTION_FACTOR = {"coarse": math.sqrt(2.0), "medium": 1.0, "fine": 1.0 / math.sqrt(2.0)}


def _foam_sizes(sc) -> tuple[float, float]:
    """(near, far) OpenFOAM cell sizes as services/fluid/models/openfoam/flume.cell_sizes
    makes them, from the scenario alone (before the scene is built)."""
    fs = sc.fluid
    d = [sc.armour.size_m] if sc.armour is not None and sc.armour.count > 0 else []
    if sc.caisson is not None:
        d += [sc.caisson.width_m, sc.caisson.height_m]
    base = min([sc.wave.height_m / 24.0] + [x / 8.0 for x in d])
    near = fs.openfoam_near_cell_m or base * RESOLUTION_FACTOR[fs.resolution]
    far = fs.openfoam_far_cell_m or 4.0 * near
    return near, max(far, near)


def _points(length: float, spacing: float) -> float:
    """Probe points the builder puts on one edge: ceil(L / ds) + 1 (inf when that overflows)."""
    seg = length / spacing
    return (max(1.0, math.ceil(seg - 1e-9)) if seg < 1e15 else seg) + 1


def _edge_points(vertices, spacing: float) -> float:
    n = len(vertices)
    return sum(_points(math.hypot(vertices[(k + 1) % n][0] - vertices[k][0],
                                  vertices[(k + 1) % n][1] - vertices[k][1]), spacing)
               for k in range(n))


def _probe_errors(sc) -> list[ScenarioError]:
    ds = sc.probes.spacing_m
    count = 0.0
    if sc.caisson is not None:
        c = sc.caisson
        count += 2 * (_points(c.height_m, ds) + _points(c.width_m, ds))
    a = sc.armour
    if a is not None and a.count > 0 and a.size_m >= 1e-3:
        from services.scene.shapes import unit_section

        count += a.count * _edge_points(unit_section(a.shape, a.size_m).tolist(), ds)
    elif a is not None and a.count > 0:
        count += a.count * 4 * _points(a.size_m, ds)
    if count > MAX_PROBES:
        return [ScenarioError(
            "probes.spacing_m",
            f"got {ds:g} m: {_n(count)} probe points on the caisson and armour edges (each "
            f"logged every window); expected at most {MAX_PROBES} (a larger spacing_m)")]
    return []


MIN_UNIT_M = 1e-3  # armour units placed by hand (positions_m): the DDA's step scales with them


def _armour_errors(sc) -> list[ScenarioError]:
    a, c = sc.armour, sc.caisson
    if a is None or a.count == 0 or c is None:
        return []
    if a.positions_m is not None:
        if a.size_m >= MIN_UNIT_M:
            return []
        step = sc.dda.max_displacement_ratio * a.size_m
        return [ScenarioError(
            "armour.size_m",
            f"got {a.size_m:g} m: the DDA moves a block by at most dda.max_displacement_ratio "
            f"x its size per sub-step ({step:.3g} m), so these units would need about "
            f"{_n(sc.coupling.duration_s * 1.0 / step)} sub-steps to move at 1 m/s; expected "
            f"at least {MIN_UNIT_M:g} m")]
    rows = math.ceil((math.sqrt(8 * a.count + 1) - 1) / 2) if a.layout == "pyramid" else 1
    drop = c.height_m + (4 + rows) * a.size_m  # from above the crest down to the berm
    steps = DROP_STEP_FRACTION * drop / a.size_m
    if steps > MAX_DROP_STEPS:
        need = DROP_STEP_FRACTION * c.height_m / (MAX_DROP_STEPS - DROP_STEP_FRACTION
                                                  * (4 + rows))
        return [ScenarioError(
            "armour.size_m",
            f"got {a.size_m:g} m: placing each unit behind the {c.height_m:g} m caisson takes "
            f"{_n(steps)} drop steps of size/{DROP_STEP_FRACTION}; expected at most "
            f"{MAX_DROP_STEPS} (armour.size_m >= {need:.3g} m, or give armour.positions_m)")]
    return []
