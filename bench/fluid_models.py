"""Benchmark: wall time per simulated second of each fluid model on the paper scene.

Runs the fluid unit alone (fixed caisson) for the scene's coupling.duration_s (30 s) in
windows of coupling.window_s, at three resolutions per model (SGN: cell size; analytic: the
window, its only discretisation), and reports the maximum run-up at the wall, the peak
horizontal force on the seaward face, and their errors against the finest SGN run
(cell 0.125 m). Prints a table and writes bench/results/fluid_models.json. Never fails on
time. One core (numba kernels are single-threaded).

    .venv/bin/python bench/fluid_models.py [--quick]
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import numpy as np

from services.fluid.unit import FluidUnit
from services.scene import load_scene

SCENARIO = "scenarios/paper-caisson.toml"


def run_once(model: str, overrides: list[str]) -> dict:
    scene = load_scene(SCENARIO, ["fluid.proceed_outside_validity=true", *overrides])
    unit = FluidUnit(model)
    unit.setup(scene)
    cp = scene.scenario.coupling
    n = round(cp.duration_s / cp.window_s)
    dt = cp.duration_s / n
    pose = np.zeros((scene.n_blocks, 3))
    face = unit.layout.face
    w = scene.probes.length[face]
    run_up, force, t_force = -np.inf, 0.0, 0.0
    t0 = time.perf_counter()
    for k in range(n):
        out = unit.step(k * dt, dt, {"pose": pose})
        run_up = max(run_up, unit.impl.wall_eta())
        f = float(np.sum(out["pressure"][face] * w))
        if f > force:
            force, t_force = f, (k + 1) * dt
    wall = time.perf_counter() - t0
    return {
        "model": model, "overrides": overrides, "duration_s": cp.duration_s,
        "window_s": dt, "wall_s": wall, "wall_s_per_sim_s": wall / cp.duration_s,
        "sub_steps": int(getattr(unit.impl, "steps", n)), "cells": int(getattr(unit.impl, "n", 0)),
        "wall_run_up_m": float(run_up), "peak_force_N_per_m": force, "peak_force_time_s": t_force,
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="skip the finest reference run")
    args = ap.parse_args()
    run_once("sgn", ["fluid.cell_size_m=2.0", "coupling.duration_s=1"])  # JIT warm-up
    cases = [("sgn", [f"fluid.cell_size_m={c}"]) for c in (1.0, 0.5, 0.25)]
    cases += [("analytic", [f"coupling.window_s={w}"]) for w in (0.1, 0.01, 0.001)]
    ref_case = ("sgn", ["fluid.cell_size_m=0.25" if args.quick else "fluid.cell_size_m=0.125"])
    ref = run_once(*ref_case)
    rows = []
    for model, ov in cases:
        r = run_once(model, ov)
        r["run_up_error_rel"] = abs(r["wall_run_up_m"] / ref["wall_run_up_m"] - 1)
        r["force_error_rel"] = abs(r["peak_force_N_per_m"] / ref["peak_force_N_per_m"] - 1)
        rows.append(r)
    print(f"reference: SGN {ref_case[1][0]}: run-up {ref['wall_run_up_m']:.3f} m, peak force "
          f"{ref['peak_force_N_per_m'] / 1e3:.1f} kN/m at {ref['peak_force_time_s']:.2f} s, "
          f"{ref['wall_s']:.2f} s wall")
    print(f"{'model':9s} {'setting':26s} {'cells':>6s} {'steps':>7s} {'wall s':>8s} "
          f"{'s/sim s':>9s} {'run-up m':>9s} {'err':>7s} {'F kN/m':>8s} {'err':>7s}")
    for r in rows:
        print(f"{r['model']:9s} {r['overrides'][0]:26s} {r['cells']:6d} {r['sub_steps']:7d} "
              f"{r['wall_s']:8.3f} {r['wall_s_per_sim_s']:9.4f} {r['wall_run_up_m']:9.3f} "
              f"{100 * r['run_up_error_rel']:6.2f}% {r['peak_force_N_per_m'] / 1e3:8.1f} "
              f"{100 * r['force_error_rel']:6.2f}%")
    out = Path(__file__).parent / "results" / "fluid_models.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({
        "scenario": SCENARIO, "machine": platform.platform(), "python": platform.python_version(),
        "reference": ref, "runs": rows,
    }, indent=2))
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
