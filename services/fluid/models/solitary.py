"""Solitary wave theories: the paper's Eq. 24-26, Grimshaw's third order, the exact SGN wave.

X = x - x_c(t) with the crest at x_c(t) = x_0 + c t. `a` is the wave height h_w above the
still depth `d` (d_w). All functions are vectorised over x.

- "boussinesq": Eq. 24, eta = a sech^2(k X), k = sqrt(3 a / (4 d^3)), c = sqrt(g (d + a));
  velocities of Eq. 25-26 (Lee et al. 1982); the depth-averaged velocity is Eq. 25 averaged
  over 0 <= y <= d.
- "grimshaw": Grimshaw (1971) to third order in e = a/d (as in Fenton 1972):
  eta/d = e s^2 - 3/4 e^2 s^2 q^2 + e^3 (5/8 s^2 q^2 - 101/80 s^4 q^2), s = sech(kX),
  q = tanh(kX), k d = sqrt(3e/4) (1 - 5/8 e + 71/128 e^2), c^2/(g d) = 1 + e - e^2/20 - 3e^3/70.
- "sgn_exact": the exact solitary solution of the Serre-Green-Naghdi equations (Serre 1953),
  eta = a sech^2(k X), k = sqrt(3a / (4 d^2 (d + a))), c = sqrt(g (d + a)).
For steady waves the depth-averaged velocity follows from mass conservation,
u = c eta / (d + eta) (used for "grimshaw" and "sgn_exact").
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

THEORIES = ("boussinesq", "grimshaw", "sgn_exact")


def grimshaw_speed(e: float, depth: float, g: float) -> float:
    """Crest speed of Grimshaw's third-order solitary wave: c^2/(g d) = 1 + e - e^2/20 - 3e^3/70."""
    return math.sqrt(g * depth * (1.0 + e - e**2 / 20.0 - 3.0 * e**3 / 70.0))


@dataclass(frozen=True)
class SolitaryWave:
    """A solitary wave of height `a` on depth `d`, crest at x0 when t = 0, moving to +x."""

    theory: str
    a: float
    d: float
    g: float
    x0: float = 0.0

    def __post_init__(self) -> None:
        if self.theory not in THEORIES:
            raise ValueError(f"unknown solitary wave theory {self.theory!r}; expected {THEORIES}")

    @property
    def e(self) -> float:
        return self.a / self.d

    @property
    def k(self) -> float:
        """Wave number of the sech^2 profile, 1/m."""
        e, d = self.e, self.d
        if self.theory == "boussinesq":
            return math.sqrt(3.0 * self.a / (4.0 * d**3))
        if self.theory == "grimshaw":
            return math.sqrt(0.75 * e) * (1.0 - 5.0 / 8.0 * e + 71.0 / 128.0 * e**2) / d
        return math.sqrt(3.0 * self.a / (4.0 * d**2 * (d + self.a)))

    @property
    def c(self) -> float:
        """Crest speed, m/s."""
        if self.theory == "grimshaw":
            return grimshaw_speed(self.e, self.d, self.g)
        return math.sqrt(self.g * (self.d + self.a))

    @property
    def effective_length(self) -> float:
        """2 pi / k: the wavelength used where a formula needs one (Goda), m."""
        return 2.0 * math.pi / self.k

    def crest(self, t: float) -> float:
        return self.x0 + self.c * t

    def phase(self, x: np.ndarray | float, t: float) -> np.ndarray:
        return np.asarray(x, dtype=float) - self.crest(t)

    def eta(self, x: np.ndarray | float, t: float = 0.0) -> np.ndarray:
        """Surface elevation above still water (Eq. 24 for "boussinesq"), m."""
        kx = self.k * self.phase(x, t)
        s2 = 1.0 / np.cosh(np.clip(kx, -350.0, 350.0)) ** 2
        if self.theory != "grimshaw":
            return self.a * s2
        e = self.e
        q2 = 1.0 - s2
        return self.d * (e * s2 - 0.75 * e**2 * s2 * q2
                         + e**3 * (5.0 / 8.0 * s2 * q2 - 101.0 / 80.0 * s2**2 * q2))

    def _sech_derivs(self, x: np.ndarray | float, t: float) -> tuple[np.ndarray, ...]:
        """eta, eta_X, eta_XX, eta_XXX of a sech^2 profile a sech^2(kX)."""
        k, a = self.k, self.a
        kx = np.clip(k * self.phase(x, t), -350.0, 350.0)
        s2 = 1.0 / np.cosh(kx) ** 2
        th = np.tanh(kx)
        eta = a * s2
        d1 = -2.0 * a * k * s2 * th
        d2 = 2.0 * a * k**2 * s2 * (2.0 - 3.0 * s2)
        d3 = 8.0 * a * k**3 * s2 * th * (3.0 * s2 - 1.0)
        return eta, d1, d2, d3

    def velocity(self, x: np.ndarray | float, y: np.ndarray | float, t: float = 0.0
                 ) -> tuple[np.ndarray, np.ndarray]:
        """Horizontal and vertical velocity at height y above the flat bed (Eq. 25-26)."""
        d, g = self.d, self.g
        y = np.asarray(y, dtype=float)
        if self.theory == "boussinesq":
            eta, d1, d2, d3 = self._sech_derivs(x, t)
            sq = math.sqrt(g * d)
            with np.errstate(divide="ignore", invalid="ignore"):
                uh = sq / d * (eta * (1.0 - eta / (4.0 * d))
                               + d**2 / 3.0 * (1.0 - 1.5 * y**2 / d**2) * d2)
            uv = -y * sq / d * ((1.0 - eta / (2.0 * d)) * d1
                                + d**2 / 3.0 * (1.0 - 0.5 * y**2 / d**2) * d3)
            return uh, uv
        u = self.u_mean(x, t)
        # Vertical velocity linear in depth from continuity: w = -y du/dx.
        dx = 1e-4 * d
        ux = (self.u_mean(np.asarray(x) + dx, t) - self.u_mean(np.asarray(x) - dx, t)) / (2 * dx)
        return u + 0.0 * y, -y * ux

    def mean_velocities(self, x: np.ndarray, t: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """Depth-averaged u and the vertical velocity at mid-depth (y = d/2), in one pass."""
        d, g = self.d, self.g
        if self.theory == "boussinesq":
            eta, d1, d2, d3 = self._sech_derivs(x, t)
            sq = math.sqrt(g * d)
            u = math.sqrt(g / d) * (eta - eta**2 / (4.0 * d) + d**2 / 6.0 * d2)
            w = -0.5 * sq * ((1.0 - eta / (2.0 * d)) * d1 + d**2 / 3.0 * 0.875 * d3)
            return u, w
        u = self.u_mean(x, t)
        dx = 1e-4 * d
        ux = (self.u_mean(np.asarray(x) + dx, t) - self.u_mean(np.asarray(x) - dx, t)) / (2 * dx)
        return u, -0.5 * d * ux

    def u_mean(self, x: np.ndarray | float, t: float = 0.0) -> np.ndarray:
        """Depth-averaged horizontal velocity, m/s."""
        d, g = self.d, self.g
        if self.theory == "boussinesq":
            eta, _d1, d2, _d3 = self._sech_derivs(x, t)
            # Eq. 25 averaged over 0 <= y <= d: the (1 - 3 y^2 / (2 d^2)) factor averages to 1/2.
            return math.sqrt(g / d) * (eta - eta**2 / (4.0 * d) + d**2 / 6.0 * d2)
        eta = self.eta(x, t)
        return self.c * eta / (d + eta)

    def eta_t(self, x: np.ndarray | float, t: float = 0.0) -> np.ndarray:
        """d eta / dt at fixed x (the wave is steady in X = x - c t), m/s."""
        h = 1e-6 * max(self.d, 1.0) / self.c
        return (self.eta(x, t + h) - self.eta(x, t - h)) / (2 * h)


def wave_of(scene, theory: str | None = None) -> SolitaryWave:
    """The scene's incident wave (its wave.theory unless `theory` is given)."""
    w = scene.wave
    th = theory or w.theory
    return SolitaryWave(th, w.height, w.depth, scene.water.gravity, w.crest_x)
