"""Benchmark: the paper scene's peak horizontal force on the caisson, for every fluid model.

Runs the fluid unit alone (fixed caisson, one-way) on scenarios/paper-caisson.toml for
`--duration` s in windows of `--window` s and records, at every window, the horizontal force
per metre on the caisson from the probe pressures the DDA receives: sum(p * length * -n_x)
over the caisson's probes (seaward face minus rear face; the base and crest add nothing
horizontally), and the force on the seaward face alone. Prints a table and writes
bench/results/paper_peak_force_<label>.json; `--table` merges every label into
bench/results/paper_peak_force.md (the before/after table of issue 10). Never fails on time.

    .venv/bin/python bench/paper_peak_force.py --label before [--models analytic,sgn,openfoam]
    .venv/bin/python bench/paper_peak_force.py --table
"""

from __future__ import annotations

import argparse
import json
import platform
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

from services.fluid.unit import FluidUnit
from services.scene import load_scene

SCENARIO = "scenarios/paper-caisson.toml"
RESULTS = Path(__file__).parent / "results"
SETTINGS = {  # resolution per model (the analytic model has none but the window)
    "analytic": [],
    "sgn": ["fluid.cell_size_m=0.5"],
    "openfoam": ['fluid.resolution="coarse"'],  # the cut-cell mesh (0.35 m at the structure)
}


def run_model(model: str, duration: float, window: float) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        overrides = ["fluid.proceed_outside_validity=true", f"coupling.duration_s={duration}",
                     f"coupling.window_s={window}", f'output.dir="{tmp}"', *SETTINGS[model]]
        scene = load_scene(SCENARIO, overrides)
        unit = FluidUnit(model)
        t0 = time.perf_counter()
        unit.setup(scene)
        pr = scene.probes
        own = pr.block == scene.wall.block
        fx = -pr.normals[:, 0] * pr.length * own  # horizontal force per unit pressure
        face = unit.layout.face
        pose = np.zeros((scene.n_blocks, 3))
        n = round(duration / window)
        best = {"net": (0.0, 0.0), "face": (0.0, 0.0)}
        try:
            for k in range(n):
                out = unit.step(k * window, window, {"pose": pose})
                p = out["pressure"]
                t = (k + 1) * window
                net = float(p @ fx)
                front = float(p[face] @ pr.length[face])
                if net > best["net"][0]:
                    best["net"] = (net, t)
                if front > best["face"][0]:
                    best["face"] = (front, t)
        finally:
            unit.close()
        wall = time.perf_counter() - t0
    return {"model": model, "settings": SETTINGS[model], "duration_s": duration,
            "window_s": window, "wall_s": wall,
            "peak_net_force_N_per_m": best["net"][0], "peak_net_force_time_s": best["net"][1],
            "peak_face_force_N_per_m": best["face"][0], "peak_face_force_time_s": best["face"][1]}


def write_table() -> Path:
    runs = {}
    for f in sorted(RESULTS.glob("paper_peak_force_*.json")):
        data = json.loads(f.read_text())
        runs[data["label"]] = data
    labels = sorted(runs, key=lambda s: (s != "before", s))
    models = ["analytic", "sgn", "openfoam"]
    lines = ["# Paper scene: peak horizontal force on the caisson (kN/m)", "",
             "From `bench/paper_peak_force.py`: fluid unit alone, fixed caisson; net = seaward "
             "face minus rear face from the probe pressures the DDA receives; face = seaward "
             "face alone. Commits (model: commit): " + "; ".join(
                 f"{lab}: " + ", ".join(f"{r['model']} {r.get('commit', runs[lab]['commit'])}"
                                        for r in runs[lab]["runs"]) for lab in labels),
             "", "| model | " + " | ".join(f"{lab} net | {lab} face" for lab in labels) + " |",
             "|---|" + "---|---|" * len(labels)]
    for m in models:
        cells = []
        for lab in labels:
            r = next((r for r in runs[lab]["runs"] if r["model"] == m), None)
            cells += ([f"{r['peak_net_force_N_per_m'] / 1e3:.0f} ({r['peak_net_force_time_s']:.2f}"
                       " s)", f"{r['peak_face_force_N_per_m'] / 1e3:.0f}"] if r else ["-", "-"])
        lines.append(f"| {m} ({', '.join(SETTINGS[m]) or 'window'}) | " + " | ".join(cells) + " |")
    lines += ["", "Between before and after (issue 10): every model starts from the exact (Euler) "
              "solitary wave, 193.9 m^2 (before: SGN the SGN wave, 226.3 m^2; OpenFOAM and the "
              "analytic model Eq. 24-26, 178.9 m^2); one porous law (van Gent 1995, KC from the "
              "velocity in the layer) in SGN and OpenFOAM; SGN's breaking switch ignores "
              "standing crests and its wall pressure integrates to its own momentum balance; "
              "the analytic wall pressure has its (eta_t/h)^2 term. The analytic model is "
              "outside its envelope here (H/d at the caisson base 0.86)."]
    out = RESULTS / "paper_peak_force.md"
    out.write_text("\n".join(lines) + "\n")
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--label", default="after")
    ap.add_argument("--models", default="analytic,sgn,openfoam")
    ap.add_argument("--duration", type=float, default=24.0)
    ap.add_argument("--window", type=float, default=0.02)
    ap.add_argument("--table", action="store_true", help="only merge the JSON files into a table")
    args = ap.parse_args()
    if args.table:
        print(write_table().read_text())
        return 0
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                            text=True).stdout.strip()
    rows = []
    for m in args.models.split(","):
        r = run_model(m, args.duration, args.window)
        r["commit"] = commit
        rows.append(r)
        print(f"{m:9s} net {r['peak_net_force_N_per_m'] / 1e3:8.1f} kN/m at "
              f"{r['peak_net_force_time_s']:6.2f} s, face {r['peak_face_force_N_per_m'] / 1e3:8.1f}"
              f" kN/m, {r['wall_s']:.1f} s wall", flush=True)
    RESULTS.mkdir(parents=True, exist_ok=True)
    out = RESULTS / f"paper_peak_force_{args.label}.json"
    if out.exists():  # the models not run now keep their earlier rows
        done = {r["model"] for r in rows}
        rows += [r for r in json.loads(out.read_text())["runs"] if r["model"] not in done]
    rows.sort(key=lambda r: ["analytic", "sgn", "openfoam"].index(r["model"]))
    out.write_text(json.dumps({"label": args.label, "commit": commit, "scenario": SCENARIO,
                               "machine": platform.platform(), "runs": rows}, indent=1))
    print(f"wrote {out}")
    write_table()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
