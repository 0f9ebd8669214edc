"""Benchmark: speed against accuracy of every fluid model, charted.

Case: a solitary wave a/h = 0.2 on a vertical wall over a flat bed (scenarios/wall-flat.toml,
h = 1 m), where the maximum run-up has a reference: R/h = 2e + e^2/2 + 3e^3/4 (Su & Mirie
1980; Byatt-Smith 1971), e = a/h. Each model runs alone against the fixed wall for 9 s (the
reflection is over by then) at several resolutions; the error of the run-up at the wall
and of the peak horizontal force (against the finest SGN run) are put against wall time.

Prints a table, writes bench/results/speed_accuracy.json and speed_accuracy.png. Never
fails on time. OpenFOAM runs are skipped when interFoam is not installed.

    .venv/bin/python bench/speed_accuracy.py [--quick]
"""

from __future__ import annotations

import argparse
import json
import platform
import tempfile
import time
from pathlib import Path

import numpy as np

from services.fluid.models.openfoam.environment import unavailable_reason
from services.fluid.unit import FluidUnit
from services.scene import load_scene

SCENARIO = "scenarios/wall-flat.toml"
DURATION = 9.0
WINDOW = 0.02
WALL_GAUGE = 29.9  # 0.1 m in front of the face: a cell column of every mesh used


def run_once(model: str, overrides: list[str]) -> dict:
    base = [f"coupling.duration_s={DURATION}", f"coupling.window_s={WINDOW}",
            f"gauges.x_m=[8.0, {WALL_GAUGE}]"]
    with tempfile.TemporaryDirectory() as tmp:
        scene = load_scene(SCENARIO, [*base, f'output.dir="{tmp}"', *overrides])
        unit = FluidUnit(model)
        t0 = time.perf_counter()
        unit.setup(scene)
        face = unit.layout.face
        w = scene.probes.length[face]
        pose = np.zeros((scene.n_blocks, 3))
        n = round(DURATION / WINDOW)
        run_up, force = -np.inf, 0.0
        for k in range(n):
            out = unit.step(k * WINDOW, WINDOW, {"pose": pose})
            run_up = max(run_up, float(out["eta"][1]))
            force = max(force, float(np.sum(out["pressure"][face] * w)))
        wall = time.perf_counter() - t0
        unit.close()
    e = scene.wave.height / scene.wave.depth
    ref = (2 * e + e**2 / 2 + 3 * e**3 / 4) * scene.wave.depth
    return {"model": model, "overrides": overrides, "wall_s": wall, "run_up_m": run_up,
            "run_up_error": abs(run_up - ref) / ref, "run_up_reference_m": ref,
            "peak_force_N_per_m": force}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="coarser OpenFOAM meshes only")
    args = ap.parse_args()
    run_once("sgn", ["fluid.cell_size_m=0.2"])  # numba warm-up, not reported
    cases = [("analytic", [])]
    cases += [("sgn", [f"fluid.cell_size_m={dx}"]) for dx in (0.2, 0.1, 0.05, 0.025)]
    if unavailable_reason() is None:
        meshes = [(0.4, 0.08), (0.2, 0.04)] + ([] if args.quick else [(0.1, 0.02)])
        cases += [("openfoam", [f"fluid.cell_size_m={dx}", f"fluid.openfoam_cell_height_m={dy}"])
                  for dx, dy in meshes]
    else:
        print(f"OpenFOAM skipped: {unavailable_reason()}")
    rows = [run_once(m, o) for m, o in cases]
    ref_force = next(r for r in reversed(rows) if r["model"] == "sgn")["peak_force_N_per_m"]
    for r in rows:
        r["force_error_vs_finest_sgn"] = abs(r["peak_force_N_per_m"] - ref_force) / ref_force
    print(f"{'model':<9} {'resolution':<34} {'wall s':>8} {'run-up m':>9} {'err %':>7} "
          f"{'force kN/m':>10} {'vs SGN %':>8}")
    for r in rows:
        res = " ".join(o.split(".", 1)[-1] for o in r["overrides"]) or "-"
        print(f"{r['model']:<9} {res:<34} {r['wall_s']:8.2f} {r['run_up_m']:9.4f} "
              f"{100 * r['run_up_error']:7.2f} {r['peak_force_N_per_m'] / 1e3:10.3f} "
              f"{100 * r['force_error_vs_finest_sgn']:8.2f}")
    out = Path("bench/results")
    out.mkdir(parents=True, exist_ok=True)
    meta = {"machine": platform.platform(), "python": platform.python_version(),
            "case": SCENARIO, "duration_s": DURATION, "window_s": WINDOW}
    (out / "speed_accuracy.json").write_text(json.dumps({"meta": meta, "runs": rows}, indent=1))
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.5))
    for model, marker in (("analytic", "s"), ("sgn", "o"), ("openfoam", "^")):
        sel = [r for r in rows if r["model"] == model]
        if sel:
            ax.loglog([r["wall_s"] for r in sel], [max(r["run_up_error"], 1e-5) for r in sel],
                      marker=marker, label=model)
    ax.set_xlabel("wall time for 9 s simulated (s)")
    ax.set_ylabel("run-up error vs R/h = 2e + e²/2 + 3e³/4")
    ax.set_title("solitary wave a/h = 0.2 on a vertical wall: speed vs accuracy")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "speed_accuracy.png", dpi=120)
    print(f"wrote {out / 'speed_accuracy.json'} and {out / 'speed_accuracy.png'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
