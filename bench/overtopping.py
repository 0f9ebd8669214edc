"""Overtopping of a low-crested wall on a flat bed (scenarios/low-wall-flat.toml) with the
OpenFOAM model at three resolutions a factor sqrt(2) apart: the overtopped volume (the time
integral of the discharge over the wall's rear crest edge) against the water gained shoreward
of that edge (volume balance), and its grid convergence: observed order p and Richardson's
grid-convergence index GCI of the finest grid (Roache 1994; Celik et al. 2008, J. Fluids Eng.
130, 078001: p = |ln|e32/e21|| / ln r, GCI_fine = 1.25 |e21/f1| / (r^p - 1)).

    python bench/overtopping.py [--quick]

Prints the table and writes bench/results/overtopping.json. Never fails on time.
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from services.fluid.models.openfoam.environment import unavailable_reason  # noqa: E402
from services.fluid.models.openfoam.model import OpenFoamModel  # noqa: E402
from services.scene import load_scene  # noqa: E402

SCENARIO = ROOT / "scenarios/low-wall-flat.toml"
NEAR, FAR = 0.04, 0.1  # the scenario's sizes: the "medium" grid here
RATIO = math.sqrt(2.0)


def run_once(factor: float, case: Path) -> dict:
    scene = load_scene(SCENARIO, [f"fluid.openfoam_near_cell_m={NEAR * factor}",
                                  f"fluid.openfoam_far_cell_m={FAR * factor}"])
    sc = scene.scenario
    dt, duration = sc.coupling.window_s, sc.coupling.duration_s
    t0 = time.perf_counter()
    model = OpenFoamModel(scene, case_dir=case)
    try:
        t_setup = time.perf_counter() - t0
        t = 0.0
        peak = 0.0
        while t < duration - 1e-9:
            model.advance(t, dt)
            t += dt
            peak = max(peak, float(model.overtopping()[0]))
        volume = float(model.overtopping()[1])
        _, water = model.run.shoreward_water()
        gained = float(water[-1] - water[0])
        cells = model.run.n_cells
    finally:
        model.close()
    wall = time.perf_counter() - t0
    return {"near_cell_m": NEAR * factor, "far_cell_m": FAR * factor, "cells": cells,
            "overtopped_volume_m3_per_m": volume, "gained_shoreward_m3_per_m": gained,
            "balance_error": abs(volume - gained) / volume if volume else None,
            "peak_discharge_m3_s_per_m": peak, "setup_s": t_setup, "wall_s": wall,
            "simulated_s": duration}


def convergence(f: list[float], r: float) -> dict:
    """Observed order and GCI from three solutions, fine to coarse (Celik et al. 2008)."""
    f1, f2, f3 = f
    e21, e32 = f2 - f1, f3 - f2
    out = {"r": r, "e21": e21, "e32": e32, "monotone": e21 * e32 > 0}
    if e21 == 0 or e32 == 0:
        return {**out, "order": None, "gci_fine": 0.0, "extrapolated": f1}
    p = abs(math.log(abs(e32 / e21))) / math.log(r)
    ext = (r**p * f1 - f2) / (r**p - 1)
    gci = 1.25 * abs(e21 / f1) / (r**p - 1)
    return {**out, "order": p, "extrapolated": ext, "gci_fine": gci}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true",
                    help="coarser grids (factors 2, 2 sqrt 2, 4 of the scenario's cell sizes)")
    args = ap.parse_args()
    why = unavailable_reason()
    if why:
        print(f"OpenFOAM unavailable: {why}")
        return 0
    base = 2.0 if args.quick else 1.0 / RATIO
    factors = [base, base * RATIO, base * RATIO**2]  # fine, medium, coarse
    rows = []
    with tempfile.TemporaryDirectory(prefix="overtopping-") as tmp:
        for k, fac in enumerate(factors):
            rows.append(run_once(fac, Path(tmp) / f"grid{k}"))
            r = rows[-1]
            print(f"near {r['near_cell_m']:.4f} m far {r['far_cell_m']:.3f} m: "
                  f"{r['cells']} cells, V = {r['overtopped_volume_m3_per_m']:.5f} m3/m, "
                  f"gained {r['gained_shoreward_m3_per_m']:.5f}, "
                  f"balance {100 * r['balance_error']:.3f}%, {r['wall_s']:.0f} s", flush=True)
    conv = convergence([r["overtopped_volume_m3_per_m"] for r in rows], RATIO)
    print(f"observed order p = {conv['order']}, GCI(fine) = "
          f"{100 * conv['gci_fine']:.2f}%, extrapolated V = {conv['extrapolated']:.5f} m3/m"
          f" ({'monotone' if conv['monotone'] else 'oscillatory'} convergence)")
    out = ROOT / "bench" / "results"
    out.mkdir(parents=True, exist_ok=True)
    meta = {"machine": platform.platform(), "python": platform.python_version(),
            "scenario": str(SCENARIO.relative_to(ROOT)), "command":
            "python bench/overtopping.py" + (" --quick" if args.quick else "")}
    name = "overtopping_quick.json" if args.quick else "overtopping.json"
    (out / name).write_text(json.dumps({"meta": meta, "runs": rows, "convergence": conv},
                                       indent=1, default=float))
    print(f"wrote {out / name}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
