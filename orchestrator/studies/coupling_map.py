"""Study (b): where partitioned coupling fails, as a map over mass ratio and coupling window.

Two-way SGN + DDA with a light caisson on a frictionless bed (the case of
tests/test_e2e_paper.py), its density swept so that the structure-to-added-mass ratio
m_s / m_a runs from 0.2 to 3 (m_a = rho h^2 / sqrt(3) for the SGN wall, h = 7 m of water),
for explicit serial coupling and implicit coupling with Aitken, at three windows. A run is
"unstable" when it fails or the caisson is thrown more than 0.5 m in 0.5 s; implicit runs
also report their iterations per window. Reference: Causin, Gerbeau & Nobile (2005): a
staggered scheme is unstable once m_a > m_s, whatever the window.

Every point is a `cosim run` of the sweep engine (its own folder, reused on a rerun).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

BASE = ["materials.light.young_modulus_Pa=5e10", "materials.light.poisson_ratio=0.3",
        'caisson.material="light"', "caisson.width_m=0.5", "contact.friction_coefficient=0.0",
        'coupling.mode="two-way"', "coupling.duration_s=0.5", "wave.height_m=0.3",
        "wave.crest_x_m=190.0", 'fluid.model="sgn"', "coupling.max_iterations=60"]
RHO, DEPTH, HEIGHT, WIDTH = 1025.0, 7.0, 13.0, 0.5
RATIOS = (0.2, 0.5, 1.0, 1.5, 3.0)
WINDOWS = (0.005, 0.01, 0.02)
SCHEMES = ("serial", "implicit")
THROWN_M = 0.5


def added_mass() -> float:
    """m_a = rho h^2 / sqrt(3), kg/m: the SGN wall's added mass (services/fluid/models/sgn)."""
    return RHO * DEPTH**2 / math.sqrt(3.0)


def density_for(ratio: float) -> float:
    return ratio * added_mass() / (WIDTH * HEIGHT)


@dataclass
class CouplingMap:
    rows: list[dict[str, Any]]
    wall_s: float
    cost: dict[str, Any]

    def to_json(self) -> dict[str, Any]:
        return {"study": "coupling: scheme x mass ratio x window",
                "added_mass_kg_per_m": added_mass(), "unstable_if": f"the run fails or the "
                f"caisson slides more than {THROWN_M} m in 0.5 s", "runs": self.rows,
                "wall_s": self.wall_s, "cost": self.cost}


def run_map(scenario: str | Path, out: Path, pool, ratios=RATIOS, windows=WINDOWS,
            schemes=SCHEMES, progress: bool | None = None) -> CouplingMap:
    from orchestrator.studies.sweep import cost, run_sweep
    from orchestrator.studies.variants import Axis, expand

    dens = {repr(density_for(r)): r for r in ratios}
    axes = [Axis("coupling.scheme", tuple(f'"{s}"' for s in schemes)),
            Axis("coupling.window_s", tuple(repr(float(w)) for w in windows)),
            Axis("materials.light.density_kg_m3", tuple(dens))]
    # the light material must exist before its density is varied
    extra = ["materials.light.density_kg_m3=1000.0", *BASE]
    res = run_sweep(scenario, expand(axes, extra), out, pool, progress=progress,
                    meta={"study": "coupling map"})
    rows = []
    for row in res.rows:
        slide = row.get("caisson.max_sliding_m")
        slide = math.inf if slide is None else float(slide)
        ratio = dens[repr(float(row["materials.light.density_kg_m3"]))]
        rows.append({"scheme": row["coupling.scheme"], "window_s": row["coupling.window_s"],
                     "mass_ratio": ratio, "density": row["materials.light.density_kg_m3"],
                     "status": row["status"], "error": row["error"],
                     "max_sliding_m": slide if math.isfinite(slide) else None,
                     "unstable": row["status"] != "completed" or not slide < THROWN_M,
                     "iterations_mean": row.get("iterations.mean"),
                     "iterations_max": row.get("iterations.max"), "folder": row["folder"]})
    return CouplingMap(rows, res.wall_s, cost(res.rows))


def plot_map(cm: CouplingMap, path: Path, ratios=RATIOS) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(9, 3.6), sharey=True)
    for ax, scheme in zip(axes, SCHEMES, strict=True):
        for row in (r for r in cm.rows if r["scheme"] == scheme):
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
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def print_map(cm: CouplingMap, say) -> None:
    for row in cm.rows:
        its = "" if row["iterations_mean"] is None else \
            f" its {row['iterations_mean']:.1f}/{row['iterations_max']}"
        slide = "-" if row["max_sliding_m"] is None else f"{row['max_sliding_m']:.3g} m"
        say(f"{row['scheme']:<9} window {row['window_s']:5.3f} s  m_s/m_a "
            f"{row['mass_ratio']:4.1f}: {'UNSTABLE' if row['unstable'] else 'stable  '} "
            f"max sliding {slide}{its}")
