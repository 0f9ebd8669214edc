"""Study (c): the coupling window against the wave's time scale. The paper scene with SGN + DDA,
one-way and two-way, at windows from 1 ms to 0.2 s: how the caisson's peak horizontal force
and its sliding change as the window grows.

Time scales of the wave, both stated in the JSON:
- the incident solitary wave's passage time at half height, T_half = 2 arcsech(sqrt(1/2)) /
  (k c) with k = sqrt(3 H / (4 d^3)) and c = sqrt(g (d + H)) (Eq. 24-26);
- the rise time of the force on the caisson, 10% to 90% of its peak above the start value,
  measured on the finest window's run.
The window a partitioned scheme may use is a fraction of the faster of the two.

Every point is a `cosim run` of the sweep engine (its own folder, reused on a rerun).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

WINDOWS = (0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1, 0.2)
MODES = ("one-way", "two-way")


def solitary_half_time(height: float, depth: float, g: float) -> float:
    """Time the incident solitary wave's elevation stays above H/2 at a fixed point, s."""
    k = math.sqrt(3.0 * height / (4.0 * depth**3))
    c = math.sqrt(g * (depth + height))
    return 2.0 * math.acosh(math.sqrt(2.0)) / (k * c)


def force_rise_time(mcap: Path) -> float | None:
    """10% -> 90% rise time of the caisson's horizontal force above its start value, s."""
    from orchestrator.readback import read_run
    from orchestrator.summary import caisson_forces

    run = read_run(mcap)
    fx = caisson_forces(run)["fx"]
    if fx.size < 3:
        return None
    rise = fx - fx[0]
    k = int(np.argmax(rise))
    if rise[k] <= 0:
        return None
    before = rise[: k + 1]
    t10 = run.t[int(np.argmax(before >= 0.1 * rise[k]))]
    t90 = run.t[int(np.argmax(before >= 0.9 * rise[k]))]
    return float(t90 - t10)


@dataclass
class WindowStudy:
    rows: list[dict[str, Any]]
    half_time_s: float
    rise_time_s: float | None
    wall_s: float
    cost: dict[str, Any]

    def to_json(self) -> dict[str, Any]:
        return {"study": "coupling window against the wave's time scale (SGN + DDA)",
                "solitary_half_height_time_s": self.half_time_s,
                "force_rise_time_s": self.rise_time_s, "runs": self.rows,
                "wall_s": self.wall_s, "cost": self.cost}


def run_study(scenario: str | Path, out: Path, pool, windows=WINDOWS, modes=MODES,
              extra: list[str] | None = None, progress: bool | None = None) -> WindowStudy:
    from orchestrator.studies.sweep import cost, run_sweep
    from orchestrator.studies.variants import Axis, expand
    from services.scene.load import load_scenario

    axes = [Axis("coupling.mode", tuple(f'"{m}"' for m in modes)),
            Axis("coupling.window_s", tuple(repr(float(w)) for w in windows))]
    # SGN: the study is about the coupling window, so the reduced model runs on the paper
    # scene even though its measured envelope refuses that scene (overtopping, a/h 0.6)
    base = ['fluid.model="sgn"', "fluid.proceed_outside_validity=true",
            'coupling.scheme="serial"', *(extra or [])]
    res = run_sweep(scenario, expand(axes, base), out, pool, progress=progress,
                    meta={"study": "window"})
    sc = load_scenario(scenario, base)
    half = solitary_half_time(sc.wave.height_m, sc.wave.depth_m, sc.water.gravity_m_s2)
    rows = []
    finest = None
    for row in res.rows:
        rows.append({"mode": row["coupling.mode"], "window_s": row["coupling.window_s"],
                     "status": row["status"], "error": row["error"],
                     "peak_force_N_per_m": row.get("peak_force.horizontal_N_per_m"),
                     "peak_time_s": row.get("peak_force.time_s"),
                     "max_sliding_m": row.get("caisson.max_sliding_m"),
                     "final_dx_m": row.get("caisson.final_dx_m"),
                     "wall_s": row.get("wall_s"), "folder": row["folder"]})
        if row["status"] == "completed" and (finest is None or
                                             row["coupling.window_s"] < finest[0]):
            finest = (row["coupling.window_s"], out / row["folder"] / "run.mcap")
    rise = force_rise_time(finest[1]) if finest else None
    return WindowStudy(rows, half, rise, res.wall_s, cost(res.rows))


def plot_study(ws: WindowStudy, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    for mode, style in zip(MODES, ("o-", "s--"), strict=True):
        rs = sorted((r for r in ws.rows if r["mode"] == mode and r["status"] == "completed"),
                    key=lambda r: r["window_s"])
        if not rs:
            continue
        w = [r["window_s"] for r in rs]
        axes[0].plot(w, [r["peak_force_N_per_m"] / 1e3 for r in rs], style, label=mode)
        axes[1].plot(w, [r["max_sliding_m"] * 1e3 for r in rs], style, label=mode)
    for ax, ylabel in zip(axes, ("peak horizontal force on the caisson (kN/m)",
                                 "largest caisson sliding (mm)"), strict=True):
        ax.set_xscale("log")
        ax.set_xlabel("coupling window (s)")
        ax.set_ylabel(ylabel)
        ax.axvline(ws.half_time_s, color="k", lw=0.8, ls=":",
                   label=f"wave above H/2 for {ws.half_time_s:.2f} s")
        if ws.rise_time_s:
            ax.axvline(ws.rise_time_s, color="grey", lw=0.8, ls="--",
                       label=f"force rise 10-90% in {ws.rise_time_s:.2f} s")
        ax.legend(fontsize=7)
    fig.suptitle("paper scene, SGN + DDA: coupling window against the wave's time scale")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write(ws: WindowStudy, out: Path) -> list[Path]:
    out.mkdir(parents=True, exist_ok=True)
    j = out / "window.json"
    j.write_text(json.dumps(ws.to_json(), indent=1) + "\n", encoding="utf-8")
    p = out / "window.png"
    plot_study(ws, p)
    return [j, p]
