"""`cosim study paper`: the paper's section 4 reproduced beside its numbers, as a Markdown
report (report.md) with PNGs, built from sweeps of normal runs (reused on a rerun).

Sections:
1. IWH_max against the seaward slope 1:S, S = 1..4 (paper Fig. 12-13, Eq. 28), with our fit
   of Eq. 28 and a check of the paper's own coefficients against its own points.
2. SD of Eq. 29 over the six shoreward armour units for cube, accropod and tetrapod (Fig. 17).
3. Cohesion 0 against C = 2 MPa, sigma_t = 0.7 MPa, units 2 and 5 (Fig. 18-19).
4. TKE around the structure for three porous-layer thicknesses at t = 24 s (Fig. 14).

A section whose inputs the fluid or DDA model of this checkout cannot provide says so and
why, from what its runs measured (e.g. no wave load reached the armour units); it never
draws a placeholder. IWH_max is defined in IWH_DEFINITION, exactly as measured here.
"""

from __future__ import annotations

import itertools
import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

PAPER_SLOPES = (1.0, 2.0, 3.0, 4.0)
PAPER_IWH_M = (1.86, 3.71, 5.57, 9.28)  # Fig. 12 (a)-(d)
PAPER_ALPHA = (0.41, 1.45, 0.5)  # Eq. 28
IWH_GAUGE = "IWH"
IWH_OFFSET_M = 0.05
IWH_AFTER_ARRIVAL_S = 4.0  # an IWH run ends this long after the incident crest meets the wall
IWH_DEFINITION = (
    "IWH_max is the largest free-surface elevation above the still water level, over the "
    f"whole run, at a gauge placed {IWH_OFFSET_M:g} m seaward of the caisson's seaward face "
    "(the gauge named IWH that the study adds to the scenario), as the fluid model samples "
    "its free surface there (SGN: its surface interpolated between cell centres, which at "
    "the wall is the wall cell's; OpenFOAM: the water column at that x). A model that "
    "neglects overtopping (SGN: an infinitely high wall) can put it above the caisson crest."
)
SHAPES = ("cube", "accropod", "tetrapod")
COHESION = {"C = 0, sigma_t = 0": ("0.0", "0.0"), "C = 2 MPa, sigma_t = 0.7 MPa":
            ("2.0e6", "0.7e6")}
PAPER_COHESION = {"unit2": {"reduction_pct": 36.8, "max_with_m": 1.2, "max_without_m": 1.90,
                            "steady_with_s": 22.0},
                  "unit5": {"reduction_pct": 23.8, "steady_with_s": 22.0,
                            "steady_without_s": 24.0}}
TKE_THICKNESSES_M = (1.0, 2.0, 3.0)  # ours: the paper's Fig. 14 values are not in its text
TKE_TIME_S = 24.0
# Resolution: the fluid's own key when the checkout has one, else these cell sizes (m)
CELL_SIZE_M = {"coarse": {"sgn": 0.5, "analytic": 0.5, "openfoam": 1.0},
               "medium": {"sgn": 0.25, "analytic": 0.25, "openfoam": 0.5}}
# A shoreward unit "sees the wave" when its probes leave still water by more than this
# fraction of rho g H (the incident wave's hydrostatic pressure scale).
LOAD_FRACTION = 0.01


def eq28(s: np.ndarray, a1: float, a2: float, a3: float) -> np.ndarray:
    """Eq. 28: IWH_max = alpha_1 + alpha_2 exp(alpha_3 S)."""
    return a1 + a2 * np.exp(a3 * np.asarray(s, float))


def fit_eq28(s, iwh) -> dict[str, Any]:
    """Least-squares fit of Eq. 28 (scipy.optimize.curve_fit), started from the paper's
    coefficients; the fit's coefficients, residuals and RMS, or why it failed."""
    from scipy.optimize import curve_fit

    s = np.asarray(s, float)
    y = np.asarray(iwh, float)
    try:
        p, _cov = curve_fit(eq28, s, y, p0=PAPER_ALPHA, maxfev=20000)
    except (RuntimeError, ValueError) as exc:
        return {"ok": False, "error": str(exc)}
    r = eq28(s, *p) - y
    return {"ok": True, "alpha": [float(v) for v in p], "residual_m": r.tolist(),
            "rms_m": float(np.sqrt(np.mean(r**2)))}


def paper_check() -> dict[str, Any]:
    """Do the paper's alpha reproduce its own four points?"""
    pred = eq28(np.array(PAPER_SLOPES), *PAPER_ALPHA)
    err = pred - np.array(PAPER_IWH_M)
    return {"predicted_m": pred.tolist(), "error_m": err.tolist(),
            "error_pct": (100 * err / np.array(PAPER_IWH_M)).tolist(),
            "max_abs_error_m": float(np.abs(err).max()),
            "reproduces": bool(np.all(np.abs(err) <= 0.05 * np.array(PAPER_IWH_M)))}


@dataclass
class Section:
    title: str
    computed: bool
    text: str
    reason: str = ""  # why not computed
    figures: list[str] = field(default_factory=list)
    data: dict[str, Any] = field(default_factory=dict)


@dataclass
class Context:
    scenario: Path
    out: Path
    work: Path
    pool: Any
    extra: list[str]
    fluid: str
    progress: bool | None
    say: Callable[[str], None]
    rows: list[dict[str, Any]] = field(default_factory=list)  # every run the sections used

    def sweep(self, name: str, axes, extra: list[str] | None = None):
        """Every combination of `axes` as runs in work/name."""
        from orchestrator.studies.variants import expand

        return self.run(name, expand(axes, [*self.extra, *(extra or [])]))

    def cases(self, name: str, cases: list[dict[str, str]], extra: list[str] | None = None):
        """The given combinations only (keys that vary together), as runs in work/name."""
        from orchestrator.studies.variants import Variant

        return self.run(name, [Variant(i, dict(c), [*self.extra, *(extra or [])])
                               for i, c in enumerate(cases)])

    def run(self, name: str, variants):
        from orchestrator.studies.sweep import run_sweep

        res = run_sweep(self.scenario, variants, self.work / name, self.pool,
                        progress=self.progress, meta={"study": f"paper: {name}"})
        self.rows += [{**r, "sweep": name} for r in res.rows]
        return res


def resolution_overrides(scenario: Path, extra: list[str], fluid: str, resolution: str
                         ) -> list[str]:
    """The fluid model and resolution every run of the report gets (then `extra`)."""
    from services.fluid.models.validity import choose_model
    from services.scene.builder import load_scene
    from services.scene.settings_fluid import FluidSettings

    model_key = [f'fluid.model="{fluid}"']
    if fluid in ("analytic", "sgn"):
        # asked for by name: run it although it neglects the overtopping (its validity
        # envelope refuses the paper scene); the armour sections then say that no load
        # reached the shoreward units, from what the runs measured
        model_key.append("fluid.proceed_outside_validity=true")
    if "resolution" in FluidSettings.model_fields:
        return [*model_key, f'fluid.resolution="{resolution}"', *extra]
    scene = load_scene(scenario, [*model_key, *extra])
    model = choose_model(scene) if fluid == "auto" else fluid
    cell = f"fluid.cell_size_m={CELL_SIZE_M[resolution].get(model, 0.5)!r}"
    return [*model_key, cell, *extra]  # the user's own --set comes last and wins


def iwh_gauge_overrides(scenario: Path, extra: list[str]) -> list[str]:
    """Add the IWH gauge IWH_OFFSET_M seaward of the caisson's face to the scenario's
    gauges (kept in whichever form the scenario gives them)."""
    from services.scene.load import load_scenario

    sc = load_scenario(scenario, extra)
    if sc.caisson is None:
        raise ValueError("the IWH study needs a caisson")
    face = sc.caisson_x()
    g = sc.gauges
    names = [*g.names, IWH_GAUGE]
    if g.x_m is not None:
        key, xs = "gauges.x_m", [*g.x_m, face - IWH_OFFSET_M]
    else:
        h = sc.caisson.height_m
        key, xs = "gauges.x_over_caisson_height", [*(g.x_over_caisson_height or []),
                                                    (face - IWH_OFFSET_M) / h]
    return [f"gauges.names={json.dumps(names)}", f"{key}={json.dumps(xs)}"]


# ----------------------------------------------------------------------------- section 1
def iwh_from_run(mcap: Path) -> dict[str, Any]:
    """IWH_max (IWH_DEFINITION) and its time, from a run log."""
    from orchestrator.readback import read_run

    run = read_run(mcap)
    names = run.scene["gauges"]["names"]
    k = names.index(IWH_GAUGE)
    eta = run.eta[:, k]
    i = int(np.argmax(eta))
    return {"iwh_max_m": float(eta[i]), "time_s": float(run.t[i]),
            "model": run.scene.get("units", {}).get("fluid", {}).get("model", "")}


def iwh_duration(scenario: Path, extra: list[str]) -> float:
    """Simulated time an IWH run needs: until IWH_AFTER_ARRIVAL_S after the incident crest,
    at its celerity, reaches the caisson's face (never longer than the scenario's own run).
    IWH_max comes at the first impact, so the rest of a 30 s armour run is not needed."""
    from services.fluid.models.solitary import wave_of
    from services.scene.builder import load_scene

    scene = load_scene(scenario, extra)
    arrival = (scene.wall.x - scene.wave.crest_x) / wave_of(scene).c
    return min(scene.scenario.coupling.duration_s, round(arrival + IWH_AFTER_ARRIVAL_S, 1))


def section_iwh(ctx: Context, slopes=PAPER_SLOPES) -> Section:
    from orchestrator.studies.variants import Axis

    gauges = iwh_gauge_overrides(ctx.scenario, ctx.extra)
    duration = iwh_duration(ctx.scenario, ctx.extra)
    res = ctx.sweep("iwh", [Axis("mound.seaward_slope", tuple(repr(float(s)) for s in slopes))],
                    [*gauges, f"coupling.duration_s={duration!r}"])
    ours: list[dict[str, Any]] = []
    for row in res.rows:
        s = float(row["mound.seaward_slope"])
        if row["status"] != "completed":
            ours.append({"slope": s, "error": row["error"]})
            continue
        ours.append({"slope": s, **iwh_from_run(ctx.work / "iwh" / row["folder"] / "run.mcap")})
    check = paper_check()
    paper_fit = fit_eq28(PAPER_SLOPES, PAPER_IWH_M)
    good = [o for o in ours if "iwh_max_m" in o]
    our_fit = fit_eq28([o["slope"] for o in good], [o["iwh_max_m"] for o in good]) \
        if len(good) >= 4 else {"ok": False, "error": f"{len(good)} of {len(ours)} runs "
                                "completed; Eq. 28 has three coefficients"}
    models = sorted({o.get("model", "") for o in good} - {""})
    fig = "iwh_slope.png"
    _plot_iwh(ctx.out / fig, good, our_fit, paper_fit)
    late = [o for o in good if o["time_s"] > duration - 1.0]
    lines = [IWH_DEFINITION, "",
             f"Fluid model: {', '.join(models) or 'none completed'}. Each run ends at t = "
             f"{duration:g} s, {IWH_AFTER_ARRIVAL_S:g} s after the incident crest reaches the "
             "caisson's face" + (f"; in {len(late)} run(s) the maximum came in the last "
                                 "second, so it may lie later" if late else
                                 "; every maximum came more than 1 s before the end") + ".", "",
             "| slope 1:S | paper IWH_max (m) | ours (m) | ours - paper (m) | time of ours (s) |",
             "|---|---|---|---|---|"]
    for o in ours:
        p = PAPER_IWH_M[PAPER_SLOPES.index(o["slope"])] if o["slope"] in PAPER_SLOPES else None
        if "iwh_max_m" not in o:
            lines.append(f"| 1:{o['slope']:g} | {p if p is not None else '-'} | run failed: "
                         f"{o['error']} | | |")
            continue
        d = "" if p is None else f"{o['iwh_max_m'] - p:+.2f}"
        lines.append(f"| 1:{o['slope']:g} | {p if p is not None else '-'} | "
                     f"{o['iwh_max_m']:.2f} | {d} | {o['time_s']:.2f} |")
    lines += ["", "**Eq. 28, IWH_max = alpha_1 + alpha_2 exp(alpha_3 S)**", "",
              "| | alpha_1 | alpha_2 | alpha_3 | RMS misfit (m) |", "|---|---|---|---|---|",
              f"| paper's coefficients on the paper's points | {PAPER_ALPHA[0]} | "
              f"{PAPER_ALPHA[1]} | {PAPER_ALPHA[2]} | "
              f"{math.sqrt(np.mean(np.square(check['error_m']))):.2f} |"]
    for label, fit in (("our fit of the paper's points", paper_fit),
                       ("our fit of our points", our_fit)):
        if fit["ok"]:
            a = fit["alpha"]
            lines.append(f"| {label} | {a[0]:.3g} | {a[1]:.3g} | {a[2]:.3g} | "
                         f"{fit['rms_m']:.3f} |")
        else:
            lines.append(f"| {label} | fit failed: {fit['error']} | | | |")
    if our_fit["ok"] and abs(our_fit["alpha"][2]) < 0.02:
        _a1, a2, a3 = our_fit["alpha"]
        lines += ["", f"Our points carry no exponential trend: the fit's alpha_3 = {a3:.3g} "
                  "makes Eq. 28 a straight line in disguise (slope alpha_2 alpha_3 = "
                  f"{a2 * a3:.3g} m per unit of S, with alpha_1 and alpha_2 cancelling)."]
    pred = ", ".join(f"{v:.2f}" for v in check["predicted_m"])
    errs = ", ".join(f"{v:+.0f}%" for v in check["error_pct"])
    verdict = "reproduce" if check["reproduces"] else "do not reproduce"
    lines += ["", f"The paper's coefficients {verdict} its own four points: for S = 1..4 they "
              f"give {pred} m against 1.86, 3.71, 5.57, 9.28 m ({errs}; largest error "
              f"{check['max_abs_error_m']:.2f} m). (Within 5% of each point counts as "
              "reproducing.)", "", f"![IWH_max against the seaward slope]({fig})"]
    if good:
        diffs = [o["iwh_max_m"] - PAPER_IWH_M[PAPER_SLOPES.index(o["slope"])]
                 for o in good if o["slope"] in PAPER_SLOPES]
        trend = np.sign(np.diff([o["iwh_max_m"] for o in good]))
        how = ("grows" if np.all(trend > 0) else "falls" if np.all(trend < 0)
               else "is not monotonic")
        crest = _freeboard(ctx)
        above = [o for o in good if crest is not None and o["iwh_max_m"] > crest]
        reduced = [m for m in models if m != "openfoam"]
        if above and reduced:
            lines += ["", f"In {len(above)} of {len(good)} runs IWH_max is above the caisson "
                      f"crest ({crest:.2f} m above still water): that water would overtop, "
                      f"which {', '.join(reduced)} does not represent."]
        elif above:
            lines += ["", f"In {len(above)} of {len(good)} runs IWH_max is above the caisson "
                      f"crest ({crest:.2f} m above still water): the water column at the gauge "
                      "includes the run-up jet along the wall, which overtops the caisson."]
        vals = [o["iwh_max_m"] for o in good]
        mound = _mound_note(ctx)
        lines += ["", f"Ours differs from the paper's points by {min(diffs):+.2f} to "
                  f"{max(diffs):+.2f} m; ours {how} with S (the paper's grows) and spans "
                  f"{min(vals):.2f}..{max(vals):.2f} m over S = "
                  f"{min(o['slope'] for o in good):g}..{max(o['slope'] for o in good):g}"
                  f"{mound}. Why they may differ: the paper does not give its "
                  "mound height, berm widths or where it reads IWH_max; our scene states "
                  "its own (scenarios/paper-caisson.toml), and the model here is "
                  f"{', '.join(models)}" + (" (interFoam VOF with the scenario's porous law and "
                                            "turbulence setting)" if "openfoam" in models
                                            else "") + ", not the paper's VARANS with "
                  "k-epsilon."]
    return Section("IWH_max against the seaward slope (Fig. 12-13, Eq. 28)", bool(good),
                   "\n".join(lines), "" if good else "no run completed",
                   [fig], {"ours": ours, "paper_check": check, "paper_fit": paper_fit,
                           "our_fit": our_fit, "definition": IWH_DEFINITION})


def _freeboard(ctx: Context) -> float | None:
    """Caisson crest above the still water level, m."""
    from services.scene.builder import load_scene

    scene = load_scene(ctx.scenario, ctx.extra)
    return None if scene.wall is None else scene.wall.y_top - scene.water.still_level


def _mound_note(ctx: Context) -> str:
    """How much of the water column the seaward slope shapes, in our scene."""
    from services.scene.load import load_scenario

    sc = load_scenario(ctx.scenario, ctx.extra)
    if sc.mound is None:
        return ""
    return (f" (in our scene the slope is that of a {sc.mound.height_m:g} m mound in "
            f"{sc.wave.depth_m:g} m of water: it shapes only the lowest "
            f"{100 * sc.mound.height_m / sc.wave.depth_m:.0f}% of the column the wave "
            "travels in)")


def _plot_iwh(path: Path, good, our_fit, paper_fit) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    s = np.linspace(1.0, 4.0, 61)
    fig, ax = plt.subplots(figsize=(5.5, 4))
    ax.plot(PAPER_SLOPES, PAPER_IWH_M, "ks", label="paper, Fig. 12")
    ax.plot(s, eq28(s, *PAPER_ALPHA), "k--", lw=1, label="paper's Eq. 28 coefficients")
    if paper_fit["ok"]:
        ax.plot(s, eq28(s, *paper_fit["alpha"]), "k:", lw=1, label="our fit of the paper's points")
    if good:
        ax.plot([o["slope"] for o in good], [o["iwh_max_m"] for o in good], "o",
                color="#c0392b", label="ours")
        if our_fit["ok"]:
            ax.plot(s, eq28(s, *our_fit["alpha"]), "-", color="#c0392b", lw=1,
                    label="our fit of ours")
    ax.set_xlabel("seaward slope S (1:S)")
    ax.set_ylabel("IWH_max (m)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


# ----------------------------------------------------------------------------- armour load
def armour_load(mcap: Path) -> dict[str, Any]:
    """How far the pressure on the shoreward armour units' probes left still water over the
    run, against rho g H: the measured precondition of the armour sections."""
    import tomllib

    from orchestrator.readback import read_run

    run = read_run(mcap)
    sc = run.scene
    arm = [i for i, b in enumerate(sc["blocks"]) if b["kind"] == "armour"]
    blk = np.asarray(sc["probes"]["block"], int)
    on = np.isin(blk, arm)
    pts = np.asarray(sc["probes"]["points"], float).reshape(-1, 2)
    water = tomllib.loads(sc["scenario_toml"]).get("water", {})
    wave = tomllib.loads(sc["scenario_toml"]).get("wave", {})
    rho_g = water.get("density_kg_m3", 1025.0) * water.get("gravity_m_s2", 9.81)
    still = rho_g * np.clip(float(sc["still_level"]) - pts[on, 1], 0.0, None)
    dev = float(np.abs(run.pressure[:, on] - still[None, :]).max()) \
        if on.any() and run.n_windows else 0.0
    scale = rho_g * float(wave.get("height_m", 1.0))
    return {"max_deviation_Pa": dev, "scale_Pa": scale, "loaded": dev > LOAD_FRACTION * scale,
            "model": sc.get("units", {}).get("fluid", {}).get("model", "")}


def _not_loaded_reason(loads: list[dict[str, Any]]) -> str:
    models = sorted({ld["model"] for ld in loads} - {""}) or ["the fluid model"]
    worst = max(ld["max_deviation_Pa"] for ld in loads)
    return (f"no wave load reached the shoreward armour units: in every run their probes "
            f"stayed within {worst:.3g} Pa of still water (below {LOAD_FRACTION:.0%} of "
            f"rho g H = {loads[0]['scale_Pa'] / 1e3:.1f} kPa). The {', '.join(models)} model "
            "puts no overtopping water on the shoreward side, which is what moves these units "
            "in the paper; this section is computed once a fluid model that carries the "
            "overtopping over the crest is used (the OpenFOAM model with the whole flume).")


# ----------------------------------------------------------------------------- section 2
def section_sd(ctx: Context) -> Section:
    from orchestrator.studies.variants import Axis

    res = ctx.sweep("armour-shape", [Axis("armour.shape", tuple(f'"{s}"' for s in SHAPES))])
    title = "Armour shape: SD of Eq. 29 (Fig. 16-17)"
    failed = [r for r in res.rows if r["status"] != "completed"]
    if failed:
        why = "; ".join(f"{r['armour.shape']}: {r['error']}" for r in failed)
        return Section(title, False, "", f"runs failed: {why}")
    runs = {r["armour.shape"]: ctx.work / "armour-shape" / r["folder"] for r in res.rows}
    loads = [armour_load(f / "run.mcap") for f in runs.values()]
    if not all(ld["loaded"] for ld in loads):
        return Section(title, False, "", _not_loaded_reason(loads), data={"loads": loads})
    summ = {s: json.loads((f / "summary.json").read_text()) for s, f in runs.items()}
    lines = ["Final displacement and rotation of each shoreward unit, and the SD of Eq. 29 "
             "over the six (N = 6), from each run's summary.", "",
             "| shape | unit | dx (m) | dy (m) | rotation (deg) |", "|---|---|---|---|---|"]
    for s in SHAPES:
        for u in summ[s].get("armour", []):
            lines.append(f"| {s} | {u['name']} | {u['dx_m']:.3f} | {u['dy_m']:.3f} | "
                         f"{u['rotation_deg']:.2f} |")
    sd = {s: summ[s]["armour_sd_eq29"] for s in SHAPES}
    lines += ["", "| shape | SD dx (m) | SD dy (m) | SD rotation (deg) |", "|---|---|---|---|"]
    lines += [f"| {s} | {sd[s]['dx_m']:.3f} | {sd[s]['dy_m']:.3f} | {sd[s]['rotation_deg']:.2f} |"
              for s in SHAPES]
    disp = {s: math.hypot(sd[s]["dx_m"], sd[s]["dy_m"]) for s in SHAPES}
    order_disp = disp["cube"] > disp["accropod"] > disp["tetrapod"]
    rot_top = max(SHAPES, key=lambda s: sd[s]["rotation_deg"])
    lines += ["", f"Paper: SD_cube > SD_accropod > SD_tetrapod for displacement — ours "
              f"{'agrees' if order_disp else 'does not agree'} (displacement SD, "
              f"sqrt(SD_dx^2 + SD_dy^2): " + ", ".join(f"{s} {disp[s]:.3f} m" for s in SHAPES)
              + f"). Paper: accropod highest for rotation — ours: {rot_top} highest."]
    costs = {s: run_cost(f, summ[s]) for s, f in runs.items()}
    lines += ["", "| shape | caisson final dx (m) | caisson max sliding (m) | fluid cells | "
              "wall (s) | wall per simulated s |", "|---|---|---|---|---|---|"]
    for s in SHAPES:
        c, k = summ[s].get("caisson") or {}, costs[s]
        lines.append(f"| {s} | {c.get('final_dx_m', float('nan')):.4f} | "
                     f"{c.get('max_sliding_m', float('nan')):.4f} | {k['cells'] or '-'} | "
                     f"{k['wall_s']:.0f} | {k['wall_per_simulated_s']:.1f} |")
    res_slope = slope_resistance(ctx)
    if res_slope:
        lines += ["", "Why the order can differ from the paper's: in 2D a unit is a section, "
                  "so its weight per metre is its section's area (the interlocking of 3D "
                  "tetrapods and accropods is not there). Resistance of one unit on the "
                  "shoreward slope to sliding down it, mu W' cos(theta) - W' sin(theta), "
                  "W' = submerged weight per metre:", "",
                  "| shape | section area (m2) | W' (kN/m) | resistance on the slope (kN/m) |",
                  "|---|---|---|---|"]
        lines += [f"| {s} | {r['area_m2']:.2f} | {r['submerged_weight_kN']:.1f} | "
                  f"{r['slope_resistance_kN']:.2f} |" for s, r in res_slope.items()]
    fig = "armour_sd.png"
    _plot_sd(ctx.out / fig, sd)
    lines += ["", f"![SD of Eq. 29]({fig})"]
    return Section(title, True, "\n".join(lines), figures=[fig],
                   data={"sd": sd, "loads": loads, "costs": costs,
                         "caisson": {s: summ[s].get("caisson") for s in SHAPES},
                         "slope_resistance": res_slope})


def run_cost(folder: Path, summary: dict[str, Any]) -> dict[str, Any]:
    """Fluid cells (the OpenFOAM case's, when there is one), wall time and wall time per
    simulated second of a run."""
    meta = folder / "openfoam-case" / "cosim-case.json"
    cells = json.loads(meta.read_text()).get("cells") if meta.is_file() else None
    wall, sim = float(summary.get("wall_s", 0.0)), float(summary.get("simulated_s", 0.0))
    return {"cells": cells, "wall_s": wall,
            "wall_per_simulated_s": wall / sim if sim > 0 else float("nan")}


def slope_resistance(ctx: Context) -> dict[str, dict[str, float]]:
    """Per shape: section area, submerged weight per metre and the resistance of one unit
    on the shoreward slope to sliding down it (Coulomb friction, the scene's mu)."""
    from services.scene.geometry import signed_area
    from services.scene.load import load_scenario
    from services.scene.shapes import unit_section

    base = load_scenario(ctx.scenario, ctx.extra)
    if base.mound is None or base.armour is None:
        return {}
    theta = math.atan(1.0 / base.mound.shoreward_slope)
    mu = base.contact.friction_coefficient
    rho_w, g = base.water.density_kg_m3, base.water.gravity_m_s2
    rho_c = base.materials[base.armour.material].density_kg_m3
    out = {}
    for shape in SHAPES:
        area = abs(signed_area(unit_section(shape, base.armour.size_m)))
        w_sub = (rho_c - rho_w) * g * area
        out[shape] = {"area_m2": area, "submerged_weight_kN": w_sub / 1e3,
                      "slope_resistance_kN": w_sub * (mu * math.cos(theta)
                                                      - math.sin(theta)) / 1e3}
    return out


def _plot_sd(path: Path, sd: dict[str, dict[str, float]]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(9, 3))
    for ax, (k, lab) in zip(axes, (("dx_m", "SD dx (m)"), ("dy_m", "SD dy (m)"),
                                   ("rotation_deg", "SD rotation (deg)")), strict=True):
        ax.bar(SHAPES, [sd[s][k] for s in SHAPES], color=["#7f8c8d", "#e67e22", "#2980b9"])
        ax.set_title(lab)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# ----------------------------------------------------------------------------- section 3
def unit_history(mcap: Path, names=("unit2", "unit5")) -> dict[str, Any]:
    """Displacement magnitude |(dx, dy)| of the named units over time."""
    from orchestrator.readback import read_run

    run = read_run(mcap)
    idx = {b["name"]: i for i, b in enumerate(run.scene["blocks"])}
    return {"t": run.t.tolist(),
            **{n: np.hypot(run.pose[:, idx[n], 0], run.pose[:, idx[n], 1]).tolist()
               for n in names if n in idx}}


def steady_time(t, d, tol_m: float = 0.01) -> float | None:
    """First time after which the displacement stays within tol_m of its final value."""
    d = np.asarray(d)
    off = np.abs(d - d[-1]) > tol_m
    if not off.any():
        return float(t[0])
    k = int(np.flatnonzero(off)[-1]) + 1
    return float(t[k]) if k < len(t) else None


COHESION_SHAPES = ("cube", "tetrapod")  # the paper's cubes, and the shape ours moves most


def _cohesion_runs(ctx: Context, shape: str):
    """The two cohesion cases for one armour shape: (label -> run folder) or an error."""
    name = "cohesion" if shape == "cube" else f"cohesion-{shape}"
    res = ctx.cases(name, [{"contact.cohesion_Pa": c, "contact.tensile_strength_Pa": t}
                           for c, t in COHESION.values()], [f'armour.shape="{shape}"'])
    rows = list(zip(COHESION, res.rows, strict=True))
    failed = [(lab, r) for lab, r in rows if r["status"] != "completed"]
    if failed:
        return None, "runs failed: " + "; ".join(f"{lab}: {r['error']}" for lab, r in failed)
    return {lab: ctx.work / name / r["folder"] for lab, r in rows}, ""


def section_cohesion(ctx: Context) -> Section:
    from services.scene.load import load_scenario

    title = "Cohesion: C = 0 against C = 2 MPa, sigma_t = 0.7 MPa (Fig. 18-19)"
    cases = list(COHESION)
    substitution = ("The paper's zero-cohesion case keeps sigma_t = 0.7 MPa, which violates its "
                    "own condition sigma_t <= C cot(phi) (with C = 0 the cap is 0), and the "
                    "scenario schema refuses it; we ran C = 0 with sigma_t = 0 instead. The "
                    "paper's study is on cubes; we also run the shape whose units the "
                    "overtopping moves most in our scene (tetrapods, see the SD section).")
    lines = [substitution, "", "| shape | unit | quantity | paper | ours |",
             "|---|---|---|---|---|"]
    data: dict[str, Any] = {}
    hists: dict[str, dict] = {}
    notes: list[str] = []
    for shape in COHESION_SHAPES:
        folders, why = _cohesion_runs(ctx, shape)
        if folders is None:
            return Section(title, False, substitution, f"{shape}: {why}")
        loads = [armour_load(f / "run.mcap") for f in folders.values()]
        if not all(ld["loaded"] for ld in loads):
            return Section(title, False, substitution, _not_loaded_reason(loads),
                           data={"loads": loads})
        names = [f"unit{k}" for k in range(1, 7)]
        hist = {lab: unit_history(f / "run.mcap", names) for lab, f in folders.items()}
        a, b = (hist[lab] for lab in cases)
        if all(np.allclose(a[n], b[n], atol=1e-9) for n in names if n in a):
            return Section(title, False, substitution,
                           f"cohesion changed nothing ({shape}): every unit follows the same "
                           "path to 1e-9 m with and without it, so no joint between the units "
                           "was bonded", data={"loads": loads})
        moved = max((n for n in names if n in a), key=lambda n: max(a[n]))
        show = [n for n in ("unit2", "unit5") if n in a] + ([moved] if moved not in
                                                              ("unit2", "unit5") else [])
        data[shape] = {"loads": loads}
        bonded = json.loads((folders[cases[1]] / "summary.json").read_text()).get("bonds") or {}
        if bonded:
            data[shape]["bonds"] = {k: bonded.get(k) for k in ("bonds", "intact")} | {
                "failed": len(bonded.get("failed") or []),
                "joints": len(bonded.get("joints") or [])}
            made = data[shape]["bonds"]
            notes.append(f"{shape}: {made['bonds']} bonds on {made['joints']} joints, "
                         f"{made['failed']} failed during the run")
        for n in show:
            m0, m1 = max(a[n]), max(b[n])
            red = 100 * (1 - m1 / m0) if m0 > 0 else float("nan")
            s0, s1 = steady_time(a["t"], a[n]), steady_time(b["t"], b[n])
            pc = PAPER_COHESION.get(n, {}) if shape == "cube" else {}
            ref = f"{pc['reduction_pct']}%" if "reduction_pct" in pc else "-"
            lines += [f"| {shape} | {n} | displacement reduction with cohesion | {ref} | "
                      f"{red:.1f}% |",
                      f"| {shape} | {n} | largest displacement without / with (m) | "
                      f"{pc.get('max_without_m', '-')} / {pc.get('max_with_m', '-')} | "
                      f"{m0:.3f} / {m1:.3f} |",
                      f"| {shape} | {n} | steady from, without / with (s) | "
                      f"{pc.get('steady_without_s', '-')} / {pc.get('steady_with_s', '-')} | "
                      f"{s0 if s0 is None else f'{s0:.1f}'} / "
                      f"{s1 if s1 is None else f'{s1:.1f}'} |"]
            data[shape][n] = {"max_without_m": m0, "max_with_m": m1, "reduction_pct": red,
                              "steady_without_s": s0, "steady_with_s": s1}
        hists[shape] = {lab: {k: h[k] for k in ("t", *show)} for lab, h in hist.items()}
    fig = "cohesion_units.png"
    _plot_cohesion(ctx.out / fig, hists)
    layout = load_scenario(ctx.scenario, ctx.extra).armour
    order = {"slope": "one layer from the caisson's rear face along the ground, unit 1 "
             "against the wall", "pyramid": "3-2-1 rows from the caisson's rear face",
             "row": "one row from the caisson's rear face"}.get(layout.layout, layout.layout)
    if layout.positions_m is not None:
        order = "in the order of armour.positions_m"
    if notes:
        lines += ["", "Bonds with C = 2 MPa, sigma_t = 0.7 MPa: " + "; ".join(notes) + ". "
                  "A bond holds while its joint's tension stays under sigma_t L and its "
                  "shear under C L + sigma_n L tan(phi) (L the bond length); a bond that "
                  "never fails leaves the bonded units only the elastic give of their contact "
                  "springs, so the reduction with cohesion is then close to 100%. The paper's "
                  "unit 2 still moved 1.2 m with cohesion, so its bonds (or its cohesion "
                  "model, which it does not state) must have let go."]
    lines += ["", "Steady from: the first time after which the displacement stays within "
              "1 cm of its final value.", "",
              f"Units are numbered as the scene builds them ({order}); the paper's "
              "Fig. 16 numbering is assumed to be the same.", "",
              f"![units with and without cohesion]({fig})"]
    return Section(title, True, "\n".join(lines), figures=[fig], data=data)


def _plot_cohesion(path: Path, hists: dict[str, dict[str, dict]]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(hists), figsize=(5.5 * len(hists), 3.5), squeeze=False)
    colours = ("#c0392b", "#2980b9", "#27ae60")
    for ax, (shape, hist) in zip(axes[0], hists.items(), strict=True):
        for (lab, h), ls in zip(hist.items(), ("-", "--"), strict=False):
            units = [k for k in h if k != "t"]
            for n, c in zip(units, colours, strict=False):
                ax.plot(h["t"], h[n], ls, color=c, label=f"{n}, {lab}")
        ax.set_title(shape, fontsize=9)
        ax.set_xlabel("t (s)")
        ax.set_ylabel("displacement (m)")
        ax.legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# ----------------------------------------------------------------------------- section 4
def read_tke(case: Path, time_s: float) -> dict[str, np.ndarray]:
    """Cell centres (C) and TKE (k) of an OpenFOAM case at scenario time `time_s` (foamlib).
    OpenFOAM's t = 0 is scenario time t_offset_s of the case's cosim-case.json (run.py), so
    the time folder read is time_s - t_offset_s (the nearest, within 0.5 s). The centres
    come from `postProcess -func writeCellCentres`, run here when C is missing."""
    from foamlib import FoamCase

    meta = Path(case) / "cosim-case.json"
    offset = json.loads(meta.read_text())["t_offset_s"] if meta.exists() else 0.0
    fc = FoamCase(case)
    tau = time_s - offset
    tdir = min((t for t in fc if "k" in t), key=lambda t: abs(t.time - tau), default=None)
    if tdir is None or abs(tdir.time - tau) > 0.5:
        raise FileNotFoundError(f"{case}: no k field near scenario time {time_s:g} s "
                                f"(OpenFOAM time {tau:g} s)")
    if "C" not in tdir:
        from services.fluid.models.openfoam.environment import run_tool

        run_tool(["postProcess", "-func", "writeCellCentres", "-time", tdir.name], case,
                 "writeCellCentres")
    k = np.asarray(tdir["k"].internal_field, float)
    c = np.asarray(tdir["C"].internal_field, float).reshape(-1, 3)
    return {"x": c[:, 0], "y": c[:, 1], "k": np.broadcast_to(k, c[:, 0].shape).copy(),
            "time_s": np.array(tdir.time + offset)}


def tke_stats(f: dict[str, np.ndarray], box: tuple[float, float, float, float]) -> dict:
    x0, x1, y0, y1 = box
    m = (f["x"] >= x0) & (f["x"] <= x1) & (f["y"] >= y0) & (f["y"] <= y1)
    k = f["k"][m]
    return {"mean_m2_s2": float(k.mean()) if k.size else 0.0,
            "max_m2_s2": float(k.max()) if k.size else 0.0, "cells": int(k.size)}


def plot_tke(path: Path, fields: dict[str, dict[str, np.ndarray]],
             box: tuple[float, float, float, float],
             solids: list[np.ndarray] | None = None) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(fields), 1, figsize=(8, 2.6 * len(fields)), squeeze=False)
    vmax = max(float(f["k"].max()) for f in fields.values()) or 1.0
    for ax, (lab, f) in zip(axes[:, 0], fields.items(), strict=True):
        tc = ax.tricontourf(f["x"], f["y"], f["k"], levels=20, vmin=0, vmax=vmax,
                            cmap="inferno")
        ax.set_xlim(box[0], box[1])
        ax.set_ylim(box[2], box[3])
        for v in solids or []:
            ax.fill(v[:, 0], v[:, 1], color="0.6", lw=0.3, ec="0.3", zorder=3)
        ax.set_title(f"TKE k, {lab}", fontsize=9)
        ax.set_aspect("equal")
        fig.colorbar(tc, ax=ax, label="k (m2/s2)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def turbulence_choice(annotation) -> str | None:
    """The RAS model to ask fluid.turbulence for: k-epsilon as the paper (Eq. 2) when offered,
    else k-omega SST, else the first value that is not laminar."""
    import typing

    def flat(a) -> list:
        return [x for arg in typing.get_args(a)
                for x in ([arg] if isinstance(arg, str) else flat(arg))]

    values = flat(annotation)
    ras = [v for v in values if v.lower() not in ("laminar", "none", "off", "")]
    for want in ("epsilon", "omega"):
        for v in ras:
            if want in v.lower():
                return v
    return ras[0] if ras else None


def section_tke(ctx: Context) -> Section:
    from orchestrator.studies.variants import Axis
    from services.fluid.models.validity import choose_model
    from services.scene.builder import load_scene
    from services.scene.settings_fluid import FluidSettings

    title = "TKE around the structure for three porous-layer thicknesses at t = 24 s (Fig. 14)"
    if "turbulence" not in FluidSettings.model_fields:
        return Section(title, False, "", "this checkout's fluid models have no turbulence "
                       "model (no fluid.turbulence key; the OpenFOAM case runs laminar), so no "
                       "TKE field exists to plot")
    scene = load_scene(ctx.scenario, ctx.extra)
    model = choose_model(scene) if ctx.fluid == "auto" else ctx.fluid
    if model != "openfoam":
        return Section(title, False, "", f"the fluid model used ({model}) resolves no "
                       "turbulence: TKE needs the OpenFOAM model (--fluid openfoam)")
    if scene.scenario.coupling.duration_s < TKE_TIME_S:
        return Section(title, False, "", f"the runs end at {scene.scenario.coupling.duration_s:g}"
                       f" s, before t = {TKE_TIME_S:g} s")
    model_name = turbulence_choice(FluidSettings.model_fields["turbulence"].annotation)
    if model_name is None:
        return Section(title, False, "", "fluid.turbulence offers no RAS model to choose")
    res = ctx.sweep("tke", [Axis("porous_layer.thickness_m",
                                 tuple(repr(t) for t in TKE_THICKNESSES_M))],
                    [f"fluid.turbulence={json.dumps(model_name)}", 'fluid.model="openfoam"',
                     f"fluid.write_times_s=[{TKE_TIME_S!r}]"])
    failed = [r for r in res.rows if r["status"] != "completed"]
    if failed:
        return Section(title, False, "", "runs failed: " + "; ".join(r["error"] for r in failed))
    wall = scene.wall
    box = (wall.x - 30.0, wall.x + wall.width + 20.0, 0.0, wall.y_top + 6.0)
    parts = {"whole": box, "seaward": (box[0], wall.x, box[2], box[3]),
             "shoreward": (wall.x + wall.width, box[1], box[2], box[3])}
    fields, stats = {}, {}
    for r in res.rows:
        lab = f"porous layer {r['porous_layer.thickness_m']:g} m"
        case = ctx.work / "tke" / r["folder"] / "openfoam-case"
        fields[lab] = read_tke(case, TKE_TIME_S)
        stats[lab] = {part: tke_stats(fields[lab], b) for part, b in parts.items()}
    fig = "tke.png"
    solids = [b.vertices for b in scene.blocks if b.kind in ("caisson", "mound", "armour")]
    plot_tke(ctx.out / fig, fields, box, solids)
    lines = ["Thicknesses are ours (1, 2, 3 m): the paper's Fig. 14 values are not in its "
             f"text. Turbulence model: {model_name} (the paper's is k-epsilon). Means are "
             "over the cells in each box (not weighted by cell size); seaward: "
             f"x = {box[0]:.0f}..{wall.x:.0f} m, in front of the caisson over the porous "
             f"layer; shoreward: x = {wall.x + wall.width:.0f}..{box[1]:.0f} m, where the "
             "overtopping water plunges.", "",
             "| porous layer | mean k, whole (m2/s2) | max k, whole | mean k, seaward | "
             "max k, seaward | mean k, shoreward | max k, shoreward |",
             "|---|---|---|---|---|---|---|"]
    lines += [f"| {lab} | " + " | ".join(f"{s[p]['mean_m2_s2']:.3g} | {s[p]['max_m2_s2']:.3g}"
                                         for p in parts) + " |" for lab, s in stats.items()]

    def trend(part: str, what: str) -> str:
        v = [stats[lab][part][what] for lab in fields]
        if all(b < a for a, b in itertools.pairwise(v)):
            return "falls"
        return "grows" if all(b > a for a, b in itertools.pairwise(v)) else "is not monotonic"

    told = "; ".join(f"{what.split('_')[0]} k {part}: {trend(part, what)}"
                     for part in parts for what in ("mean_m2_s2", "max_m2_s2"))
    agrees = trend("whole", "mean_m2_s2") == "falls"
    lines += ["", f"Paper: the thicker the layer, the lower the TKE intensity. Ours, as the "
              f"layer thickens: {told}. On the paper's measure as we read it (mean k over the "
              f"whole box) ours {'agrees' if agrees else 'does not agree'}.", "",
              f"![TKE]({fig})"]
    return Section(title, True, "\n".join(lines), figures=[fig], data={"stats": stats})


# ----------------------------------------------------------------------------- the report
SECTIONS = {"iwh": section_iwh, "sd": section_sd, "cohesion": section_cohesion,
            "tke": section_tke}


def make_report(scenario: str | Path, out: str | Path, work: str | Path, pool,
                resolution: str = "coarse", fluid: str = "auto", extra: list[str] | None = None,
                progress: bool | None = None, command: str = "",
                sections: tuple[str, ...] = tuple(SECTIONS),
                say: Callable[[str], None] = print) -> Path:
    """Run the sections' sweeps and write out/report.md (+ PNGs, report.json)."""
    t0 = time.perf_counter()
    out, work, scenario = Path(out), Path(work), Path(scenario)
    out.mkdir(parents=True, exist_ok=True)
    over = resolution_overrides(scenario, list(extra or []), fluid, resolution)
    ctx = Context(scenario, out, work, pool, over, fluid, progress, say)
    done: list[Section] = []
    for name in sections:
        say(f"paper study: {name}")
        try:
            done.append(SECTIONS[name](ctx))
        except Exception as exc:  # a section that crashed is reported, the others still run
            done.append(Section(name, False, "", f"the section's code failed: "
                                f"{type(exc).__name__}: {exc}"))
    wall = time.perf_counter() - t0
    lines = ["# The paper's section 4, reproduced", "",
             f"Made by `{command or 'cosim study paper'}` in {wall:.0f} s wall "
             f"({pool.label}); resolution {resolution}, fluid model `{fluid}`; base scenario "
             f"`{scenario}`" + (f" with {', '.join(extra or [])}" if extra else "") + ".", ""]
    if ctx.rows:
        import os
        from collections import Counter

        from orchestrator.studies.sweep import cost

        c = cost(ctx.rows)
        codes = Counter(r.get("code") or "unknown" for r in ctx.rows)
        cores = Counter(int(r.get("cores") or 1) for r in ctx.rows)
        on = ", ".join(f"{n} on {k} core{'s' if k > 1 else ''} each" if len(cores) > 1
                       else f"each on {k} core{'s' if k > 1 else ''}"
                       for k, n in sorted(cores.items()))
        lines += [f"The runs behind it: {c['runs']} ({c['reused']} reused from an earlier "
                  f"invocation), {c['runs_wall_s']:.0f} s of wall time summed over them, "
                  f"{on}; the code each run started with: "
                  + ", ".join(f"{k} ({n} run{'s' if n > 1 else ''})"
                              for k, n in sorted(codes.items()))
                  + f" ('+': uncommitted changes). Load average {os.getloadavg()[0]:.1f} "
                  "when written.", ""]
    skipped = [n for n in SECTIONS if n not in sections]
    if skipped:
        lines += [f"Not requested in this invocation (`--only`): {', '.join(skipped)}.", ""]
    missing = [s for s in done if not s.computed]
    if missing:
        lines += ["**Not computed yet:**", ""]
        lines += [f"- {s.title}: {s.reason}" for s in missing]
        lines.append("")
    for s in done:
        lines += [f"## {s.title}", ""]
        if s.text:
            lines += [s.text, ""]
        if not s.computed:
            lines += [f"*Not computed:* {s.reason}", ""]
    report = out / "report.md"
    report.write_text("\n".join(lines), encoding="utf-8")

    def plain(v: Any) -> Any:
        if isinstance(v, float) and not math.isfinite(v):
            return None
        if isinstance(v, dict):
            return {k: plain(x) for k, x in v.items()}
        if isinstance(v, list | tuple):
            return [plain(x) for x in v]
        return v

    (out / "report.json").write_text(json.dumps(plain({
        "command": command, "wall_s": wall, "resolution": resolution, "fluid": fluid,
        "runs": [{k: r.get(k) for k in ("sweep", "folder", "status", "reused",
                                        "wall_s_variant", "code")} for r in ctx.rows],
        "sections": [{"title": s.title, "computed": s.computed, "reason": s.reason,
                      "figures": s.figures, "data": s.data} for s in done]}), indent=1) + "\n",
        encoding="utf-8")
    return report
