"""Side by side with ntdda (the open 2D DDA in Shi's lineage, C) on ntdda's own brick wall.

    .venv/bin/python bench/dda_vs_ntdda.py --ntdda PATH/ddarun [--sizes 19,69,211,821]
    .venv/bin/python bench/dda_vs_ntdda.py            # ours only; says no reference was run

The problem is ntdda's brick-wall example (running bond, 1.0 x 0.5 m bricks, odd rows ending
in half bricks, on a fixed 1 m base reaching 1 m past each side), written here in ntdda's
DDAML input format and, block for block, as our DdaModel; the same parameters go to both:
unit mass 2 kg/m3 and unit weight 19.62 N/m3 (g = 9.81), E = 1 MPa, nu = 0.25, plane stress,
no damping, normal penalty 10 E = 1e7 N/m, shear spring 1/2.5 of it, friction 30 degrees, no
cohesion or tension, dt = 1e-3 s fixed, the largest step displacement 0.02 m and the contact
range 0.05 m (ntdda: g2 = 0.02 / w0 with w0 = max(width, height) / 2 of the model, as its
df01 computes, range 2.5 g2 w0), ntdda's open-close thresholds (a contact closes past
2e-6 w0 of penetration, opens past 2e-7 w0 of gap), and every contact that touches at t = 0
starts locked: ntdda's first step of a dynamic analysis closes (locks, for vertex-edge
contacts) every contact within openclose x d0 = 1e-7 m of touching before its first solve
(contact.c, "set initial open-close state"; its log of locks shows all 1,160 contacts of the
211-block wall closed in that solve), which is our Params.lock_initial. ntdda holds its base
by three fixed points (stiff springs); ours is a fixed block. ntdda writes its
measured-point and data files every step, inside its time.

For each wall the two run in turn (ntdda, ours, ntdda, ours, ...), --repeats times (3), on
this machine: time per step (mean over the steps after the first, each program's own clock:
ntdda's per-step marks from its driver, our perf_counter around DdaModel.advance), the ratio
ours / ntdda pair by pair (median of the pairs), open-close iterations per step, and the
agreement of the displacement fields: every brick's centroid displacement (mean of its
vertices, as the driver writes) after the run, ours against ntdda's, as max |difference| over
max |ntdda| and the RMS ratio, raw and with the uniform settlement of ntdda's elastic base
(held by springs) taken off. Prints a table; writes bench/results/dda_vs_ntdda.json.

ntdda is not part of this repository: build it headless from github:doolin/ntdda (commit
4668673) with the driver and two patches described in `build_notes()`.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import os
import platform
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from services.dda.solver import DdaModel, Params  # noqa: E402
from services.dda.testing import box  # noqa: E402

BW, BH = 1.0, 0.5  # brick, m
DENSITY, G, YOUNG, NU = 2.0, 9.81, 1e6, 0.25
PFACTOR = 10.0  # penalty = PFACTOR x E
SHEAR_NORM_RATIO = 2.5
PHI_DEG = 30.0
DT = 1e-3
MAX_DISP = 0.02  # m
OPENCLOSE, OPENCRITERIA = 2e-6, 2e-7  # x w0 (ntdda's s0, f0)
# (nx, ny) of each wall: nx bricks a row, ny rows; blocks = nx ny + ny // 2 + 1 (the base)
WALLS = {19: (4, 4), 69: (8, 8), 211: (10, 20), 821: (20, 40), 1621: (40, 40),
         3241: (40, 80)}
STEPS = {19: 1000, 69: 500, 211: 300, 821: 100, 1621: 50, 3241: 30}


def build_notes() -> str:
    """How the reference was built (run once, outside the repository):

        fetch github:doolin/ntdda at 4668673 into SRC
        cd SRC && patch -p0 < blocks_rand.patch && patch -p0 < analysis_forty.patch
        cmake -S SRC -B build -DCMAKE_BUILD_TYPE=Release -DCMAKE_C_FLAGS=-fcommon
        cmake --build build -j2
        gcc -O2 -std=gnu99 -fcommon -ISRC/include -ISRC/src/platform/stubs \\
            -I/usr/include/libxml2 ddarun.c build/src/libdda.a \\
            -Wl,--wrap=writeReplayFile -lxml2 -lm -o ddarun

    blocks_rand.patch makes ntdda's block cutter work with glibc's rand() range,
    analysis_forty.patch makes its sparse-storage slack overridable (walls above ~3000 blocks
    need -DFORTY=200); ddarun.c is a headless driver that times each step and writes every
    block's final centroid displacement (output/<root>_blocks.txt)."""
    return build_notes.__doc__ or ""


def wall_blocks(nx: int, ny: int) -> list[np.ndarray]:
    """The base and the bricks, as CCW polygons, in rows from the bottom."""
    width = nx * BW
    out = [box(-1.0, -1.0, width + 1.0, 0.0)]
    for j in range(ny):
        y0, y1 = j * BH, (j + 1) * BH
        xs = ([k * BW for k in range(nx + 1)] if j % 2 == 0
              else [0.0] + [0.5 * BW + k * BW for k in range(nx)] + [width])
        out += [box(a, y0, b, y1) for a, b in itertools.pairwise(xs)]
    return out


def w0_of(nx: int, ny: int) -> float:
    """ntdda's domain scale (df01): half the larger side of the model's bounding box."""
    return max(nx * BW + 2.0, ny * BH + 1.0) / 2.0


def write_ntdda_case(folder: Path, nx: int, ny: int, steps: int) -> None:
    """wall.geo (joints of the running bond, base, three fixed points, one measured point)
    and wall.ana (the parameters above) in ntdda's DDAML format."""
    e = 0.01  # joint overshoot so the cutter sees every intersection
    width, height = nx * BW, ny * BH
    joints = [(-1 - e, -1, width + 1 + e, -1), (width + 1, -1 - e, width + 1, e),
              (-1, -1 - e, -1, e), (-1 - e, 0, width + 1 + e, 0),
              (0, -e, 0, height + e), (width, -e, width, height + e)]
    joints += [(-e, j * BH, width + e, j * BH) for j in range(1, ny + 1)]
    for j in range(ny):
        xs = (range(1, nx) if j % 2 == 0 else [0.5 * BW + k * BW for k in range(nx)])
        joints += [(x, j * BH - e, x, (j + 1) * BH + e) for x in xs if 1e-9 < x < width - 1e-9]
    rows = "".join(f'      <Joint type="1"> {a:.6f} {b:.6f} {c:.6f} {d:.6f} </Joint>\n'
                   for a, b, c, d in joints)
    fixed = "".join(f"      <Point> {x:.6f} {y:.6f} </Point>\n"
                    for x, y in ((-0.5, -0.5), (width + 0.5, -0.5), (width / 2, -0.5)))
    (folder / "wall.geo").write_text(
        '<?xml version="1.0" standalone="no"?>\n<!DOCTYPE DDA SYSTEM "geometry.dtd">\n'
        '<Berkeley:DDA xmlns:Berkeley="http://www.tsoft.com/~bdoolin/dda">\n'
        '<Berkeley:Geometry>\n   <Berkeley:Edgenodedist distance="0.01"/>\n   <Jointlist>\n'
        f"{rows}   </Jointlist>\n   <Fixedpointlist>\n{fixed}   </Fixedpointlist>\n"
        "   <Measuredpointlist>\n"
        f"      <Point> {0.25:.6f} {height - 0.25:.6f} </Point>\n   </Measuredpointlist>\n"
        "</Berkeley:Geometry>\n</Berkeley:DDA>\n")
    g2 = MAX_DISP / w0_of(nx, ny)
    (folder / "wall.ana").write_text(f"""<?xml version="1.0" standalone="no"?>
<!DOCTYPE DDA SYSTEM "analysis.dtd">
<Berkeley:DDA xmlns:Berkeley="http://www.tsoft.com/~bdoolin/dda">
<!-- brick wall, benchmark -->
<Analysis type="dynamic">
  <Analysistype type="dynamic"/>
  <Rotation type="linear"/>
  <Gravity flag="no">none</Gravity>
  <Autotimestep flag="no"/>
  <Autopenalty flag="no" pfactor="{PFACTOR:g}"/>
  <Planestrain flag="no"/>
  <Numtimesteps timesteps="{steps}"/>
  <Maxtimestep maxtimestep="{DT:g}"/>
  <OCLimit maxopenclose="8"/>
  <Maxdisplacement maxdisplacement="{g2:.9g}"/>
  <Saveinterval step="1"/>
  <AConstants>
      <Openclose value="{OPENCLOSE:.9f}"/>
      <Opencriteria value="{OPENCRITERIA:.9f}"/>
      <NormSpringPen value="0.0004"/>
      <AngleOverlap value="3.0"/>
      <ShearNormRatio value="{SHEAR_NORM_RATIO:g}"/>
  </AConstants>
  <Blockmaterial type="1">
    <Unitmass> {DENSITY:.6f} </Unitmass>
    <Unitweight> {DENSITY * G:.6f} </Unitweight>
    <Youngsmod> {YOUNG:.6f} </Youngsmod>
    <Poissonratio> {NU:.4f} </Poissonratio>
    <Damping>0.0</Damping>
    <Istress> 0.0 0.0 0.0 </Istress>
    <Ivelocity> 0.0 0.0 0.0 </Ivelocity>
    <Istrain> 0.0 0.0 0.0 </Istrain>
  </Blockmaterial>
  <Jointproperties type="1">
    <Friction> {PHI_DEG:g} </Friction>
    <Cohesion> 0.00 </Cohesion>
    <Tensile> 0.00 </Tensile>
  </Jointproperties>
</Analysis>
</Berkeley:DDA>
""")


def run_ntdda(exe: str, folder: Path, timeout: float) -> dict:
    """One ntdda run: per-step times from its driver and the block displacements."""
    t0 = time.perf_counter()
    proc = subprocess.run([exe, "wall.geo", "wall.ana", "wall"], cwd=folder,
                          capture_output=True, text=True, timeout=timeout, check=False)
    wall = time.perf_counter() - t0
    out = proc.stdout
    step = re.search(r"STEPTIME first_step_ms=(\S+) later_mean_ms=(\S+) later_median_ms=(\S+)",
                     out)
    res = re.search(r"RESULT blocks=(\d+) steps=(\d+)", out)
    if proc.returncode != 0 or step is None or res is None:
        raise RuntimeError(f"ntdda failed (exit {proc.returncode}): {proc.stderr[-400:]}")
    iters = _ntdda_iterations(folder)
    rows = np.loadtxt(folder / "output/wall_blocks.txt", comments="#")
    return {"blocks": int(res.group(1)), "steps": int(res.group(2)),
            "first_step_ms": float(step.group(1)), "ms_per_step": float(step.group(2)),
            "median_ms_per_step": float(step.group(3)), "process_wall_s": wall,
            "iterations_per_step": iters, "centroids": rows[:, 1:3], "disp": rows[:, 5:7]}


def _ntdda_iterations(folder: Path) -> float | None:
    """Open-close iterations per step (mean over steps after the first) from the OC_count
    column of ntdda's run log (output/wall_data.m: step, spring, dt, OC_count, ...)."""
    path = folder / "output/wall_data.m"
    if not path.is_file():
        return None
    m = re.search(r"runtime = \[(.*?)\]", path.read_text(errors="replace"), re.DOTALL)
    if not m:
        return None
    rows = np.array([[float(v) for v in line.split()] for line in m.group(1).splitlines()
                     if line.strip() and not line.strip().startswith("%")])
    steps = rows[rows[:, 0] >= 2]
    return float(steps[:, 3].mean()) if steps.size else None


def our_model(nx: int, ny: int, reiterate: bool = False,
              n_direct: int | None = None) -> DdaModel:
    polys = wall_blocks(nx, ny)
    n = len(polys)
    w0 = w0_of(nx, ny)
    size = 0.5 * BW  # the half bricks: our step and range limits are ratios of it
    params = Params(
        penalty=PFACTOR * YOUNG, shear_ratio=1.0 / SHEAR_NORM_RATIO,
        friction=math.tan(math.radians(PHI_DEG)), dt_max=DT, dt_min=1e-7,
        max_disp_ratio=MAX_DISP / size, range_ratio=2.5 * MAX_DISP / size, max_iterations=8,
        tol_ratio=OPENCLOSE * w0 / size, plane="stress", lock_initial=True,
        reiterate_shear=reiterate, **({} if n_direct is None else {"n_direct": n_direct}))
    return DdaModel(polys, [True] + [False] * (n - 1), np.full(n, DENSITY), np.full(n, YOUNG),
                    np.full(n, NU), params, gravity=G)


def run_ours(nx: int, ny: int, steps: int, n_direct: int | None = None) -> dict:
    """Our solver on the same wall: the first step timed apart (as ntdda's), then the rest."""
    m = our_model(nx, ny, n_direct=n_direct)
    c0 = np.array([v.mean(axis=0) for v in m.vertices()])
    t0 = time.perf_counter()
    m.advance(DT)
    t1 = time.perf_counter()
    s1 = dict(m.stats)
    m.advance((steps - 1) * DT)
    t2 = time.perf_counter()
    c1 = np.array([v.mean(axis=0) for v in m.vertices()])
    sub = m.stats["substeps"] - s1["substeps"]
    return {"blocks": m.nb, "steps": steps, "first_step_ms": 1e3 * (t1 - t0),
            "ms_per_step": 1e3 * (t2 - t1) / (steps - 1), "substeps": m.stats["substeps"],
            "iterations_per_step": (m.stats["iterations"] - s1["iterations"]) / sub,
            "cuts": m.stats["cuts"], "centroids": c0, "disp": c1 - c0}


def agreement(ours: dict, ref: dict) -> dict:
    """Block by block (matched by initial centroid): max |d_ours - d_ntdda| over max |d_ntdda|
    and the RMS of the difference over the RMS of ntdda's field; and the same after taking
    off the uniform vertical shift of the bottom row (mean dy difference of the bricks on the
    base): ntdda's base is an elastic block (E = 1 MPa) on three fixed-point springs, which
    settles under the wall and carries every brick down with it; ours is a fixed block."""
    order = []
    for c in ref["centroids"]:
        k = int(np.argmin(np.hypot(*(ours["centroids"] - c).T)))
        if np.hypot(*(ours["centroids"][k] - c)) > 1e-6:
            raise RuntimeError(f"no block of ours at ntdda's centroid {c}")
        order.append(k)
    d_ours = ours["disp"][order]
    d_ref = ref["disp"]
    bricks = ref["centroids"][:, 1] > 0.0
    bottom = bricks & (ref["centroids"][:, 1] < BH)
    shift = float(np.mean(d_ref[bottom, 1] - d_ours[bottom, 1]))
    out = {"base_shift_m": shift}
    for tag, dr in (("", d_ref), ("_base_shift_removed", d_ref - np.array([0.0, shift]))):
        diff = (d_ours - dr)[bricks]
        scale = float(np.abs(dr[bricks]).max())
        out[f"max_abs_diff_m{tag}"] = float(np.abs(diff).max())
        out[f"max_diff_over_max{tag}"] = float(np.abs(diff).max() / scale) if scale else math.nan
        out[f"rms_ratio{tag}"] = (float(np.sqrt((diff ** 2).mean() / (dr[bricks] ** 2).mean()))
                                  if scale else math.nan)
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--ntdda", help="path to ntdda's headless driver (ddarun)")
    ap.add_argument("--sizes", default="19,69,211,821,1621,3241",
                    help=f"walls by block count, of {sorted(WALLS)}")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--steps-scale", type=float, default=1.0, help="scale the step counts")
    ap.add_argument("--n-direct", type=int, default=None,
                    help="override Params.n_direct (blocks up to which the profile LU is used)")
    ap.add_argument("--out", default=str(ROOT / "bench/results/dda_vs_ntdda.json"))
    args = ap.parse_args()
    printed: list[str] = []

    def say(text: str) -> None:
        print(text, flush=True)
        printed.append(text)

    sizes = [int(s) for s in args.sizes.split(",")]
    bad = [s for s in sizes if s not in WALLS]
    if bad:
        ap.error(f"--sizes: {bad} not among {sorted(WALLS)}")
    exe = None
    commit = None
    if args.ntdda:
        exe = str(Path(args.ntdda).resolve())
        if not os.access(exe, os.X_OK):
            ap.error(f"--ntdda {args.ntdda}: not an executable")
        commit = os.environ.get("NTDDA_COMMIT", "4668673 (github:doolin/ntdda)")
    run_ours(4, 4, 3)  # compile / load the numba cache before timing
    report: dict = {"machine": platform.machine(), "python": platform.python_version(),
                    "cpus": os.cpu_count(), "load_average_at_start": os.getloadavg(),
                    "ntdda": {"driver": exe, "commit": commit} if exe else None,
                    "parameters": {"density": DENSITY, "g": G, "E": YOUNG, "nu": NU,
                                   "penalty": PFACTOR * YOUNG, "shear_penalty": PFACTOR * YOUNG
                                   / SHEAR_NORM_RATIO, "friction_deg": PHI_DEG, "dt": DT,
                                   "max_step_displacement_m": MAX_DISP,
                                   "contact_range_m": 2.5 * MAX_DISP,
                                   "openclose_x_w0": OPENCLOSE, "opencriteria_x_w0":
                                   OPENCRITERIA, "plane": "stress"},
                    "walls": []}
    if exe is None:
        say("no reference run: ntdda was not given (--ntdda PATH); our figures only")
    say(f"{'blocks':>6} {'steps':>5} {'ours ms/step':>13} {'ntdda ms/step':>14} "
          f"{'ours/ntdda':>10} {'it/step ours':>12} {'it/step ntdda':>13} {'disp RMS diff':>13} "
          f"{'(base shift off)':>16}")
    for n in sizes:
        nx, ny = WALLS[n]
        steps = max(5, round(STEPS[n] * args.steps_scale))
        ours_runs, ref_runs, ratios = [], [], []
        with tempfile.TemporaryDirectory(prefix="ntdda-wall-") as tmp:
            folder = Path(tmp)
            if exe:
                write_ntdda_case(folder, nx, ny, steps)
            ref_error = None
            for _ in range(args.repeats):
                if exe and ref_error is None:
                    try:
                        ref = run_ntdda(exe, folder, timeout=3600)
                        ref_runs.append(ref)
                    except RuntimeError as exc:  # e.g. a build without -DFORTY=200 at 3241
                        ref_error = str(exc)
                ours = run_ours(nx, ny, steps, args.n_direct)
                ours_runs.append(ours)
                if exe and ref_error is None:
                    ratios.append(ours["ms_per_step"] / ref["ms_per_step"])
        o = ours_runs[-1]
        row = {"blocks": o["blocks"], "nx": nx, "ny": ny, "steps": steps,
               "ours_ms_per_step": [r["ms_per_step"] for r in ours_runs],
               "ours_first_step_ms": [r["first_step_ms"] for r in ours_runs],
               "ours_iterations_per_step": o["iterations_per_step"], "ours_cuts": o["cuts"]}
        line = (f"{o['blocks']:6d} {steps:5d} "
                f"{statistics.median(row['ours_ms_per_step']):13.4f} ")
        if exe and ref_error is not None:
            row["ntdda_error"] = ref_error
            line += f"{'ntdda failed: ' + ref_error[:60]:>14}"
        elif exe:
            r = ref_runs[-1]
            row.update({
                "ntdda_blocks": r["blocks"],
                "ntdda_ms_per_step": [x["ms_per_step"] for x in ref_runs],
                "ntdda_median_ms_per_step": [x["median_ms_per_step"] for x in ref_runs],
                "ntdda_first_step_ms": [x["first_step_ms"] for x in ref_runs],
                "ntdda_iterations_per_step": r["iterations_per_step"],
                "ratio_ours_over_ntdda": ratios,
                "ratio_median": statistics.median(ratios),
                "agreement": agreement(o, r)})
            it_ref = r["iterations_per_step"]
            line += (f"{statistics.median(row['ntdda_ms_per_step']):14.4f} "
                     f"{row['ratio_median']:10.2f} {o['iterations_per_step']:12.2f} "
                     f"{(f'{it_ref:.2f}' if it_ref is not None else 'n/a'):>13} "
                     f"{row['agreement']['rms_ratio']:13.3g} "
                     f"{row['agreement']['rms_ratio_base_shift_removed']:16.3g}")
        else:
            line += (f"{'-':>14} {'-':>10} {o['iterations_per_step']:12.2f} {'-':>13} {'-':>13} "
                     f"{'-':>16}")
        say(line)
        report["walls"].append(row)
    report["load_average_at_end"] = os.getloadavg()
    compared = [w for w in report["walls"] if "ntdda_ms_per_step" in w]
    if exe and len(compared) > 1:
        b = np.array([w["blocks"] for w in compared], float)
        big = b >= 800  # the large models, where the growth is no longer a fixed cost's
        for who in ("ours", "ntdda"):
            t = np.array([statistics.median(w[f"{who}_ms_per_step"]) for w in compared])
            report[f"{who}_growth_exponent"] = float(np.polyfit(np.log(b), np.log(t), 1)[0])
            if big.sum() > 1:
                report[f"{who}_growth_exponent_from_800"] = float(
                    np.polyfit(np.log(b[big]), np.log(t[big]), 1)[0])
        say(f"growth of the time per step with N, fit over every size: ours "
            f"N^{report['ours_growth_exponent']:.2f}, "
            f"ntdda N^{report['ntdda_growth_exponent']:.2f}")
        if big.sum() > 1:
            say(f"  over the sizes from 800 blocks: ours "
                f"N^{report['ours_growth_exponent_from_800']:.2f}, ntdda "
                f"N^{report['ntdda_growth_exponent_from_800']:.2f}")
    say("ratios: ours / ntdda per step, median of the interleaved pairs; disp RMS diff: RMS "
          "of (ours - ntdda) over RMS of ntdda's brick displacements, then with the uniform "
          "settlement of ntdda's elastic, spring-held base taken off")
    say(f"load average (1 min) {report['load_average_at_start'][0]:.2f} at start, "
          f"{report['load_average_at_end'][0]:.2f} at end, {os.cpu_count()} cores")
    path = Path(args.out)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(report, indent=2))
    path.with_suffix(".txt").write_text("\n".join(printed) + "\n")
    print(f"wrote {path} and {path.with_suffix('.txt').name}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
