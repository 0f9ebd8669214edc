"""Initial fields: the scene's solitary wave written into the flume (alpha.water and U).

The wave is the scenario's wave.theory (services/fluid/models/solitary.py), the same one the
analytic and SGN models start from: alpha from the exact cut of each cell by the surface,
U from the theory's velocity field (the exact Euler field by default, Eq. 25-26 for
"boussinesq") at the cell centre, held at its surface value in a cut cell whose centre is
above the surface. So the mesh holds the wave's mass and momentum to the resolution of the
mesh (tests/test_fluid_waves.py).

Starting the wave inside the tank, instead of through the waveAlpha/waveVelocity inlet,
avoids the v1912 solitary inlet models, which crash at start-up in most starts (SIGFPE or
SIGSEGV: x0 is read through a dangling reference).
"""

from __future__ import annotations

import numpy as np

from services.fluid.models.openfoam.mesh import fraction_below
from services.fluid.models.solitary import SolitaryWave


def start_crest(wave: SolitaryWave, tail: float = 1e-3) -> float:
    """Smallest crest position whose wave has decayed to `tail` of its height at x = 0."""
    return wave.distance_to(tail)


def case_start(wave: SolitaryWave) -> tuple[float, float]:
    """(crest x at OpenFOAM's t = 0, scenario time of that t = 0): the case starts with the
    scenario's crest, or later, once the crest is far enough in that the inflow boundary at
    x = 0 sees still water (start_crest)."""
    x_start = max(wave.x0, start_crest(wave))
    return x_start, (x_start - wave.x0) / wave.c


def wave_fields(centres: np.ndarray, cells: list[np.ndarray], wave: SolitaryWave,
                still_level: float) -> tuple[np.ndarray, np.ndarray]:
    """alpha (volume fraction of water, from the exact cut of each cell polygon by the
    surface, linear across the cell) and U (n, 3) at t = 0: the theory's velocity at the cell
    centre, or at the surface above it in a cut cell, zero in dry cells."""
    centres = np.asarray(centres, dtype=float)
    x, y = centres[:, 0], centres[:, 1]
    alpha = fraction_below(cells, lambda xs: still_level + wave.eta(xs, 0.0))
    surface = still_level + np.asarray(wave.eta(x, 0.0))
    wet = alpha > 0
    bed = still_level - wave.d  # the flat bed the wave theory stands on
    above_bed = np.clip(np.minimum(y, surface) - bed, 0.0, None)
    u = np.zeros((len(x), 3))
    uh, uv = wave.velocity(x[wet], above_bed[wet], 0.0)
    u[wet, 0] = np.nan_to_num(np.asarray(uh))
    u[wet, 1] = np.nan_to_num(np.asarray(uv))
    return alpha, u
