"""Gauge pressure at the scene's probe points from a model's wall pressure profile.

Assumptions (the reduced models are 1D in x and end at the caisson's seaward face):
- Seaward face of the caisson (probes of block scene.wall.block with outward normal close to
  (-1, 0)): the model's wall pressure p_wall(y) (hydrostatic under the instantaneous surface
  at the wall plus the model's dynamic / non-hydrostatic correction), 0 where dry.
- Caisson base (normal close to (0, -1)): uplift varying linearly from the seaward-face
  pressure at the front heel to the rear still-water hydrostatic pressure at the back heel
  (a Goda-like trapezoidal uplift; Goda 2000).
- Everywhere else (rear face, crest, armour units behind the caisson, submerged edges): the
  still-water hydrostatic rho g (still_level - y), 0 above still water: the harbour side is
  at rest; it gives the blocks their buoyancy.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from services.scene.model import Scene


class ProbeLayout:
    """Which probes take the wall pressure, the uplift, or the still-water pressure."""

    def __init__(self, scene: Scene) -> None:
        pr = scene.probes
        rho, g, still = scene.water.density, scene.water.gravity, scene.water.still_level
        self.rho_g = rho * g
        self.still = still
        y = pr.points[:, 1] if pr.count else np.zeros(0)
        self.static = rho * g * np.clip(still - y, 0.0, None)
        n = pr.count
        self.face = np.zeros(n, dtype=bool)
        self.base = np.zeros(n, dtype=bool)
        self.wall = scene.wall
        if scene.wall is not None and n:
            own = pr.block == scene.wall.block
            self.face = own & (pr.normals[:, 0] < -0.9)
            self.base = own & (pr.normals[:, 1] < -0.9)
        self.y_face = y[self.face]
        if scene.wall is not None and n:
            xi = (pr.points[self.base, 0] - scene.wall.x) / scene.wall.width
            self.xi = np.clip(xi, 0.0, 1.0)
        else:
            self.xi = np.zeros(0)

    def assemble(self, wall_pressure: Callable[[np.ndarray], np.ndarray]) -> np.ndarray:
        p = self.static.copy()
        if self.wall is None or not (self.face.any() or self.base.any()):
            return p
        ys = np.concatenate([self.y_face, [self.wall.y_base]])
        pw = wall_pressure(ys)
        p[self.face] = pw[:-1]
        if self.base.any():
            front = pw[-1]
            rear = self.rho_g * max(self.still - self.wall.y_base, 0.0)
            p[self.base] = (1.0 - self.xi) * front + self.xi * rear
        return p
