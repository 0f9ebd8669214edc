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

from services.fluid.models.openfoam.case import CaseGeometry
from services.fluid.models.solitary import SolitaryWave


def start_crest(wave: SolitaryWave, tail: float = 1e-3) -> float:
    """Smallest crest position whose wave has decayed to `tail` of its height at x = 0."""
    return wave.distance_to(tail)


def cell_heights(centres: np.ndarray, g: CaseGeometry) -> np.ndarray:
    """Vertical extent of each cell of the block mesh (uniform spacing per column)."""
    x, y = centres[:, 0], centres[:, 1]
    low = np.interp(np.clip(x, 0.0, g.x_wall), g.bottom[:, 0], g.bottom[:, 1])
    h_low = (g.y_mid - low) / g.ny_low
    h_high = (g.y_top - g.y_mid) / g.ny_high if g.ny_high else h_low
    return np.where(y < g.y_mid, h_low, h_high)


def wave_fields(centres: np.ndarray, heights: np.ndarray | CaseGeometry, wave: SolitaryWave,
                still_level: float) -> tuple[np.ndarray, np.ndarray]:
    """alpha (volume fraction of water) and U (n, 3) at t = 0 for cells with these centres
    (n, 2 or 3) and vertical extents (n,), or the block mesh's CaseGeometry."""
    centres = np.asarray(centres, dtype=float)
    x, y = centres[:, 0], centres[:, 1]
    h = cell_heights(centres, heights) if isinstance(heights, CaseGeometry) else np.asarray(
        heights, dtype=float)
    eta = np.asarray(wave.eta(x, 0.0))
    surface = still_level + eta
    alpha = np.clip((surface - (y - h / 2)) / h, 0.0, 1.0)
    wet = alpha > 0
    bed = still_level - wave.d  # the flat bed the wave theory stands on
    above_bed = np.clip(np.minimum(y, surface) - bed, 0.0, None)
    u = np.zeros((len(x), 3))
    uh, uv = wave.velocity(x[wet], above_bed[wet], 0.0)
    u[wet, 0] = np.nan_to_num(np.asarray(uh))
    u[wet, 1] = np.nan_to_num(np.asarray(uv))
    return alpha, u
