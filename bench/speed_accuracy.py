"""Benchmark: speed against accuracy of every fluid model, on four cases, with the Pareto front.

Each case puts every model at several resolutions against a reference of higher order than
the models it judges; the error is the larger of the run-up and peak-force errors (what the
error budget of validity.py judges), the speed the CPU time of the fluid unit alone (its
process and interFoam's; the machine these ran on is shared, so wall time is noisier; on an
idle core the two agree):

- wall reflection at a/h = 0.2 and 0.4 (bench/envelopes.py's wall case: scenarios/wall-flat
  .toml, 22 depths of travel): reference, the fully nonlinear potential-flow reflection
  (tests/data/wall_reflection_fnpf.csv, computed in this repository by
  services/fluid/references/conformal.py; not re-run here, its table is committed);
- beach run-up at H/d = 0.3 on 1:19.85 (bench/envelopes.py's beach case, a breaking wave):
  reference, Synolakis's (1987) laboratory run-up (services/fluid/references/data.py);
- the paper scene (scenarios/paper-caisson.toml): peak net horizontal force on the caisson
  (seaward face minus rear face, from the probe pressures the DDA receives) over 24 s;
  reference, the finest OpenFOAM run of this benchmark (PAPER_OPENFOAM[-1], run here, on the
  identical problem): no published data exist for this scene.

OpenFOAM's wall and beach points are the ones bench/envelopes.py measured
(bench/results/envelopes.json, with their mesh and commit) unless --rerun-openfoam; its paper
runs are run here unless --reuse-openfoam takes them from the previous docs/results JSON.
Writes docs/results/speed_accuracy.json and docs/results/speed_accuracy.png. Never fails on
time.

    OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/speed_accuracy.py [--reuse-openfoam]
        [--cases wall,beach,paper]
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import envelopes as env

from services.fluid.unit import FluidUnit
from services.scene import load_scene

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "docs" / "results"
COMMAND = "OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/speed_accuracy.py"
SGN_CELLS = (0.2, 0.1, 0.05, 0.025, 0.0125)  # m, h = 1 m
BEACH_SGN_CELLS = (0.1, 0.05, 0.025)
PAPER = "scenarios/paper-caisson.toml"
PAPER_DURATION, PAPER_WINDOW = 24.0, 0.02
PAPER_SGN_CELLS = (1.0, 0.5, 0.25)
# (cell width, cell height) m of the OpenFOAM blockMesh flume; the last is the reference
PAPER_OPENFOAM = ((1.0, 0.5), (0.7, 0.35), (0.5, 0.25))


def _sgn(cell: float) -> env.Config:
    return env.Config("sgn", f"cell {cell:g} m", (f"fluid.cell_size_m={cell}",))


def _row(case: str, cfg: env.Config, point: dict, error: float, source: str) -> dict:
    return {"case": case, "model": cfg.model, "resolution": cfg.resolution,
            "overrides": list(cfg.overrides), "wall_s": point["wall_s"],
            "cpu_s": point.get("cpu_s", point["wall_s"]),
            "cells": point.get("cells", 0), "error": error, "source": source,
            **{k: point[k] for k in ("runup_error", "force_error", "commit", "mesh")
               if k in point}}


def wall_cases(rerun_openfoam: bool) -> list[dict]:
    rows = []
    measured = json.loads(env.RESULTS.read_text())["points"] if env.RESULTS.exists() else []
    cfgs = env.configs()
    for a in (0.2, 0.4):
        case = f"wall a/h = {a:g}"
        for cfg in [cfgs["analytic:default"], *(_sgn(c) for c in SGN_CELLS)]:
            p = env.wall_point(cfg, a)
            rows.append(_row(case, cfg, p, max(abs(p["runup_error"]), abs(p["force_error"])),
                             "run here"))
            _print(rows[-1])
        rows += _openfoam_points(case, "wall", "a_over_h", a, measured, cfgs, rerun_openfoam,
                                 lambda p: max(abs(p["runup_error"]), abs(p["force_error"])))
    return rows


def beach_case(rerun_openfoam: bool) -> list[dict]:
    rows = []
    measured = json.loads(env.RESULTS.read_text())["points"] if env.RESULTS.exists() else []
    cfgs = env.configs()
    hd = 0.3
    case = f"beach H/d = {hd:g}"
    for cfg in (_sgn(c) for c in BEACH_SGN_CELLS):
        p = env.beach_point(cfg, hd)
        rows.append(_row(case, cfg, p, abs(p["runup_error"]), "run here"))
        _print(rows[-1])
    rows += _openfoam_points(case, "beach", "H_over_d", hd, measured, cfgs, rerun_openfoam,
                             lambda p: abs(p["runup_error"]))
    return rows


def _openfoam_points(case, kind, key, x, measured, cfgs, rerun, error_of) -> list[dict]:
    out = []
    for label in ("openfoam:coarse", "openfoam:medium"):
        cfg = cfgs[label]
        if rerun:
            p, src = env.POINT[kind](cfg, x), "run here"
        else:
            found = [p for p in measured if p["config"] == label and p["case"] == kind
                     and abs(p.get(key, -1) - x) < 1e-9 and "failed" not in p]
            if not found:
                print(f"{case}: {label} not in {env.RESULTS.name}: not run")
                continue
            p, src = found[0], f"bench/results/{env.RESULTS.name}"
            if p.get("previous_mesh"):  # not this checkout's mesh: the chart says which
                cfg = replace(cfg, resolution=f"{cfg.resolution}, {p['mesh'].split(',')[0]}")
        if p.get("runup_is_lower_bound"):  # its run-up tongue reached the top of the beach
            cfg = replace(cfg, resolution=f"{cfg.resolution}, error a lower bound")
        out.append(_row(case, cfg, p, error_of(p), src))
        _print(out[-1])
    return out


def paper_run(model: str, overrides: list[str]) -> dict:
    """Peak net horizontal force on the caisson of the paper scene, fluid unit alone."""
    with tempfile.TemporaryDirectory(prefix="speed-accuracy-") as tmp:
        scene = load_scene(ROOT / PAPER, [
            "fluid.proceed_outside_validity=true", f"coupling.duration_s={PAPER_DURATION}",
            f"coupling.window_s={PAPER_WINDOW}", f'output.dir="{tmp}"', *overrides])
        unit = FluidUnit(model)
        t0, c0 = time.perf_counter(), time.process_time()
        unit.setup(scene)
        pr = scene.probes
        fx = -pr.normals[:, 0] * pr.length * (pr.block == scene.wall.block)
        pose = np.zeros((scene.n_blocks, 3))
        n = round(PAPER_DURATION / PAPER_WINDOW)
        force = np.empty(n)
        try:
            for k in range(n):
                force[k] = float(unit.step(k * PAPER_WINDOW, PAPER_WINDOW,
                                           {"pose": pose})["pressure"] @ fx)
        finally:
            cells = int(getattr(unit.impl, "n", 0))
            unit.close()
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        if model == "openfoam":
            case = Path(tmp) / "openfoam-case"
            cells = env._cells_of_case(case)
            cpu += env._log_of_case(case)[1]
    k = int(np.argmax(force))
    return {"peak_force_N_per_m": float(force[k]), "peak_time_s": (k + 1) * PAPER_WINDOW,
            "wall_s": wall, "cpu_s": cpu, "cells": cells}


def paper(reuse_openfoam: bool) -> list[dict]:
    case = "paper scene peak force"
    old = []
    if reuse_openfoam and (OUT / "speed_accuracy.json").exists():
        old = [r for r in json.loads((OUT / "speed_accuracy.json").read_text())["runs"]
               if r["case"] == case and r["model"] == "openfoam"]
    runs = []
    for dx, dy in PAPER_OPENFOAM:
        # the cut-cell mesh: dy at the structure, dx in the far field (the JSON's earlier
        # rows came from the blockMesh flume's uniform dx x dy cells)
        ov = [f"fluid.openfoam_near_cell_m={dy}", f"fluid.openfoam_far_cell_m={dx}"]
        prev = [r for r in old if r["overrides"] == ov]
        if prev:
            runs.append(prev[0])
            continue
        p = paper_run("openfoam", ov)
        runs.append({"case": case, "model": "openfoam", "resolution": f"{dx:g} x {dy:g} m",
                     "overrides": ov, "source": "run here", **env.provenance(), **p})
        print(f"{case}: openfoam {dx} x {dy} m: {p['peak_force_N_per_m'] / 1e3:.0f} kN/m, "
              f"{p['cpu_s']:.0f} s cpu", flush=True)
    runs += [{"case": case, "model": "analytic", "resolution": "default", "overrides": [],
              "source": "run here", **env.provenance(), **paper_run("analytic", [])}]
    for c in PAPER_SGN_CELLS:
        ov = [f"fluid.cell_size_m={c}"]
        runs.append({"case": case, "model": "sgn", "resolution": f"cell {c:g} m",
                     "overrides": ov, "source": "run here", **env.provenance(),
                     **paper_run("sgn", ov)})
    ref = runs[len(PAPER_OPENFOAM) - 1]
    ref["reference"] = True
    f_ref = ref["peak_force_N_per_m"]
    for r in runs:
        r["error"] = abs(r["peak_force_N_per_m"] / f_ref - 1)
        _print(r)
    return runs


def _print(r: dict) -> None:
    tag = "  (reference)" if r.get("reference") else ""
    print(f"{r['case']:<24} {r['model']:<9} {r['resolution']:<38} {r['cpu_s']:9.1f} s cpu "
          f"error {100 * r['error']:7.2f} %{tag}", flush=True)


def pareto(rows: list[dict]) -> list[dict]:
    """The points no other point beats on both wall time and error, by wall time."""
    pts = sorted((r for r in rows if not r.get("reference")), key=lambda r: r["cpu_s"])
    front, best = [], float("inf")
    for r in pts:
        if r["error"] < best:
            front.append(r)
            best = r["error"]
    return front


def chart(rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cases = list(dict.fromkeys(r["case"] for r in rows))
    fig, axes = plt.subplots(2, 2, figsize=(11, 8.5))
    style = {"analytic": ("s", "tab:green"), "sgn": ("o", "tab:blue"),
             "openfoam": ("^", "tab:red")}
    refs = {"wall": "fully nonlinear potential flow", "beach": "Synolakis (1987) laboratory",
            "paper": "finest OpenFOAM run"}
    for ax, case in zip(axes.flat, cases, strict=False):
        sel = [r for r in rows if r["case"] == case]
        for model, (marker, colour) in style.items():
            pts = [r for r in sel if r["model"] == model and not r.get("reference")]
            if pts:
                ax.loglog([r["cpu_s"] for r in pts], [max(r["error"], 1e-4) for r in pts],
                          marker, color=colour, label=model, ms=7, ls="none")
                for r in pts:
                    ax.annotate(r["resolution"].removeprefix("cell "),
                                (r["cpu_s"], max(r["error"], 1e-4)), fontsize=6,
                                textcoords="offset points", xytext=(4, 3), color=colour)
        front = pareto(sel)
        ax.loglog([r["cpu_s"] for r in front], [max(r["error"], 1e-4) for r in front], "--",
                  color="0.4", lw=1, label="Pareto front")
        for r in sel:
            if r.get("reference"):
                ax.axvline(r["cpu_s"], color="tab:red", ls=":", lw=1)
                ax.annotate("reference run", (r["cpu_s"], 0.5), textcoords="offset points",
                            xytext=(-4, 0), rotation=90, ha="right", fontsize=8,
                            xycoords=("data", "axes fraction"))
        ax.axhline(0.05, color="0.6", lw=0.8, ls="-.")
        kind = case.split()[0]
        ax.set_title(f"{case} (vs {refs[kind]})", fontsize=10)
        ax.set_xlabel("CPU time of the fluid unit (s)")
        ax.set_ylabel("relative error")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle("Speed against accuracy (dash-dot: the default 5 % error budget)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rerun-openfoam", action="store_true",
                    help="run OpenFOAM's wall and beach points here instead of taking them "
                    "from bench/results/envelopes.json")
    ap.add_argument("--reuse-openfoam", action="store_true",
                    help="take the paper scene's OpenFOAM runs from the previous "
                    "docs/results/speed_accuracy.json")
    ap.add_argument("--cases", default="wall,beach,paper",
                    help="cases to run (comma-separated); the others are kept from the "
                    "previous docs/results JSON")
    args = ap.parse_args()
    cases = set(args.cases.split(","))
    env.run_unit(env.configs()["sgn:default"], "scenarios/wall-flat.toml", [], 0.2)  # numba
    runs = {"wall": lambda: wall_cases(args.rerun_openfoam),
            "beach": lambda: beach_case(args.rerun_openfoam),
            "paper": lambda: paper(args.reuse_openfoam)}
    previous = []
    if (OUT / "speed_accuracy.json").exists():
        previous = json.loads((OUT / "speed_accuracy.json").read_text())["runs"]
    rows = []
    for name in ("wall", "beach", "paper"):
        if name in cases:
            rows += runs[name]()
        else:
            rows += [r for r in previous if r["case"].split()[0] == name]
    OUT.mkdir(parents=True, exist_ok=True)
    meta = {"command": COMMAND, "written_by": " ".join([COMMAND, *sys.argv[1:]]),
            "date": time.strftime("%Y-%m-%d"),
            "machine": platform.platform(), "python": platform.python_version(),
            **env.provenance(),
            "paper_reference": "openfoam " + " x ".join(f"{v:g}" for v in PAPER_OPENFOAM[-1])
            + " m (the finest OpenFOAM run affordable here)"}
    fronts = {c: [f"{r['model']} {r['resolution']}" for r in pareto(
        [r for r in rows if r["case"] == c])] for c in dict.fromkeys(r["case"] for r in rows)}
    (OUT / "speed_accuracy.json").write_text(json.dumps(
        {"meta": meta, "runs": rows, "pareto": fronts}, indent=1) + "\n")
    chart(rows, OUT / "speed_accuracy.png")
    for case, front in fronts.items():
        print(f"Pareto front, {case}: {', '.join(front)}")
    print(f"wrote {OUT / 'speed_accuracy.json'} and {OUT / 'speed_accuracy.png'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
