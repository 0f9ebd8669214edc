"""Initial fields: the solitary wave written into the flume (alpha.water and U).

Starting the wave inside the tank, instead of through the waveAlpha/waveVelocity inlet,
avoids the v1912 solitary inlet models that crash at start-up in most starts (FACTS.md).
"""

from __future__ import annotations

import math

import numpy as np

from services.fluid.models.openfoam.case import CaseGeometry
from services.fluid.models.solitary import SolitaryWave


def start_crest(wave: SolitaryWave, tail: float = 1e-3) -> float:
    """Smallest crest position whose wave has decayed to `tail` of its height at x = 0."""
    return math.acosh(1.0 / math.sqrt(tail)) / wave.k


def cell_heights(centres: np.ndarray, g: CaseGeometry) -> np.ndarray:
    """Vertical extent of each cell of the block mesh (uniform spacing per column)."""
    x, y = centres[:, 0], centres[:, 1]
    low = np.interp(np.clip(x, 0.0, g.x_wall), g.bottom[:, 0], g.bottom[:, 1])
    h_low = (g.y_mid - low) / g.ny_low
    h_high = (g.y_top - g.y_mid) / g.ny_high if g.ny_high else h_low
    return np.where(y < g.y_mid, h_low, h_high)


def wave_fields(centres: np.ndarray, g: CaseGeometry, wave: SolitaryWave, still_level: float
                ) -> tuple[np.ndarray, np.ndarray]:
    """alpha (volume fraction of water, from the exact cut of each cell by the surface) and
    U (Eq. 25-26 below the surface, zero above) at t = 0."""
    x, y = centres[:, 0], centres[:, 1]
    h = cell_heights(centres, g)
    surface = still_level + wave.eta(x, 0.0)
    alpha = np.clip((surface - (y - h / 2)) / h, 0.0, 1.0)
    uh, uv = wave.velocity(x, np.clip(y, 0.0, None), 0.0)
    wet = alpha > 0
    u = np.zeros((len(x), 3))
    u[wet, 0] = np.nan_to_num(np.asarray(uh)[wet])
    u[wet, 1] = np.nan_to_num(np.asarray(uv)[wet])
    return alpha, u
