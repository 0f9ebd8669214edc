"""Study (a): where the DDA fails, as a map over time step x contact penalty, on the paper scene
in still water and under a recorded wave load (the pressure stream of an SGN run replayed).

Each point is one run of the DDA unit through the normal runner (own folder, run.mcap,
scenario.toml, summary.json), with a monitor that reads, at every coupling window end, what
the run itself measures:
- penetration: the largest overlap of a closed contact, N / P from the contact state
  (normal force over the penalty spring; Eq. 21), over the size of the smaller block of the
  pair (the block's larger bounding-box side);
- energy: kinetic 1/2 m |v|^2 + 1/2 I w^2 (block velocities of the DDA state), gravity
  potential m g dy and the penalty springs' N^2 / 2P + S^2 / 2P_s, against the work of the
  fluid pressure (the probes' resultant force and moment on each block times its pose
  change over the window); a scheme that conserves or dissipates keeps the residual
  E(t) - E(0) - W(t) <= 0;
- the solver's own reports: sub-steps accepted with an open-close iteration that had not
  settled (stats "nonconverged"), step cuts, and a step that failed at the smallest step.

Classes, the first that applies (THRESHOLDS, stated in every map's JSON):
- "failed": the run stopped (a step could not be made acceptable above dda.min_time_step_s);
- "open-close not converging": more than 1% of the sub-steps were accepted unsettled;
- "interpenetrating": penetration above 1e-3 of the unit size at some window end;
- "energy growing": the energy residual exceeds 5% of the largest energy any term reached
  and 1e-6 of the blocks' weight times their size (a floor for runs where nothing moves);
- "stable" otherwise.
A point whose scenario is refused (or whose task crashed) is "not run", with its error.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from orchestrator.studies.sweep import Spec
from services.protocol.unit import ETA, POSE, PRESSURE, VELOCITY, Port, Ports
from services.scene.model import Scene

THRESHOLDS = {
    "penetration_over_size": 1e-3,
    "nonconverged_fraction": 0.01,
    "energy_residual_over_scale": 0.05,
    "energy_floor_weight_size": 1e-6,
}
CLASSES = ("stable", "interpenetrating", "energy growing", "open-close not converging",
           "failed")
NOT_RUN = "not run"  # the point's scenario was refused or its task crashed (error kept)
TASK = "orchestrator.studies.stability_dda:stability_point"


# ----------------------------------------------------------------------------- load cases
class StillWater:
    """A fluid unit holding still water: hydrostatic gauge pressure at the probes."""

    model_name = "still-water"

    def setup(self, scene: Scene) -> Ports:
        w = scene.water
        y = scene.probes.points[:, 1]
        self.p = w.density * w.gravity * np.maximum(w.still_level - y, 0.0)
        g = scene.gauges.count
        self.g = g
        return Ports(inputs=(Port(POSE, (scene.n_blocks, 3), "m,m,rad"),),
                     outputs=(Port(PRESSURE, (self.p.size,), "Pa"), Port(ETA, (g,), "m"),
                              Port(VELOCITY, (g, 2), "m/s")),
                     info={"model": "still-water"})

    def step(self, t: float, dt: float, inputs: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        return {PRESSURE: self.p, ETA: np.zeros(self.g), VELOCITY: np.zeros((self.g, 2))}

    def save(self) -> bytes:
        return b""

    def restore(self, state: bytes) -> None:
        pass

    def close(self) -> None:
        pass


def offset_playback(run, scene: Scene, start_window: int):
    """orchestrator.replay.PlaybackFluid from window `start_window` of the recording on."""
    from orchestrator.replay import PlaybackFluid, probe_map

    class OffsetPlayback(PlaybackFluid):
        def step(self, t, dt, inputs):
            self.k += start_window
            try:
                return super().step(t, dt, inputs)
            finally:
                self.k -= start_window

    return OffsetPlayback(run, probe_map(run, scene))


def wave_interval(run, lead_s: float = 2.0, tail_s: float = 4.0) -> tuple[int, int]:
    """Windows of a recording around the wave's impact: from `lead_s` before the horizontal
    force on the caisson first exceeds 5% of its rise above the start value, to `tail_s`
    after its peak. The blocks are at rest in still water before that."""
    from orchestrator.summary import caisson_forces

    fx = caisson_forces(run)["fx"]
    if fx.size == 0:
        return 0, 0
    rise = fx - fx[0]
    k_peak = int(np.argmax(rise))
    k_on = int(np.argmax(rise > 0.05 * rise[k_peak])) if rise[k_peak] > 0 else 0
    dt = float(run.scene["window_s"])
    a = max(0, k_on - round(lead_s / dt))
    b = min(run.n_windows, k_peak + round(tail_s / dt) + 1)
    return a, b


# ----------------------------------------------------------------------------- the monitor
def block_inertia(scene: Scene) -> tuple[np.ndarray, np.ndarray]:
    """Mass (kg/m) and polar moment about the centroid (kg m) of every block."""
    from services.dda.geometry import polygon_moments

    m = np.array([b.mass for b in scene.blocks])
    inertia = np.array([b.material.density * (mo[3] + mo[4]) for b in scene.blocks
                        for mo in [polygon_moments(np.asarray(b.vertices, float))]])
    return m, inertia


def probe_wrench(scene: Scene) -> np.ndarray:
    """(n_blocks, 3, n_probes): pressure -> (Fx, Fy, moment about the initial centroid) of each
    block, from the probes' tributary lengths and outward normals (Eq. 22-23 summed)."""
    pr = scene.probes
    out = np.zeros((scene.n_blocks, 3, pr.count))
    f = -pr.normals * pr.length[:, None]  # force per pascal
    for i in range(pr.count):
        b = int(pr.block[i])
        r = pr.points[i] - scene.blocks[b].centroid
        out[b, 0, i] = f[i, 0]
        out[b, 1, i] = f[i, 1]
        out[b, 2, i] = r[0] * f[i, 1] - r[1] * f[i, 0]
    return out


@dataclass
class Trace:
    t: list[float] = field(default_factory=list)
    penetration_ratio: list[float] = field(default_factory=list)
    kinetic: list[float] = field(default_factory=list)
    potential: list[float] = field(default_factory=list)
    springs: list[float] = field(default_factory=list)
    work: list[float] = field(default_factory=list)


class DdaMonitor:
    """Wraps a DDA unit (Unit contract) and measures penetration, energy and fluid work at
    every window end; see the module docstring."""

    def __init__(self, inner) -> None:
        self.inner = inner
        self.trace = Trace()

    def setup(self, scene: Scene) -> Ports:
        ports = self.inner.setup(scene)
        self.scene = scene
        self.mass, self.inertia = block_inertia(scene)
        self.moving = np.array([not b.fixed for b in scene.blocks])
        self.size = np.array([b.size for b in scene.blocks])
        self.wrench = probe_wrench(scene)
        s = scene.scenario.dda
        self.kn, self.ks = s.penalty_N_per_m, s.penalty_N_per_m * s.shear_penalty_ratio
        self.g = scene.water.gravity
        # the pose the run starts from (after the unit's settling, if any): the reference of
        # the potential energy and of the work
        start = getattr(getattr(self.inner, "model", None), "pose", None)
        self.pose = (np.asarray(start(), float).copy() if callable(start)
                     else np.zeros((scene.n_blocks, 3)))
        self.pose0 = self.pose.copy()
        self.work = 0.0
        return ports

    def step(self, t: float, dt: float, inputs: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        out = self.inner.step(t, dt, inputs)
        pose = np.asarray(out[POSE], float)
        q = self.wrench @ np.asarray(inputs[PRESSURE], float)  # (n_blocks, 3)
        self.work += float(np.sum(q[self.moving] * (pose - self.pose)[self.moving]))
        self.pose = pose.copy()
        self._measure(t + dt)
        return out

    def _velocities(self) -> np.ndarray:
        model = getattr(self.inner, "model", None)
        vel = getattr(model, "vel", None)
        if vel is not None:
            return np.asarray(vel, float)[:, 0:3]
        return np.zeros((self.scene.n_blocks, 3))

    def _measure(self, t: float) -> None:
        tr = self.trace
        c = self.inner.contact_state()
        closed = np.asarray(c["state"]) > 0
        normal = np.asarray(c["normal_force"], float)
        shear = np.asarray(c["shear_force"], float)
        blocks = np.asarray(c["blocks"], int).reshape(-1, 2)
        pen = np.where(closed, np.maximum(normal, 0.0) / self.kn, 0.0)
        pair = np.minimum(self.size[blocks[:, 0]], self.size[blocks[:, 1]]) if blocks.size \
            else np.zeros(0)
        ratio = float((pen / pair).max()) if pen.size else 0.0
        v = self._velocities()
        mv = self.moving
        ke = 0.5 * float(np.sum(self.mass[mv] * (v[mv, 0] ** 2 + v[mv, 1] ** 2))
                         + np.sum(self.inertia[mv] * v[mv, 2] ** 2))
        pe = float(np.sum(self.mass[mv] * self.g * (self.pose - self.pose0)[mv, 1]))
        springs = float(np.sum(np.where(closed, normal**2 / (2 * self.kn)
                                        + shear**2 / (2 * self.ks), 0.0)))
        tr.t.append(t)
        tr.penetration_ratio.append(ratio)
        tr.kinetic.append(ke)
        tr.potential.append(pe)
        tr.springs.append(springs)
        tr.work.append(self.work)

    def stats(self) -> dict[str, int]:
        model = getattr(self.inner, "model", None)
        return dict(getattr(model, "stats", {}) or {})

    def contact_state(self):
        return self.inner.contact_state()

    def vertices(self):
        return self.inner.vertices()

    def save(self) -> bytes:
        return self.inner.save()

    def restore(self, state: bytes) -> None:
        self.inner.restore(state)

    def close(self) -> None:
        self._final_stats = self.stats()
        self.inner.close()


# ----------------------------------------------------------------------------- classes
def measures(trace: Trace, stats: dict[str, int], weight_size: float) -> dict[str, Any]:
    """The run's numbers the classes are drawn from."""
    e = np.array(trace.kinetic) + np.array(trace.potential) + np.array(trace.springs)
    w = np.array(trace.work)
    # E(t) - E(0) - W(t), E(0) at the first window's end: the springs already hold the
    # settled blocks' weight when the run starts (dda.settle_s), which is not a growth
    resid = (e - e[0]) - (w - w[0]) if e.size else e
    scale = max([float(np.abs(a).max()) for a in (np.array(trace.kinetic),
                                                   np.array(trace.potential),
                                                   np.array(trace.springs), w) if a.size]
                or [0.0])
    sub = max(1, int(stats.get("substeps", 0)))
    return {
        "windows": len(trace.t),
        "max_penetration_over_size": float(max(trace.penetration_ratio, default=0.0)),
        "max_energy_residual_J_per_m": float(resid.max()) if resid.size else 0.0,
        "final_energy_residual_J_per_m": float(resid[-1]) if resid.size else 0.0,
        "energy_scale_J_per_m": scale,
        "energy_floor_J_per_m": THRESHOLDS["energy_floor_weight_size"] * weight_size,
        "max_kinetic_J_per_m": float(max(trace.kinetic, default=0.0)),
        "fluid_work_J_per_m": float(w[-1]) if w.size else 0.0,
        "substeps": int(stats.get("substeps", 0)), "cuts": int(stats.get("cuts", 0)),
        "nonconverged": int(stats.get("nonconverged", 0)),
        "nonconverged_fraction": int(stats.get("nonconverged", 0)) / sub,
        "open_close_iterations_per_substep": int(stats.get("iterations", 0)) / sub,
    }


def classify(m: dict[str, Any], failed: bool) -> str:
    """The class of a point from its measures (module docstring; THRESHOLDS)."""
    if failed:
        return "failed"
    if m["nonconverged_fraction"] > THRESHOLDS["nonconverged_fraction"]:
        return "open-close not converging"
    if m["max_penetration_over_size"] > THRESHOLDS["penetration_over_size"]:
        return "interpenetrating"
    limit = max(THRESHOLDS["energy_residual_over_scale"] * m["energy_scale_J_per_m"],
                m["energy_floor_J_per_m"])
    if m["max_energy_residual_J_per_m"] > limit:
        return "energy growing"
    return "stable"


# ----------------------------------------------------------------------------- one point
def run_point(scene: Scene, load: str, folder: Path, recording=None, start_window: int = 0,
              scenario_text: str = "") -> dict[str, Any]:
    """One DDA run under the load case, logged to folder/run.mcap; returns its stability
    record (class, measures, failure)."""
    from orchestrator.observers.mcap_log import McapLogger
    from orchestrator.runner import run_coupled
    from services.dda.unit import DdaUnit

    folder.mkdir(parents=True, exist_ok=True)
    fluid = StillWater() if load == "still" else offset_playback(recording, scene, start_window)
    monitor = DdaMonitor(DdaUnit())
    t0 = time.perf_counter()
    outcome = run_coupled(scene, fluid, monitor, [McapLogger(folder / "run.mcap")],
                          scenario_text=scenario_text)
    wall = time.perf_counter() - t0
    stats = getattr(monitor, "_final_stats", None) or monitor.stats()
    mv = [b for b in scene.blocks if not b.fixed]
    weight_size = sum(b.mass * scene.water.gravity * b.size for b in mv)
    m = measures(monitor.trace, stats, weight_size)
    failed = outcome.failure is not None
    return {"class": classify(m, failed), "measures": m, "thresholds": THRESHOLDS,
            "load": load, "failure": str(outcome.failure) if failed else "",
            "time_step_s": scene.scenario.dda.time_step_s,
            "penalty_N_per_m": scene.scenario.dda.penalty_N_per_m, "wall_s": wall,
            "trace": {k: getattr(monitor.trace, k) for k in ("t", "penetration_ratio")}}


def stability_point(spec: Spec) -> tuple[bool, str, str]:
    """Sweep task: one map point (options: load "still" | "wave", recording, start_window,
    duration_s). The point is complete once classified, whether or not its run failed."""
    from orchestrator.readback import read_run
    from orchestrator.summary import summarise
    from services.scene.builder import build_scene
    from services.scene.load import parse_scenario_text, read_scenario_text, scenario_to_toml

    o = spec.options
    folder = Path(spec.folder)
    folder.mkdir(parents=True, exist_ok=True)
    text = read_scenario_text(spec.scenario)
    over = [*spec.overrides, 'coupling.scheme="serial"', 'coupling.mode="one-way"',
            f"coupling.duration_s={float(o['duration_s'])!r}",
            f"output.dir={json.dumps(str(folder))}"]
    recording = None
    if o["load"] == "wave":
        recording = read_run(o["recording"])
        over.append(f"coupling.window_s={float(recording.scene['window_s'])!r}")
    sc = parse_scenario_text(text, spec.scenario, over)
    resolved = scenario_to_toml(sc)
    (folder / "scenario.toml").write_text(resolved, encoding="utf-8")
    scene = build_scene(sc, text)
    rec = run_point(scene, o["load"], folder, recording, int(o.get("start_window", 0)),
                    resolved)
    summary = summarise(read_run(folder / "run.mcap"))
    summary["stability"] = rec
    (folder / "summary.json").write_text(json.dumps(summary, indent=1) + "\n", encoding="utf-8")
    log = (f"{o['load']}: dt {rec['time_step_s']:g} s, penalty {rec['penalty_N_per_m']:g} N/m "
           f"-> {rec['class']} ({rec['wall_s']:.1f} s wall)\n")
    return True, "", log


# ----------------------------------------------------------------------------- the map
@dataclass
class DdaMap:
    load: str
    time_steps: list[float]
    penalties: list[float]
    classes: list[list[str]]  # [i_penalty][i_dt]
    points: list[dict[str, Any]]
    wall_s: float
    cost: dict[str, Any] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        return {"study": "dda time step x penalty", "load": self.load,
                "time_steps_s": self.time_steps, "penalties_N_per_m": self.penalties,
                "classes": self.classes, "class_names": [*CLASSES, NOT_RUN],
                "thresholds": THRESHOLDS, "points": self.points, "wall_s": self.wall_s,
                "cost": self.cost}


def run_map(scenario: str | Path, out: Path, pool, time_steps: list[float],
            penalties: list[float], load: str, duration_s: float,
            recording: str | Path | None = None, start_window: int = 0,
            extra: list[str] | None = None, progress: bool | None = None) -> DdaMap:
    """The map as a sweep over dda.time_step_s x dda.penalty_N_per_m (stability_point)."""
    from orchestrator.studies.sweep import run_sweep
    from orchestrator.studies.variants import Axis, expand

    axes = [Axis("dda.penalty_N_per_m", tuple(repr(float(p)) for p in penalties)),
            Axis("dda.time_step_s", tuple(repr(float(d)) for d in time_steps))]
    # a step below the smallest time step of the map must be allowed to be cut
    floor = min(1e-7, min(time_steps) / 10)
    variants = expand(axes, [*(extra or []), f"dda.min_time_step_s={floor!r}"])
    options = {"load": load, "duration_s": float(duration_s), "start_window": int(start_window),
               "recording": str(Path(recording).resolve()) if recording else ""}
    res = run_sweep(scenario, variants, out, pool, task=TASK, options=options,
                    progress=progress, meta={"study": "dda stability map", "load": load})
    classes = [["" for _ in time_steps] for _ in penalties]
    points = []
    for row in res.rows:
        i = [float(p) for p in penalties].index(float(row["dda.penalty_N_per_m"]))
        j = [float(d) for d in time_steps].index(float(row["dda.time_step_s"]))
        folder = out / row["folder"]
        if row["status"] != "completed":  # the point could not be run at all (its error)
            classes[i][j] = NOT_RUN
            points.append({"penalty_N_per_m": penalties[i], "time_step_s": time_steps[j],
                           "class": NOT_RUN, "failure": row["error"], "folder": row["folder"]})
            continue
        st = json.loads((folder / "summary.json").read_text())["stability"]
        classes[i][j] = st["class"]
        points.append({"penalty_N_per_m": penalties[i], "time_step_s": time_steps[j],
                       "class": st["class"], "failure": st["failure"],
                       "measures": st["measures"], "wall_s": st["wall_s"],
                       "folder": row["folder"]})
    from orchestrator.studies.sweep import cost

    return DdaMap(load, list(time_steps), list(penalties), classes, points, res.wall_s,
                  cost(res.rows))


_COLOURS = {"stable": "#27ae60", "interpenetrating": "#e67e22", "energy growing": "#8e44ad",
            "open-close not converging": "#2980b9", "failed": "#c0392b", NOT_RUN: "#bdc3c7"}
_MARKERS = {"stable": "o", "interpenetrating": "v", "energy growing": "^",
            "open-close not converging": "s", "failed": "X", NOT_RUN: "."}


def plot_maps(maps: list[DdaMap], path: Path, young_modulus: float) -> None:
    """One panel per load case: classes over time step (x) and penalty (y, in units of E)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    fig, axes = plt.subplots(1, len(maps), figsize=(5.2 * len(maps), 4.2), sharey=True,
                             squeeze=False)
    for ax, mp in zip(axes[0], maps, strict=True):
        pen = {(pt["penalty_N_per_m"], pt["time_step_s"]):
               pt.get("measures", {}).get("max_penetration_over_size") for pt in mp.points}
        for i, p in enumerate(mp.penalties):
            for j, d in enumerate(mp.time_steps):
                c = mp.classes[i][j]
                ax.scatter(d, p / young_modulus, s=150, c=_COLOURS.get(c, "k"),
                           marker=_MARKERS.get(c, "o"), edgecolors="k", linewidths=0.5)
                v = pen.get((p, d))
                if v is not None:  # the largest overlap / unit size, under the marker
                    ax.annotate(f"{v:.1e}", (d, p / young_modulus), textcoords="offset points",
                                xytext=(0, -15), ha="center", fontsize=6)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ys = [p / young_modulus for p in mp.penalties]
        ax.set_ylim(min(ys) / 4, max(ys) * 2.5)  # room for the numbers under the markers
        ax.set_xticks(mp.time_steps, [f"{d:g}" for d in mp.time_steps])
        ax.set_yticks([p / young_modulus for p in mp.penalties],
                      [f"{p / young_modulus:.3g} E" for p in mp.penalties])
        ax.minorticks_off()
        ax.set_xlabel("largest DDA time step (s)")
        ax.set_title(f"{'still water' if mp.load == 'still' else 'recorded wave load'}")
    axes[0][0].set_ylabel(f"contact penalty P (E = {young_modulus:.3g} Pa)")
    order = [*CLASSES, NOT_RUN]
    present = sorted({c for mp in maps for row in mp.classes for c in row}, key=order.index)
    handles = [Line2D([], [], ls="", marker=_MARKERS[c], color=_COLOURS[c], markersize=9,
                      markeredgecolor="k", label=c) for c in present]
    fig.legend(handles=handles, loc="lower center", ncol=len(handles), frameon=False)
    fig.suptitle("DDA on the paper scene: where time step and penalty fail "
                 "(numbers: largest overlap / unit size)")
    fig.tight_layout(rect=(0, 0.08, 1, 1))
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def young_modulus(scene: Scene) -> float:
    """E of the moving blocks' material (the unit of Shi's penalty range 10E-1000E)."""
    mats = {b.material.young_modulus for b in scene.blocks if not b.fixed}
    return float(max(mats)) if mats else math.nan
