"""Study: where partitioned coupling fails, as a map over mass ratio and coupling window.

Two-way SGN + DDA with a light caisson on a frictionless bed (the case of
tests/test_e2e_paper.py), its density swept so that the structure-to-added-mass ratio
m_s / m_a runs from 0.2 to 3 (m_a = rho h^2 / sqrt(3) for the SGN wall, h = 7 m of water),
for explicit serial coupling and implicit coupling with Aitken, at three windows. A run is
"unstable" when it fails or the caisson is thrown more than 0.5 m in 0.5 s; implicit runs
also report their iterations per window. Reference: Causin, Gerbeau & Nobile (2005): a
staggered scheme is unstable once m_a > m_s, whatever the window.

Prints the map, writes bench/results/stability_map.json and stability_map.png. Never fails
on time. About a minute on one core.

    .venv/bin/python bench/stability_map.py
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import tempfile
from pathlib import Path

from orchestrator.cli import main as cosim

BASE = ["materials.light.young_modulus_Pa=5e10", "materials.light.poisson_ratio=0.3",
        'caisson.material="light"', "caisson.width_m=0.5", "contact.friction_coefficient=0.0",
        'coupling.mode="two-way"', "coupling.duration_s=0.5", "wave.height_m=0.3",
        "wave.crest_x_m=190.0"]
RHO, DEPTH, HEIGHT, WIDTH = 1025.0, 7.0, 13.0, 0.5


def run(density: float, scheme: str, window: float) -> dict:
    sets = [*BASE, f"materials.light.density_kg_m3={density}", f"coupling.window_s={window}",
            "coupling.max_iterations=60"]
    args = ["run", "scenarios/paper-caisson.toml", "--fluid", "sgn", "--no-progress",
            "--coupling", scheme]
    with tempfile.TemporaryDirectory() as tmp:
        args += ["--out", tmp] + [a for s in sets for a in ("--set", s)]
        with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
            code = cosim(args)
        summary = json.loads((Path(tmp) / "summary.json").read_text()) \
            if (Path(tmp) / "summary.json").exists() else {}
    slide = summary.get("caisson", {}).get("max_sliding_m", math.inf)
    its = summary.get("iterations", {})
    return {"density": density, "scheme": scheme, "window_s": window, "exit": code,
            "max_sliding_m": slide, "unstable": code != 0 or not slide < 0.5,
            "iterations_mean": its.get("mean"), "iterations_max": its.get("max")}


def main() -> int:
    m_a = RHO * DEPTH**2 / math.sqrt(3.0)
    ratios = [0.2, 0.5, 1.0, 1.5, 3.0]
    windows = [0.005, 0.01, 0.02]
    rows = []
    for scheme in ("serial", "implicit"):
        for w in windows:
            for r in ratios:
                rho_c = r * m_a / (WIDTH * HEIGHT)
                row = run(rho_c, scheme, w)
                row["mass_ratio"] = r
                rows.append(row)
                its = "" if row["iterations_mean"] is None else \
                    f" its {row['iterations_mean']:.1f}/{row['iterations_max']}"
                print(f"{scheme:<9} window {w:5.3f} s  m_s/m_a {r:4.1f}: "
                      f"{'UNSTABLE' if row['unstable'] else 'stable  '} "
                      f"max sliding {row['max_sliding_m']:.3g} m{its}", flush=True)
    out = Path("bench/results")
    out.mkdir(parents=True, exist_ok=True)
    (out / "stability_map.json").write_text(json.dumps(
        {"added_mass_kg_per_m": m_a, "runs": rows}, indent=1))
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(9, 3.6), sharey=True)
    for ax, scheme in zip(axes, ("serial", "implicit"), strict=True):
        for row in (r for r in rows if r["scheme"] == scheme):
            ax.scatter(row["mass_ratio"], row["window_s"], s=120,
                       c="#c0392b" if row["unstable"] else "#27ae60",
                       marker="x" if row["unstable"] else "o")
        ax.axvline(1.0, color="k", lw=0.8, ls="--")
        ax.set_xscale("log")
        ax.set_xticks(ratios, [f"{r:g}" for r in ratios])
        ax.minorticks_off()
        ax.set_title(f"{scheme} (red x: unstable)")
        ax.set_xlabel("structure mass / added mass")
    axes[0].set_ylabel("coupling window (s)")
    fig.suptitle("two-way SGN + DDA, light caisson: stability of partitioned coupling")
    fig.tight_layout()
    fig.savefig(out / "stability_map.png", dpi=110)
    print(f"wrote {out / 'stability_map.json'} and {out / 'stability_map.png'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
