"""Build the committed reference tables with the conformal-mapping solver (`conformal`).

Each row is computed at two resolutions; the fine value is tabulated and the difference to
the coarse one is its numerical-error estimate (columns *_err). Writes CSV with a header that
states the source, the resolution and the command:

    OPENBLAS_NUM_THREADS=1 .venv/bin/python -m services.fluid.references.tables solitary
    OPENBLAS_NUM_THREADS=1 .venv/bin/python -m services.fluid.references.tables wall

(minutes each on an idle core; one BLAS thread, as the products are small).

into tests/data/solitary_wave_fnpf.csv and tests/data/wall_reflection_fnpf.csv.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from services.fluid.references.conformal import Collision, SteadyWave, solve_solitary

DATA = Path(__file__).resolve().parents[3] / "tests" / "data"

SOLITARY_AMPLITUDES = (0.01, 0.02, 0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4, 0.45, 0.5,
                       0.55, 0.6, 0.65, 0.7, 0.75, 0.76, 0.77, 0.78, 0.79, 0.795)
WALL_AMPLITUDES = (0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4, 0.45, 0.5)


def solitary_period(a: float) -> float:
    """Period (in conformal depths) long enough that the tail at the trough is below ~1e-9 a:
    the tail decays like exp(-kappa |x|) with tan(kappa h) / (kappa h) = F^2 ~ 1 + a."""
    kappa = np.sqrt(3.0 * a) * (1.0 - 0.3 * a)  # kappa h, good to a few % for a < 0.8
    return float(max(40.0, 2.0 * 21.0 / kappa))


def solitary_grid(period: float, dxi: float) -> int:
    """Points a period for a grid step of at most dxi (a power of two, at most 4096)."""
    return min(int(2 ** np.ceil(np.log2(period / dxi))), 4096)


def solitary_wave(a: float, dxi: float, period: float | None = None,
                  n: int | None = None, guess: SteadyWave | None = None) -> SteadyWave:
    """The steady solitary wave a/h by continuation from small amplitude at grid step dxi
    (at most 4096 points a period: the long periods of small waves get a coarser step, which
    their smooth, wide crest allows)."""
    period = solitary_period(a) if period is None else period
    n = solitary_grid(period, dxi) if n is None else n
    if guess is not None and guess.n == n and guess.period == period and guess.amplitude < a:
        steps = [*np.arange(guess.amplitude + 0.05, a, 0.05), a]
        w = guess
    else:
        steps = [*np.arange(min(0.05, a), a, 0.05), a]
        w = None
    for aa in steps:
        w = solve_solitary(float(aa), period=period, n=n, guess=w)
    return w


def _solitary_row(a: float, n: int, guess: SteadyWave | None = None):
    w = solitary_wave(a, 0.0, n=n, guess=guess)
    q = w.integrals()
    return {"a_over_h": a, "froude": w.froude, "mass": q["mass"], "impulse": q["impulse"],
            "kinetic": q["kinetic"], "potential": q["potential"],
            "flux_mismatch": abs(w.flux_mismatch)}, w


def build_solitary(out: Path) -> None:
    rows = []
    wf = wc = None
    for a in SOLITARY_AMPLITUDES:
        n = solitary_grid(solitary_period(a), 0.01 if a >= 0.6 else 0.02)
        fine, wf = _solitary_row(a, n, wf)
        coarse, wc = _solitary_row(a, n // 2, wc)
        rows.append((fine, coarse))
        print(f"a/h={a:.3f} F={fine['froude']:.9f} (coarse {coarse['froude']:.9f})", flush=True)
    cols = ("froude", "mass", "impulse", "kinetic", "potential")
    header = [
        "Exact (fully nonlinear, irrotational) solitary wave on a flat bed: Froude number",
        "F = c/sqrt(g h), mass M/h^2, impulse I/(h^2 sqrt(g h)), kinetic and potential energy",
        "E/(rho g h^3) against a/h, h the still-water depth. Computed by",
        "services/fluid/references/conformal.py (conformal mapping, Newton on the Babenko-type",
        "equation, Dutykh & Clamond 2014), period >= 40 h, grid step 0.02 h (0.01 h for",
        "a/h >= 0.6) or 4096 points a period; *_err = |fine - coarse| with half the points.",
        "Command: OPENBLAS_NUM_THREADS=1 .venv/bin/python -m "
        "services.fluid.references.tables solitary",
    ]
    names = ["a_over_h", *[c for col in cols for c in (col, f"{col}_err")], "flux_mismatch"]
    lines = [f"# {h}" for h in header] + [",".join(names)]
    for fine, coarse in rows:
        vals = [fine["a_over_h"]]
        for col in cols:
            vals += [fine[col], abs(fine[col] - coarse[col])]
        vals.append(fine["flux_mismatch"])
        lines.append(",".join(f"{v:.10g}" for v in vals))
    out.write_text("\n".join(lines) + "\n")


def wall_run(a: float, dxi: float, dt: float, period: float | None = None):
    """Reflection of the exact solitary wave a/h at a vertical wall (WallRecord)."""
    period = 0.75 * solitary_period(a) if period is None else period
    w = solitary_wave(a, dxi, period=period)
    return Collision(w).run(dt=dt)


def wall_grid_step(a: float) -> float:
    """Fine grid step of the wall runs: 0.06 h up to a/h = 0.4 (the crest is smooth), 0.03 h
    up to 0.45 and 0.0075 h above (the run-up at the wall grows sharp; at a/h = 0.55 the run
    breaks down even at 0.0075 h: the conformal grid spreads its points over the crest at the
    wall, so the table stops at 0.5)."""
    if a <= 0.4 + 1e-9:
        return 0.06
    return 0.03 if a <= 0.45 + 1e-9 else 0.0075


def wall_time_step(step: float) -> float:
    """RK4 step for a grid step: 0.01 sqrt(h/g), smaller on the finest grids."""
    return min(0.01, step / 3.0)


def _wall_row(a: float, dxi: float, dt: float) -> dict[str, float]:
    r = wall_run(a, dxi, dt)
    maxima = r.force_maxima()
    i_run = int(np.argmax(r.runup))
    i_f = int(np.argmax(r.force))
    t_f = float(r.t_force[i_f])
    return {"a_over_h": a, "froude": r.froude, "runup": r.max_runup, "force": r.max_force,
            "force_momentum": float(np.max(r.force_momentum)),
            "t_runup": float(r.t[i_run]), "t_force": t_f,
            "force_maxima": len(maxima), "energy_drift": r.energy_drift}


def build_wall(out: Path, amplitudes=WALL_AMPLITUDES) -> None:
    header = [
        "Fully nonlinear potential-flow reflection of an exact solitary wave at a vertical",
        "wall (flat bed): maximum run-up R/h (crest at the wall above still water) and peak",
        "excess wall force (F - rho g h^2/2)/(rho g h^2) against a/h; t_* = time of the",
        "maximum after the crest's arrival, in sqrt(h/g); force_maxima = number of local",
        "maxima of the force history. Computed by services/fluid/references/conformal.py",
        "(head-on collision of two equal waves in conformal variables, Li, Hyman & Choi 2004;",
        "wall force from Bernoulli in the fluid, force_momentum from the momentum balance of",
        "the half domain). Fine: grid step 0.06 h (0.03 h for a/h = 0.45, 0.0075 h above), dt",
        "min(0.01, step/3) sqrt(h/g); *_err = |fine - coarse| with twice the step and dt.",
        "Command: OPENBLAS_NUM_THREADS=1 .venv/bin/python -m services.fluid.references.tables wall",
    ]
    names = ["a_over_h", "froude", "runup", "runup_err", "force", "force_err", "force_momentum",
             "t_runup", "t_force", "force_maxima", "energy_drift"]
    lines = [f"# {h}" for h in header] + [",".join(names)]
    out.write_text("\n".join(lines) + "\n")
    for a in amplitudes:
        t0 = time.perf_counter()
        fine_dx = wall_grid_step(a)
        fine_dt = wall_time_step(fine_dx)
        fine = _wall_row(a, fine_dx, fine_dt)
        coarse = _wall_row(a, 2 * fine_dx, 2 * fine_dt)
        vals = [a, fine["froude"], fine["runup"], abs(fine["runup"] - coarse["runup"]),
                fine["force"], abs(fine["force"] - coarse["force"]), fine["force_momentum"],
                fine["t_runup"], fine["t_force"], fine["force_maxima"], fine["energy_drift"]]
        lines.append(",".join(f"{v:.10g}" for v in vals))
        out.write_text("\n".join(lines) + "\n")  # row by row: a long run keeps what it has
        print(f"a/h={a:.2f} R/h={fine['runup']:.6f} F={fine['force']:.6f} "
              f"({time.perf_counter() - t0:.0f} s)", flush=True)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("table", choices=("solitary", "wall"))
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--amplitudes", type=float, nargs="*", default=None)
    args = ap.parse_args(argv)
    if args.table == "solitary":
        build_solitary(args.out or DATA / "solitary_wave_fnpf.csv")
    else:
        build_wall(args.out or DATA / "wall_reflection_fnpf.csv",
                   tuple(args.amplitudes) if args.amplitudes else WALL_AMPLITUDES)


if __name__ == "__main__":
    main()
