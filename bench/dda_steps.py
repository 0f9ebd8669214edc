"""Benchmark of the DDA solid unit: wall time per simulated second for the paper scene, the
whole 30 s paper run with SGN (`cosim run`, as a process: warm, and cold with an empty numba
cache, i.e. what a fresh clone would pay without `make venv`'s warm-up), and time per step
for brick walls on a fixed base and a loose pile. Prints the figures and writes
bench/results/dda_steps.json. Never fails on time. The side-by-side with ntdda on its own
brick wall is bench/dda_vs_ntdda.py.

    .venv/bin/python bench/dda_steps.py [--quick] [--no-cold]
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import platform
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

from services.dda.loads import hydrostatic_pressure
from services.dda.testing import box, model, rotated
from services.dda.unit import DdaUnit
from services.scene import load_scene

ROOT = Path(__file__).resolve().parents[1]


def brick_wall(n: int, per_row: int | None = None, w: float = 1.0, h: float = 0.5):
    """About n bricks in running bond on a fixed base: odd rows start and end with a half
    brick, so every brick is supported under its centroid (as ntdda's brick-wall example)."""
    per_row = per_row or max(2, round(np.sqrt(2.0 * n)))
    polys = []
    row = 0
    while len(polys) < n:
        y0, y1 = row * h, (row + 1) * h
        if row % 2 == 0:
            edges = [c * w for c in range(per_row + 1)]
        else:
            edges = [0.0] + [(c + 0.5) * w for c in range(per_row)] + [per_row * w]
        for a, b in itertools.pairwise(edges):
            if len(polys) == n:
                break
            polys.append(box(a, y0, b, y1))
        row += 1
    base = box(-2.0, -1.0, per_row * w + 2.0, 0.0)
    return [base, *polys], [True] + [False] * len(polys)


def loose_pile(n: int, seed: int = 1):
    """n slightly rotated bricks with gaps, falling into a bin (a pile that settles)."""
    rng = np.random.default_rng(seed)
    per_row = max(2, round(np.sqrt(2.0 * n)))
    polys = []
    for k in range(n):
        r, c = divmod(k, per_row)
        # rows 0.7 m apart: a brick turned by 0.1 rad is 0.6 m tall, so none starts inside
        # another (0.56 m let neighbouring rows overlap by up to 4 cm, which the contact
        # check rightly refuses as a block inside another)
        cx, cy = 0.6 + c * 1.15 + 0.1 * rng.random(), 0.35 + r * 0.7
        brick = rotated(box(-0.5, -0.25, 0.5, 0.25), rng.uniform(-0.1, 0.1))
        polys.append(brick + np.array([cx, cy]))
    width = per_row * 1.15 + 0.6
    top = (n // per_row + 2) * 0.7 + 1.0
    bin_ = [box(-1.0, -1.0, width + 1.0, 0.0), box(-1.0, 0.0, 0.0, top),
            box(width, 0.0, width + 1.0, top)]
    return bin_ + polys, [True] * 3 + [False] * n


def _window(m, steps: int, dt: float) -> dict:
    st = dict(m.stats)
    t0 = time.perf_counter()
    m.advance(steps * dt)
    wall = time.perf_counter() - t0
    sub = m.stats["substeps"] - st["substeps"]
    it = m.stats["iterations"] - st["iterations"]
    return {"ms_per_step": 1e3 * wall / sub, "substeps": sub, "iterations_per_step": it / sub,
            "state_changes_per_step": (m.stats["state_changes"] - st["state_changes"]) / sub}


def time_steps(polys, fixed, steps: int, settle_s: float, dt: float = 1e-3) -> dict:
    """ms per step over the first steps (contacts closing, rattling) and again after
    settle_s of simulated time (at rest for the small piles; the large ones still settle)."""
    m = model(polys, fixed, friction=0.6, dt_max=dt)
    m.advance(5 * dt)  # numba compile, first contacts
    first = _window(m, steps, dt)
    m.advance(max(settle_s - m.t, 0.0))
    rest = _window(m, steps, dt)
    return {"blocks": int(sum(not f for f in fixed)), "dt_s": dt,
            "contacts": int(m.contact_state()["state"].size),
            "first_steps": first, "later_after_s": settle_s, "later": rest}


def paper_scene(duration: float, shape: str) -> dict:
    scene = load_scene(ROOT / "scenarios/paper-caisson.toml", [f"armour.shape={shape}"])
    u = DdaUnit()
    u.setup(scene)
    w = scene.water
    window = 0.01
    n = round(duration / window)
    t = 0.0
    u.step(0.0, window, {})  # numba warm-up
    t0 = time.perf_counter()
    for _ in range(n):
        p = hydrostatic_pressure(u.probe_points(), w.still_level, w.density, w.gravity)
        pose = u.step(t, window, {"pressure": p})["pose"]
        t += window
    wall = time.perf_counter() - t0
    stats = u.model.stats
    mov = ~np.array([b.fixed for b in scene.blocks])
    return {"shape": shape, "simulated_s": duration, "wall_s": wall,
            "wall_per_simulated_s": wall / duration, "dt_s": scene.scenario.dda.time_step_s,
            "substeps": stats["substeps"], "max_displacement_m":
            float(np.abs(pose[mov, :2]).max()), "wall_for_30s_s": 30.0 * wall / duration}


def paper_run(cold: bool, repeats: int) -> dict:
    """`cosim run scenarios/paper-caisson.toml --fluid sgn --set
    fluid.proceed_outside_validity=true` (the reduced paper run, 30 s) as a whole process
    (start-up, set-up and logging included): wall and CPU seconds of each repeat; cold runs
    get an empty numba cache directory (every kernel compiled), warm ones the package's
    cache."""
    walls, cpus = [], []
    for _ in range(repeats):
        with tempfile.TemporaryDirectory(prefix="dda-bench-") as tmp:
            env = dict(os.environ)
            if cold:
                env["NUMBA_CACHE_DIR"] = str(Path(tmp) / "numba-cache")
            cmd = [str(ROOT / ".venv/bin/cosim"), "run", str(ROOT / "scenarios/paper-caisson.toml"),
                   "--fluid", "sgn", "--set", "fluid.proceed_outside_validity=true",
                   "--no-progress", "--out", str(Path(tmp) / "run")]
            r0 = os.times()
            t0 = time.perf_counter()
            proc = subprocess.run(cmd, env=env, capture_output=True, text=True, check=False)
            walls.append(time.perf_counter() - t0)
            r1 = os.times()
            cpus.append((r1.children_user - r0.children_user)
                        + (r1.children_system - r0.children_system))
            if proc.returncode != 0:
                raise RuntimeError(f"cosim run failed: {proc.stderr[-500:]}")
    return {"cold": cold, "wall_s": walls, "cpu_s": cpus, "median_wall_s": float(np.median(walls))}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true", help="shorter runs")
    ap.add_argument("--no-cold", action="store_true", help="skip the cold (compiling) run")
    args = ap.parse_args()
    out: dict = {"machine": platform.processor() or platform.machine(),
                 "python": platform.python_version(), "cpus": os.cpu_count(),
                 "load_average_at_start": os.getloadavg(), "paper_scene": [],
                 "brick_wall": [], "loose_pile": []}
    warm = paper_run(False, 1 if args.quick else 3)
    out["paper_run_sgn_30s_warm"] = warm
    print(f"paper run, SGN + DDA, 30 s (cosim run, whole process): warm "
          f"{warm['median_wall_s']:.2f} s wall (median of {len(warm['wall_s'])}; cpu "
          f"{np.median(warm['cpu_s']):.2f} s)", flush=True)
    if not args.no_cold:
        cold = paper_run(True, 1)
        out["paper_run_sgn_30s_cold"] = cold
        ratio = cold["median_wall_s"] / warm["median_wall_s"]
        print(f"paper run, cold (empty numba cache: every kernel compiled): "
              f"{cold['median_wall_s']:.2f} s wall, {ratio:.1f} x the warm run; `make venv` "
              f"compiles them once, so a fresh clone's first run is the warm one", flush=True)
    dur = 5.0 if args.quick else 30.0
    for shape in ("cube", "tetrapod", "accropod"):
        r = paper_scene(dur, shape)
        out["paper_scene"].append(r)
        print(f"paper scene ({shape:8s}): {r['wall_per_simulated_s']:.3f} s wall per simulated "
              f"s at dt = {r['dt_s']:g} s ({r['wall_for_30s_s']:.1f} s for 30 s)", flush=True)
    for n in (10, 100, 211, 1000, 1621):
        steps = 200 if n <= 211 else (50 if n <= 1000 else 30)
        settle = 2.0 if not args.quick else 0.3
        if args.quick:
            steps = max(10, steps // 4)
        r = time_steps(*brick_wall(n), steps=steps, settle_s=settle)
        out["brick_wall"].append(r)
        a, b = r["first_steps"], r["later"]
        print(f"brick wall N = {r['blocks']:5d}: first steps {a['ms_per_step']:8.3f} ms/step "
              f"({a['iterations_per_step']:.2f} it/step); after {settle:g} s "
              f"{b['ms_per_step']:8.3f} ms/step ({b['iterations_per_step']:.2f} it/step, "
              f"{r['contacts']} contacts)", flush=True)
    for n in (10, 100, 1000):
        steps = 200 if n <= 100 else 50
        settle = 2.0 if not args.quick else 0.3
        if args.quick:
            steps = max(10, steps // 4)
        r = time_steps(*loose_pile(n), steps=steps, settle_s=settle)
        out["loose_pile"].append(r)
        a, b = r["first_steps"], r["later"]
        print(f"loose pile N = {r['blocks']:5d}: falling {a['ms_per_step']:8.3f} ms/step "
              f"({a['iterations_per_step']:.2f} it/step); after {settle:g} s "
              f"{b['ms_per_step']:8.3f} ms/step ({b['iterations_per_step']:.2f} it/step, "
              f"{r['contacts']} contacts)", flush=True)
    out["load_average_at_end"] = os.getloadavg()
    print(f"load average (1 min) at start {out['load_average_at_start'][0]:.2f}, at end "
          f"{out['load_average_at_end'][0]:.2f} on {os.cpu_count()} cores")
    path = ROOT / "bench/results/dda_steps.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=2))
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
