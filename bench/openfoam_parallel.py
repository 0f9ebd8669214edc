"""Benchmark: interFoam on one rank against two (fluid.processes), on the identical case.

    .venv/bin/python bench/openfoam_parallel.py [--cases low-crest,paper] [--repeats 2]

Each case runs as a user types it (`cosim run SCENARIO --fluid openfoam --set
fluid.processes=N`), serial and split in turn, --repeats times, so both see the same machine
load: the command's wall time, interFoam's own CPU (ExecutionTime) and clock time from its
log, the ratio serial / split pair by pair, and the agreement of the two runs (peak caisson
force and overtopped volume). Cases:
- low-crest: scenarios/low-crest.toml, 4 s (its overtopping starts at 3.4 s), ~13,000 cells;
- paper: scenarios/paper-caisson.toml at fluid.resolution = coarse (what `make demo` runs),
  the first 17 s (the crest reaches the caisson at about 16 s), ~24,000 cells.
Speed-up needs free cores: with another job on one of two cores the split run is slower than
the serial one (printed with the load average). Writes bench/results/openfoam_parallel.json.
Never fails on time.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CASES = {
    "low-crest": ("scenarios/low-crest.toml", ["coupling.duration_s=4.0"]),
    "paper": ("scenarios/paper-caisson.toml",
              ["coupling.duration_s=17.0", 'fluid.resolution="coarse"']),
}


def run_once(case: str, processes: int, folder: Path) -> dict:
    scen, sets = CASES[case]
    out = folder / f"{case}-{processes}"
    argv = [sys.executable, "-m", "orchestrator.cli", "run", str(ROOT / scen), "--fluid",
            "openfoam", "--out", str(out), "--no-progress", "--overwrite",
            "--set", f"fluid.processes={processes}"]
    for s in sets:
        argv += ["--set", s]
    t0 = time.perf_counter()
    subprocess.run(argv, cwd=ROOT, check=True, capture_output=True)
    wall = time.perf_counter() - t0
    summary = json.loads((out / "summary.json").read_text())
    log = (out / "openfoam-case" / "log.interFoam").read_text(errors="replace")
    last = re.findall(r"ExecutionTime = ([\d.eE+-]+) s\s+ClockTime = ([\d.eE+-]+) s", log)[-1]
    meta = json.loads((out / "openfoam-case" / "cosim-case.json").read_text())
    return {"wall_s": wall, "interfoam_cpu_s": float(last[0]),
            "interfoam_clock_s": float(last[1]), "cells": meta["cells"],
            "processes": meta.get("processes", 1),
            "peak_force_N_per_m": summary["peak_force"]["horizontal_N_per_m"],
            "overtopped_m3_per_m": (summary.get("overtopping") or {}).get("volume_m3_per_m")}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", default="low-crest,paper")
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--processes", type=int, default=2, help="ranks of the split run")
    ap.add_argument("--out", default=str(ROOT / "bench" / "results" / "openfoam_parallel.json"))
    args = ap.parse_args()
    cases = [c for c in args.cases.split(",") if c]
    unknown = [c for c in cases if c not in CASES]
    if unknown:
        ap.error(f"unknown case(s) {unknown}; expected some of {sorted(CASES)}")
    load0 = os.getloadavg()
    res: dict = {"command": " ".join(sys.argv), "cores": os.cpu_count(),
                 "python": platform.python_version(), "load_average_at_start": load0,
                 "cases": {}}
    with tempfile.TemporaryDirectory() as tmp:
        for case in cases:
            pairs = []
            for _ in range(args.repeats):
                one = run_once(case, 1, Path(tmp))
                split = run_once(case, args.processes, Path(tmp))
                pairs.append((one, split))
                print(f"{case}: serial {one['wall_s']:.1f} s, {args.processes} ranks "
                      f"{split['wall_s']:.1f} s wall", flush=True)
            ratios = [a["wall_s"] / b["wall_s"] for a, b in pairs]
            a, b = pairs[-1]
            agree = {"peak_force_rel": b["peak_force_N_per_m"] / a["peak_force_N_per_m"] - 1}
            if a["overtopped_m3_per_m"]:
                agree["overtopped_rel"] = b["overtopped_m3_per_m"] / a["overtopped_m3_per_m"] - 1
            res["cases"][case] = {"pairs": [{"serial": x, "split": y} for x, y in pairs],
                                  "speedup_each_pair": ratios,
                                  "speedup_median": statistics.median(ratios),
                                  "agreement": agree}
    res["load_average_at_end"] = os.getloadavg()
    print(f"\n{'case':10s} {'cells':>7s} {'serial s':>9s} {'split s':>8s} {'speed-up':>9s} "
          f"{'peak force':>11s} {'overtopped':>11s}")
    for case, r in res["cases"].items():
        p = r["pairs"]
        print(f"{case:10s} {p[0]['serial']['cells']:7d} "
              f"{min(x['serial']['wall_s'] for x in p):9.1f} "
              f"{min(x['split']['wall_s'] for x in p):8.1f} {r['speedup_median']:9.2f} "
              f"{r['agreement']['peak_force_rel']:11.1e} "
              f"{r['agreement'].get('overtopped_rel', float('nan')):11.1e}")
    print(f"split = {args.processes} ranks; speed-up: serial / split wall of the `cosim run` "
          "command, median of the interleaved pairs; agreement: split / serial - 1")
    print(f"load average (1 min) {load0[0]:.2f} at start, "
          f"{res['load_average_at_end'][0]:.2f} at end, {os.cpu_count()} cores")
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(res, indent=2) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
