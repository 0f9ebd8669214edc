"""Validity envelopes of the fluid models, drawn from measured error, and `auto`.

A model is valid for a scene when every feature of the scene lies where the model's measured
error is inside the error budget, `fluid.error_budget` (a relative error on peak force and
run-up; its default is stated once, in services/scene/settings_fluid.py). The errors are
those bench/envelopes.py measured against references of higher order than the models
(services/fluid/models/envelope_table.py, generated from bench/results/envelopes.json):

- propagation: the incident wave a/h = H/d over the flat bed; crest height after 12 depths
  of travel against the exact solitary wave, which keeps its height;
- wall reflection: a/h = H/d_w with d_w the still depth at the caisson base (the structure's
  toe): maximum run-up and peak excess force at a vertical wall on a flat bed, against fully
  nonlinear potential flow (tests/data/wall_reflection_fnpf.csv, a/h 0.05-0.50);
- beach run-up and breaking: H/d on a plane beach; the wave breaks when H/d exceeds the
  laboratory onset (0.044 on 1:19.85; Synolakis's H/d > 0.818 (cot beta)^(-10/9) on other
  slopes), and the run-up of the regime it is in is judged against Synolakis's (1987)
  laboratory run-up on 1:19.85 (other slopes have no measured error);
- breaking at the wall: H/d_w above McCowan's 0.78 lies beyond every wall measurement.

A feature above the measured range has no measured error, and a model is not valid there;
below it, the error at the smallest measured amplitude stands (the errors vanish with the
amplitude: every model tends to the linear wave).
Besides the measured features, what a model cannot represent at all: run-up on a beach (the
analytic model), a moving wall for two-way coupling (analytic, openfoam), SGN's mild-slope
assumption (bed slopes up to 1:1; an assumption, not a measurement), and overtopping
(`check_overtopping`): the reduced models end at the caisson face and treat it as infinitely
high, so where the estimated run-up on the wall (wall_run_up) exceeds the crest freeboard and
armour units or gauges stand shoreward of the wall, whose loads and readings come from the
overtopping water, they are refused; only the VOF model carries that water (laminar unless
fluid.turbulence names a RAS model, k-omega SST or k-epsilon; the reduced models have no
turbulence model, and no envelope here measures the turbulence itself).

The grid a scene gives a model is matched to a measured one: the errors of the finest
measured grid that is not finer than the scene's stand for it (SGN: fluid.cell_size_m / d;
OpenFOAM: fluid.resolution, or the cell height over d on the blockMesh flume); a grid
coarser than every measured one has no measured error.

`auto` picks the cheapest valid model (analytic, sgn, openfoam). OpenFOAM is the model of
highest order, the reference where no other exists: auto falls back to it when no model is
valid, and an explicit choice of it is refused only for what it cannot do (two-way coupling),
not for an unmeasured or over-budget error, which is reported. The reduced models outside
their envelope are refused with a ScenarioError naming `fluid.model`, unless
fluid.proceed_outside_validity is true.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from services.fluid.models import envelope_table as table
from services.fluid.models.solitary import wall_run_up
from services.scene.errors import ScenarioError
from services.scene.model import Scene

BREAKING_HD = 0.78  # McCowan's breaking limit H/d of a solitary wave
MODELS_BY_COST = ("analytic", "sgn", "openfoam")
SYNOLAKIS_COT = 19.85  # the laboratory beach (Synolakis 1987)
SYNOLAKIS_ONSET = 0.044  # breaking on the run-up from this H/d on 1:19.85
SGN_MAX_SLOPE = 1.0  # SGN's mild-slope assumption (not measured)

# Grids the errors were measured at (bench/envelopes.py, h = 1 m): SGN cell / d; OpenFOAM's
# blockMesh flume: cell height / d (its cell width is 5 times that).
MEASURED_GRIDS = {
    "sgn": (("coarse", 0.1), ("default", 0.05), ("fine", 0.025)),
    "openfoam": (("coarse", 0.04), ("medium", 0.02)),
}
OPENFOAM_RESOLUTIONS = ("coarse", "medium", "fine")  # coarsest first


@dataclass(frozen=True)
class SceneFeatures:
    steepness: float  # incident H/d
    wall: bool
    wall_steepness: float | None  # H/d_w at the caisson base
    freeboard_ratio: float | None  # Rc/H, Rc the crest above still water
    max_slope: float  # steepest bed slope seaward of the wall
    beach: bool
    beach_slope: float | None  # S of the 1:S beach
    beach_breaking: bool | None  # by the laboratory onset
    two_way: bool
    run_up_over_freeboard: float | None = None  # wall_run_up / Rc (inf when Rc <= 0)
    shoreward_targets: tuple[str, ...] = ()  # armour units and gauges behind the wall


def nonbreaking_limit(slope: float) -> float:
    """Largest H/d that does not break on a 1:S beach (Synolakis 1987): the laboratory onset
    0.044 on 1:19.85, else H/d < 0.818 S^(-10/9)."""
    if abs(slope - SYNOLAKIS_COT) < 1e-6:
        return SYNOLAKIS_ONSET
    return 0.818 * slope ** (-10.0 / 9.0)


def features(scene: Scene) -> SceneFeatures:
    w = scene.wave
    e = w.height / w.depth
    still = scene.water.still_level
    wall_st = fb = None
    x_end = scene.domain[1]
    if scene.wall is not None:
        dw = still - scene.wall.y_base
        wall_st = w.height / dw if dw > 0 else math.inf
        fb = (scene.wall.y_top - still) / w.height
        x_end = scene.wall.x
    bed = scene.bed
    dx = np.diff(bed[:, 0])
    dy = np.diff(bed[:, 1])
    seg = (bed[:-1, 0] < x_end) & (dx > 0)
    slopes = np.abs(dy[seg] / dx[seg]) if seg.any() else np.zeros(1)
    max_slope = float(slopes.max()) if slopes.size else 0.0
    beach = scene.scenario.beach
    slope = breaking = None
    if beach is not None:
        slope = float(beach.slope)
        breaking = e > nonbreaking_limit(slope)
    ratio = None
    behind: tuple[str, ...] = ()
    if scene.wall is not None:
        rc = scene.wall.y_top - still
        run_up = wall_run_up(scene) or 0.0
        ratio = math.inf if rc <= 0 else run_up / rc
        x_rear = scene.wall.x + scene.wall.width
        behind = tuple(b.name for b in scene.blocks
                       if b.kind == "armour" and float(b.centroid[0]) > x_rear)
        behind += tuple(n for n, x in zip(scene.gauges.names, scene.gauges.x, strict=True)
                        if x >= scene.wall.x)
    return SceneFeatures(e, scene.wall is not None, wall_st, fb, max_slope, beach is not None,
                         slope, breaking, scene.scenario.coupling.mode == "two-way", ratio,
                         behind)


# ---- the measured errors ------------------------------------------------------------------

@dataclass(frozen=True)
class Finding:
    """One feature of a scene judged for one model."""

    feature: str
    ok: bool
    detail: str
    error: float | None = None  # expected |relative error| from the table (None: none)
    capability: bool = False  # something the model cannot represent (not a measurement)


def expected_error(feature: str, config: str, x: float) -> float | None:
    """|error| of `config` for `feature` at x, linearly interpolated between the measured
    points; below the smallest measured x the error measured there (every model tends to
    the linear wave, exact for all of them, as the amplitude vanishes); None above the largest
    measured x or where nothing was measured."""
    pts = table.ERRORS.get(feature, {}).get(config)
    if not pts:
        return None
    xs = np.array([p[0] for p in pts])
    es = np.abs(np.array([p[1] for p in pts]))
    if x > xs[-1] + 1e-9:
        return None
    return float(np.interp(x, xs, es))


def measured_range(feature: str, config: str) -> tuple[float, float] | None:
    pts = table.ERRORS.get(feature, {}).get(config)
    return (pts[0][0], pts[-1][0]) if pts else None


def envelope_limit(feature: str, config: str, budget: float) -> tuple[float, float] | None:
    """[lo, hi]: the range from the smallest measured point over which the interpolated error
    stays inside the budget (None: already over it at the smallest measured point)."""
    pts = table.ERRORS.get(feature, {}).get(config)
    if not pts or abs(pts[0][1]) > budget:
        return None
    lo = hi = pts[0][0]
    for (x0, e0), (x1, e1) in itertools.pairwise(pts):
        a0, a1 = abs(e0), abs(e1)
        if a1 <= budget:
            hi = x1
            continue
        hi = x0 + (budget - a0) / (a1 - a0) * (x1 - x0)
        break
    return lo, hi


def valid_ranges(feature: str, config: str, budget: float) -> list[tuple[float, float]]:
    """Every [lo, hi] of the measured range where the interpolated error is inside the budget
    (an error that changes sign can leave the budget and come back)."""
    pts = table.ERRORS.get(feature, {}).get(config)
    if not pts:
        return []
    xs = np.array([p[0] for p in pts])
    es = np.abs(np.array([p[1] for p in pts]))
    out: list[tuple[float, float]] = []
    start = xs[0] if es[0] <= budget else None
    for x0, x1, e0, e1 in zip(xs[:-1], xs[1:], es[:-1], es[1:], strict=True):
        if (e0 <= budget) == (e1 <= budget):
            continue
        cross = float(x0 + (budget - e0) / (e1 - e0) * (x1 - x0))
        if start is None:
            start = cross
        else:
            out.append((float(start), cross))
            start = None
    if start is not None:
        out.append((float(start), float(xs[-1])))
    return out


def signed_error(feature: str, config: str, x: float) -> float | None:
    """The signed error (interpolated) for display: + above the reference."""
    pts = table.ERRORS.get(feature, {}).get(config)
    if not pts or expected_error(feature, config, x) is None:
        return None
    return float(np.interp(x, [p[0] for p in pts], [p[1] for p in pts]))


def _openfoam_settings(scene: Scene) -> tuple[str | None, float]:
    """(fluid.resolution if the OpenFOAM model of this checkout has it, cell height / d).
    Most OpenFOAM errors of envelope_table were measured on the earlier blockMesh flume (cell
    height / d 0.04 and 0.02 named coarse and medium; envelope_table.PREVIOUS_MESH lists
    them, the coarse wall point at a/h = 0.4 is the cut-cell mesh's): the cut-cell mesh's
    resolutions are matched to them by name until bench/envelopes.py has rerun them all."""
    fs = scene.scenario.fluid
    res = getattr(fs, "resolution", None)
    dy = getattr(fs, "openfoam_cell_height_m", None) or fs.cell_size_m / 2.0
    return res, dy / scene.wave.depth


def measured_config(model: str, scene: Scene) -> tuple[str | None, str]:
    """(the measured configuration whose errors stand for the scene's grid, a note): the
    finest measured grid not finer than the scene's; None when the scene's grid is coarser
    than every measured one."""
    if model == "analytic":
        return "analytic:default", "no grid"
    if model == "openfoam":
        res, ratio = _openfoam_settings(scene)
        if res is not None:
            measured = [r for r, _ in MEASURED_GRIDS["openfoam"]]
            rank = OPENFOAM_RESOLUTIONS.index
            usable = [r for r in measured if rank(r) <= rank(res)]
            if not usable:
                return None, f"fluid.resolution = {res}: coarser than every measured mesh"
            return f"openfoam:{usable[-1]}", f"fluid.resolution = {res}"
        note = f"cell height {ratio:.3g} d"
    else:
        ratio = scene.scenario.fluid.cell_size_m / scene.wave.depth
        note = f"cell {ratio:.3g} d"
    usable = [name for name, r in MEASURED_GRIDS[model] if r >= ratio * (1 - 1e-9)]
    if not usable:
        coarsest = max(r for _, r in MEASURED_GRIDS[model])
        return None, f"{note}: coarser than every measured grid ({coarsest:g} d)"
    return f"{model}:{usable[-1]}", note


def _lower_bound(feature: str, config: str, x: float) -> bool:
    """Whether a measured point the error at x is drawn from is only a lower bound (a beach
    run-up that reached the top of the beach)."""
    if feature not in ("beach_runup_nonbreaking", "beach_runup_breaking"):
        return False
    xs = [p[0] for p in table.ERRORS.get(feature, {}).get(config, ())]
    near = [v for v in xs if abs(v - x) < 1e-9]
    if not near:
        i = int(np.searchsorted(xs, x))
        near = xs[max(i - 1, 0): i + 1]
    return any(c == config and v in near for c, v in table.LOWER_BOUND)


def _pct(v: float) -> str:
    return f"{100 * v:+.1f} %"


def _judge(feature: str, label: str, config: str | None, items: list[tuple[str, str, float]],
           budget: float) -> Finding:
    """A measured feature: every (quantity, table feature, x) inside the budget."""
    if config is None:
        return Finding(feature, False, f"{label}: no measured error at this grid")
    parts, worst, ok = [], 0.0, True
    for quantity, key, x in items:
        err = expected_error(key, config, x)
        if err is None:
            rng = measured_range(key, config)
            where = f"measured up to {rng[1]:g}" if rng else "not measured"
            return Finding(feature, False, f"{label}: {quantity} above the measured range "
                           f"({where})")
        s = signed_error(key, config, x)
        bound = _lower_bound(key, config, x)
        parts.append(f"{quantity} {_pct(s)}{' or more' if bound else ''}")
        worst = max(worst, err)
        ok &= err <= budget
    verdict = "inside" if ok else "outside"
    return Finding(feature, ok, f"{label}: {', '.join(parts)} ({verdict} the "
                   f"{100 * budget:g} % budget)", worst)


@dataclass(frozen=True)
class Context:
    """What every feature check sees: the model, the measured configuration standing for the
    scene's grid (None: none), the scene, its features and the error budget."""

    model: str
    config: str | None
    scene: Scene
    features: SceneFeatures
    budget: float


# A feature check: the findings of one feature of the scene for one model ([] where the
# scene does not have the feature). assess() runs every check in FEATURE_CHECKS.
FeatureCheck = Callable[[Context], list[Finding]]


def check_propagation(c: Context) -> list[Finding]:
    e = c.features.steepness
    return [_judge("propagation", f"incident H/d = {e:.3f}", c.config,
                   [("crest height after 12 d", "propagation_height", e)], c.budget)]


def check_wall(c: Context) -> list[Finding]:
    f = c.features
    if not f.wall:
        return []
    e = f.wall_steepness
    out = [_judge("wall reflection", f"H/d at the caisson base = {e:.3f}", c.config,
                  [("run-up", "wall_runup", e), ("peak force", "wall_force", e)], c.budget)]
    if e > BREAKING_HD:
        out.append(Finding("breaking at the wall", False,
                           f"H/d at the caisson base = {e:.3f} > {BREAKING_HD} (McCowan): the "
                           "wave breaks at the wall or before it, beyond every measured point"))
    return out


def check_beach(c: Context) -> list[Finding]:
    f = c.features
    if not f.beach:
        return []
    if c.model == "analytic":
        return [Finding("beach run-up", False, "run-up on a sloping beach is not modelled",
                        capability=True)]
    regime = "breaking" if f.beach_breaking else "non-breaking"
    label = (f"H/d = {f.steepness:.3f} on 1:{f.beach_slope:g}, {regime} (laboratory onset "
             f"H/d = {nonbreaking_limit(f.beach_slope):.3g})")
    if abs(f.beach_slope - SYNOLAKIS_COT) > 1e-6:
        return [Finding("beach run-up", False, f"{label}: run-up measured on 1:{SYNOLAKIS_COT}"
                        " only (Synolakis 1987)")]
    key = "beach_runup_breaking" if f.beach_breaking else "beach_runup_nonbreaking"
    return [_judge("beach run-up", label, c.config, [("run-up", key, f.steepness)], c.budget)]


def check_capabilities(c: Context) -> list[Finding]:
    model, f = c.model, c.features
    out = []
    if f.two_way and model != "sgn":
        out.append(Finding("two-way coupling", False,
                           "two-way coupling needs a wall that moves with the caisson",
                           capability=True))
    if model == "sgn" and f.max_slope > SGN_MAX_SLOPE:
        out.append(Finding("bed slope", False, f"bed slope {f.max_slope:.3f} steeper than "
                           f"{SGN_MAX_SLOPE:g} (SGN's mild-slope assumption)", capability=True))
    return out


# Overtopping: the reduced models end at the caisson face. The freeboard limits the models had
# (the wave overtops when Rc/H is low), and the refusal of scenes whose run-up exceeds the
# crest with armour units or gauges shoreward of the wall.
MIN_FREEBOARD_RATIO = {"analytic": 0.8, "sgn": 0.5}


def check_overtopping(c: Context) -> list[Finding]:
    """What a model cannot carry over the crest (a capability, not a measurement)."""
    f = c.features
    out = []
    limit = MIN_FREEBOARD_RATIO.get(c.model)
    if limit is not None and f.freeboard_ratio is not None and f.freeboard_ratio < limit:
        out.append(Finding("overtopping", False, f"the wave overtops the caisson (Rc/H = "
                           f"{f.freeboard_ratio:.2f} < {limit}) and overtopping is not "
                           "resolved", capability=True))
    if (c.model in MIN_FREEBOARD_RATIO and f.shoreward_targets
            and f.run_up_over_freeboard is not None and f.run_up_over_freeboard > 1.0):
        names = ", ".join(f.shoreward_targets)
        out.append(Finding("overtopping onto the shoreward side", False,
                           f"the wave runs up about {f.run_up_over_freeboard:.1f} times the "
                           f"crest freeboard and overtops the caisson, and {names} stand behind "
                           "it: their loads come from the overtopping water, which this model "
                           "does not carry (it treats the wall as infinitely high)",
                           capability=True))
    return out


MESH_SIZE = "mesh size"


def check_mesh_size(c: Context) -> list[Finding]:
    """OpenFOAM's mesh for this scene, estimated before meshing, against
    fluid.openfoam_max_cells: a resource limit, not a measurement (the cells grow as 1/H^2
    with the wave height H, so a small wave on a long beach would mesh to tens of millions)."""
    if c.model != "openfoam":
        return []
    try:
        cells, near = openfoam_grid(c.scene)
    except Exception:  # no flume for this scene (a wave too long, ...): the run says why
        return []
    cap = c.scene.scenario.fluid.openfoam_max_cells
    detail = (f"about {cells:,} cells (near cells {near:.3g} m, fluid.resolution = "
              f"{c.scene.scenario.fluid.resolution})")
    if cells <= cap:
        return [Finding(MESH_SIZE, True, f"{detail}, within fluid.openfoam_max_cells = "
                        f"{cap:,}", capability=True)]
    return [Finding(MESH_SIZE, False, f"{detail}, above fluid.openfoam_max_cells = {cap:,}",
                    capability=True)]


# Every feature a scene is judged on, in the order advise lists them. A new rule (a feature
# measured or a capability) is one more FeatureCheck here.
FEATURE_CHECKS: tuple[FeatureCheck, ...] = (
    check_propagation, check_wall, check_beach, check_capabilities, check_overtopping,
    check_mesh_size)


@dataclass(frozen=True)
class Assessment:
    """A model judged for a scene: every feature, and the measured grid that stood for it."""

    model: str
    config: str | None
    grid_note: str
    budget: float
    findings: tuple[Finding, ...]

    @property
    def valid(self) -> bool:
        return all(x.ok for x in self.findings)

    @property
    def reasons(self) -> list[str]:
        return [x.detail for x in self.findings if not x.ok]

    @property
    def expected_error(self) -> float | None:
        """The largest measured error over the scene's features (None: none measured)."""
        errs = [x.error for x in self.findings if x.error is not None]
        return max(errs) if errs else None

    @property
    def unmeasured(self) -> list[str]:
        """Features of the scene that no measurement covers for this model."""
        return [x.feature for x in self.findings if x.error is None and not x.capability]


def assess(model: str, scene: Scene) -> Assessment:
    f = features(scene)
    budget = scene.scenario.fluid.error_budget
    config, note = measured_config(model, scene)
    found = [] if config is not None else [Finding("grid", False, note)]
    ctx = Context(model, config, scene, f, budget)
    found += [x for check in FEATURE_CHECKS for x in check(ctx)]
    return Assessment(model, config, note, budget, tuple(found))


def violations(model: str, scene: Scene) -> list[str]:
    return assess(model, scene).reasons


def choose_model(scene: Scene) -> str:
    """The cheapest model valid for every feature of the scene; "openfoam" when none is."""
    for name in MODELS_BY_COST:
        if assess(name, scene).valid:
            return name
    return "openfoam"


def check_model(model: str, scene: Scene) -> None:
    """Raise ScenarioError [fluid.model] if the scene is outside the model's envelope (for
    openfoam: only what it cannot do)."""
    a = assess(model, scene)
    too_big = [x for x in a.findings if x.feature == MESH_SIZE and not x.ok]
    if too_big:  # a resource limit: fluid.proceed_outside_validity does not lift it
        raise ScenarioError("fluid.openfoam_max_cells", _too_big(scene, too_big[0].detail))
    bad = [x.detail for x in a.findings if not x.ok and (model != "openfoam" or x.capability)]
    if bad and not scene.scenario.fluid.proceed_outside_validity:
        raise ScenarioError(
            "fluid.model",
            f"the '{model}' model is not valid for this scene: " + "; ".join(bad)
            + ". Choose another model (fluid.model = \"auto\" picks one; `cosim advise` says "
            "why), widen fluid.error_budget, or set fluid.proceed_outside_validity = true to "
            "run it anyway")


def _too_big(scene: Scene, detail: str) -> str:
    """Why an OpenFOAM run is refused for its mesh size, with its expected time and what to
    change."""
    est = expected_cost("openfoam", scene)
    hours = "" if est is None else f", about {est.wall_s / 3600:,.0f} h of interFoam"
    auto = (" (fluid.model = \"auto\" falls back to openfoam when no reduced model is valid "
            "within fluid.error_budget)" if scene.scenario.fluid.model == "auto" else "")
    return (f"the OpenFOAM mesh of this scene would have {detail}{hours}{auto}. Choose a "
            "coarser fluid.resolution or a larger fluid.openfoam_near_cell_m, a reduced model "
            "with a wider fluid.error_budget (`cosim advise` gives each model's error), or "
            "raise fluid.openfoam_max_cells")


def warnings(model: str, scene: Scene) -> list[str]:
    """Soft limits: what the model neglects in this scene (reported, not refused)."""
    out = []
    if scene.wall is not None and model != "openfoam":
        still = scene.water.still_level
        run_up = wall_run_up(scene)
        rc = scene.wall.y_top - still
        if run_up > rc:
            out.append(f"the wave would run up about {run_up:.1f} m on the wall, above the "
                       f"crest freeboard {rc:.1f} m: the wall is treated as infinitely high "
                       "(overtopping neglected)")
    if model == "openfoam":
        a = assess(model, scene)
        out += [f"not measured or over budget: {x.detail}" for x in a.findings
                if not x.ok and not x.capability]
    return out


# ---- cost -------------------------------------------------------------------------------

def openfoam_grid(scene: Scene) -> tuple[int, float]:
    """(cells, smallest cell size m) of the OpenFOAM mesh for this scene, estimated without
    meshing: the cut-cell mesher's rows and columns (services/fluid/models/openfoam/mesh.py)
    times the fluid's share of the flume's box."""
    from services.fluid.models.openfoam import mesh
    from services.fluid.models.openfoam.fields import case_start
    from services.fluid.models.openfoam.flume import build_flume, cell_sizes
    from services.fluid.models.solitary import wave_of

    sizes = cell_sizes(scene)
    wave = wave_of(scene)
    x_wall = scene.wall.x if scene.wall is not None else scene.domain[1]
    x_start, t_offset = case_start(wave)
    duration = scene.scenario.coupling.duration_s
    fl = build_flume(scene, sizes, max(0.0, duration - t_offset),
                     max(0.0, (x_wall - x_start) / wave.c))
    return mesh.estimated_cells(fl), sizes.near


def grid(model: str, scene: Scene) -> tuple[int, float]:
    """(cells, smallest cell size m) of the model's grid for this scene ((0, 0) without one)."""
    if model == "sgn":
        from services.fluid.models.sgn import SGNModel

        m = SGNModel(scene)
        return m.n, m.dx
    if model == "openfoam":
        return openfoam_grid(scene)
    return 0, 0.0


@dataclass(frozen=True)
class CostEstimate:
    wall_s: float
    cells: int
    steps: int
    basis: str


def expected_cost(model: str, scene: Scene) -> CostEstimate | None:
    """Expected wall time of the fluid unit alone for this scene on an idle machine, from the
    measured cost (envelope_table.COST, CPU seconds): cells x steps x seconds per cell-step,
    with the steps from the
    Courant condition, k duration sqrt(g d) / (cfl dx_min), k measured (OpenFOAM: at least
    two a window); the analytic model:
    windows x (probes + gauges) x seconds per output and window. None where nothing was
    measured."""
    cost = table.COST.get(model)
    cp = scene.scenario.coupling
    windows = max(1, round(cp.duration_s / cp.window_s))
    if cost is None:
        return None
    if model == "analytic":
        per = cost.get("s_per_output_window")
        if per is None:
            return None
        outputs = scene.probes.count + scene.gauges.count
        return CostEstimate(windows * outputs * per, 0, windows,
                            f"{1e6 * per:.2g} us per probe or gauge and window")
    cells, size = grid(model, scene)
    k = cost["courant_factor"]
    c0 = math.sqrt(scene.water.gravity * scene.wave.depth)
    floor = windows
    if model == "openfoam":
        # interFoam simulates from the wave's start on, and never takes fewer than two steps
        # a window: its sampling function objects land a step on every window and its time
        # step grows at most 1.2x a step, so where the Courant number allows a whole window
        # the step stays at half of one (the paper scene, coarse: 200 steps per simulated
        # second before the wave arrives, at a Courant number of 0.06)
        from services.fluid.models.openfoam.fields import case_start
        from services.fluid.models.solitary import wave_of

        simulated = max(cp.window_s, cp.duration_s - case_start(wave_of(scene))[1])
        floor = 2 * math.ceil(simulated / cp.window_s)
    # k was measured against the scenario's duration (bench/envelopes.py), so it scales it
    steps = max(floor, math.ceil(k * cp.duration_s * c0 / (scene.scenario.fluid.cfl * size)))
    per = cost["s_per_cell_step"]
    basis = f"{1e6 * per:.2g} us per cell-step"
    wall = cells * steps * per
    if model == "openfoam":
        from services.fluid.models.openfoam import parallel

        n = parallel.ranks(scene.scenario.fluid.processes, cells)
        if n > 1:
            gain = parallel.speedup(n)
            wall /= gain
            basis += f", on {n} ranks {gain:.2g} x faster"
    return CostEstimate(wall, cells, steps, basis)
