"""Analytic model: a solitary wave travelling to the wall and reflected by it (screening).

Assumptions:
- The incident wave is the scene's solitary wave (wave.theory: the exact Euler wave by
  default, Eq. 24-26, Grimshaw's third order or the SGN wave), the same one the other models
  start from, travelling at its crest speed over the flat depth d; the mound's shoaling is
  neglected.
- With a wall at x_w the surface is the incident wave plus its mirror image (linear
  superposition, the reflected wave travelling seaward), except at the wall itself, where
  the elevation is the incident one times 2 + e/2 + 3e^2/4 (e = H/d), so that its maximum is
  the weakly nonlinear run-up R/d = 2e + e^2/2 + 3e^3/4 (Su & Mirie 1980). The phase lag of
  the nonlinear reflection is neglected.
- Wall pressure: hydrostatic under the instantaneous wall surface zeta_w(t) plus the dynamic
  correction of the vertical acceleration at the wall: at the wall u = 0 and w = s eta_t / h
  (s height above the bed, h = zeta_w - bed), so the vertical acceleration is
  Dw/Dt = w_t + w w_s = s [(eta_t / h)_t + (eta_t / h)^2] = s eta_tt / h and
  p = rho g (zeta_w - z) + rho G1 (h^2 - s^2) / 2 with G1 = eta_tt / h (below hydrostatic at
  the run-up peak, above it while the run-up accelerates).
- Where the scene makes the impact impulsive (Takahashi's alpha_I > Goda's alpha_2, a high
  mound and wide berm), the wall pressure is at least the still-water hydrostatic plus
  Goda's profile with alpha* = alpha_I (goda.py), scaled in time by the incident wave at
  the wall eta_inc(x_w, t) / H, so its peak is the design pressure.
- Goda's wavelength for a solitary wave: L = 2 pi / k of the sech^2 profile.
- Velocities at gauges: depth-averaged u of the incident minus the reflected wave, and the
  vertical velocity of Eq. 26 at mid-depth.
The state is the time alone: a step costs microseconds.
"""

from __future__ import annotations

import numpy as np

from services.fluid.models.goda import GodaInput, GodaResult, goda_profile, goda_takahashi
from services.fluid.models.solitary import SolitaryWave, wave_of
from services.scene.model import Scene


def goda_input_for(scene: Scene, wave: SolitaryWave) -> GodaInput | None:
    """Goda's geometry from the scene (None without a wall)."""
    if scene.wall is None:
        return None
    still = scene.water.still_level
    wall = scene.wall
    h = wave.d
    h_base = still - wall.y_base
    berm_top = float(scene.bed_level(wall.x - 1e-6))
    d = still - berm_top
    berm = 0.0
    sc = scene.scenario
    if sc.mound is not None:
        berm = sc.mound.seaward_berm_m
    x_b = wall.x - 5.0 * wave.a
    h_b = still - float(scene.bed_level(max(x_b, 0.0)))
    return GodaInput(H=wave.a, L=wave.effective_length, h=h, h_base=h_base, d=d,
                     crest=wall.y_top - still, berm=berm, h_b=h_b)


class AnalyticModel:
    """See the module docstring."""

    name = "analytic"

    def __init__(self, scene: Scene, two_way: bool = False) -> None:
        self.scene = scene
        self.wave = wave_of(scene)
        self.g = scene.water.gravity
        self.rho = scene.water.density
        self.still = scene.water.still_level
        self.t = 0.0
        self.xw = scene.wall.x if scene.wall is not None else None
        e = self.wave.e
        self.wall_factor = 2.0 + e / 2.0 + 0.75 * e**2
        gi = goda_input_for(scene, self.wave)
        self.goda: GodaResult | None = goda_takahashi(gi, self.rho, self.g) if gi else None
        self.goda_input = gi

    def advance(self, t: float, dt: float, wall_dx: float | None = None) -> None:
        self.t = t + dt

    # ---- surface and velocity ---------------------------------------------------------------
    def _inc(self, x, t):
        return self.wave.eta(x, t)

    def eta_at(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        eta = self._inc(x, self.t)
        if self.xw is not None:
            eta = eta + self._inc(2.0 * self.xw - x, self.t)
        return eta

    def velocity_at(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        if self.xw is None:
            u, w = self.wave.mean_velocities(x, self.t)
            return np.column_stack([u, w])
        n = x.shape[0]
        u, w = self.wave.mean_velocities(np.concatenate([x, 2.0 * self.xw - x]), self.t)
        return np.column_stack([u[:n] - u[n:], w[:n] + w[n:]])

    def wall_eta(self, t: float | None = None) -> float:
        if self.xw is None:
            return 0.0
        tt = self.t if t is None else t
        return float(self.wall_factor * self._inc(self.xw, tt))

    # ---- wall pressure -----------------------------------------------------------------------
    def wall_pressure(self, y: np.ndarray) -> np.ndarray:
        y = np.asarray(y, dtype=float)
        if self.xw is None:
            return np.zeros_like(y)
        wall = self.scene.wall
        t = self.t
        tau = 1e-3 / (self.wave.k * self.wave.c)
        e0 = self.wall_eta(t - tau)
        e1 = self.wall_eta(t)
        e2 = self.wall_eta(t + tau)
        bed = wall.y_base
        zw = self.still + e1
        hw = zw - bed
        # G1 = eta_tt / h: the local (eta_t / h)_t and the convective (eta_t / h)^2 of w w_s
        g1 = (e2 - 2.0 * e1 + e0) / tau**2 / hw
        s = np.clip(y - bed, 0.0, None)
        p = self.rho * (self.g * (zw - y) + g1 * (hw**2 - s**2) / 2.0)
        p = np.where(y < zw, p, 0.0)
        if self.goda is not None and self.goda.impulsive:
            shape = float(self._inc(self.xw, t)) / self.wave.a
            gi = self.goda_input
            pg = goda_profile(self.goda, y - self.still, gi.h_base, gi.crest)
            p_imp = self.rho * self.g * np.clip(self.still - y, 0.0, None) + shape * pg
            p = np.maximum(p, p_imp)
        return p

    # ---- state -------------------------------------------------------------------------------
    def get_state(self) -> dict:
        return {"t": self.t}

    def set_state(self, s: dict) -> None:
        """A state from get_state(), checked first (StateError naming the key)."""
        from services.protocol.state import conform

        self.t = conform(s, self.get_state())["t"]
