"""What fluid.turbulence changes in a non-breaking wave: the solitary wave of
scenarios/wall-flat.toml (a/h = 0.2 on a flat bed) reflected by a vertical wall, run with the
OpenFOAM model laminar, with k-omega SST and with k-epsilon on the same mesh. Prints, for
each, the maximum run-up on the wall against the weakly nonlinear theory
R/h = 2e + e^2/2 + 3e^3/4 (Su & Mirie 1980; computed here, the reference of
tests/test_openfoam.py), and the largest k and nut in the water at the end, relative to the
free-stream seed (turbulence.py) and to the water's viscosity: in this potential flow any
growth is the over-production Larsen & Fuhrman (2018, J. Fluid Mech. 853) describe.

    python bench/turbulence_runup.py [--near 0.05] [--far 0.1]

Writes bench/results/turbulence_runup.json. Never fails on time.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from services.fluid.models.openfoam import turbulence as turb  # noqa: E402
from services.fluid.models.openfoam.environment import unavailable_reason  # noqa: E402
from services.fluid.models.openfoam.model import OpenFoamModel  # noqa: E402
from services.scene import load_scene  # noqa: E402

SCENARIO = ROOT / "scenarios/wall-flat.toml"
DURATION, WINDOW, X_WALL_GAUGE = 9.0, 0.02, 29.95


def run_once(model_name: str, near: float, far: float, case: Path) -> dict:
    scene = load_scene(SCENARIO, [
        f"coupling.duration_s={DURATION}", f"coupling.window_s={WINDOW}",
        f"gauges.x_m=[8.0, {X_WALL_GAUGE}]", f"fluid.openfoam_near_cell_m={near}",
        f"fluid.openfoam_far_cell_m={far}", f'fluid.turbulence="{model_name}"',
        f"fluid.write_times_s=[{DURATION}]"])  # the last sample: the run's final fields
    t0 = time.perf_counter()
    model = OpenFoamModel(scene, case_dir=case)
    run_up, t = -1.0, 0.0
    try:
        while t < DURATION - 1e-9:
            model.advance(t, WINDOW)
            t += WINDOW
            run_up = max(run_up, float(model.eta_at(np.array([X_WALL_GAUGE]))[0]))
    finally:
        model.close()
    wall = time.perf_counter() - t0
    out = {"model": model_name, "cells": model.run.n_cells, "run_up_m": run_up,
           "wall_s": wall}
    if model_name != "laminar":
        from foamlib import FoamCase

        tdir = min(FoamCase(case), key=lambda d: abs(d.time - (DURATION - model.run.t_offset)))
        alpha = np.asarray(tdir["alpha.water"].internal_field, float)
        k = np.asarray(tdir["k"].internal_field, float)
        nut = np.asarray(tdir["nut"].internal_field, float)
        wet = alpha > 0.5
        fs = turb.free_stream(scene.wave.depth, scene.water.gravity)
        nu = scene.water.dynamic_viscosity / scene.water.density
        out.update({"k_seed_m2_s2": fs.k, "k_max_water_over_seed": float(k[wet].max() / fs.k),
                    "nut_max_water_over_nu": float(nut[wet].max() / nu),
                    "nut_median_water_over_nu": float(np.median(nut[wet]) / nu)})
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--near", type=float, default=0.05)
    ap.add_argument("--far", type=float, default=0.1)
    args = ap.parse_args()
    why = unavailable_reason()
    if why:
        print(f"OpenFOAM unavailable: {why}")
        return
    scene = load_scene(SCENARIO)
    e = scene.wave.height / scene.wave.depth
    theory = (2 * e + e**2 / 2 + 3 * e**3 / 4) * scene.wave.depth
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for name in ("laminar", *turb.RAS_MODELS):
            r = run_once(name, args.near, args.far, Path(tmp) / name)
            r["run_up_error"] = r["run_up_m"] / theory - 1.0
            rows.append(r)
            extra = "" if name == "laminar" else (
                f"  k_max/seed {r['k_max_water_over_seed']:.3g}  nut_max/nu "
                f"{r['nut_max_water_over_nu']:.3g}")
            print(f"{name:10s} cells {r['cells']}  run-up {r['run_up_m']:.4f} m "
                  f"({100 * r['run_up_error']:+.2f} % of {theory:.4f} m)  wall "
                  f"{r['wall_s']:.0f} s{extra}", flush=True)
    res = {"command": "python bench/turbulence_runup.py " + " ".join(sys.argv[1:]),
           "theory_run_up_m": theory, "near_cell_m": args.near, "far_cell_m": args.far,
           "machine": platform.node(), "runs": rows}
    out = ROOT / "bench/results/turbulence_runup.json"
    out.write_text(json.dumps(res, indent=1) + "\n")
    print(f"wrote {out.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
