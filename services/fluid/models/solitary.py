"""Solitary wave theories, one incident wave for every fluid model (scenario key wave.theory).

X = x - x_c(t) with the crest at x_c(t) = x_0 + c t. `a` is the wave height h_w above the
still depth `d` (d_w); y is measured up from the flat bed (0 <= y <= d + eta). All functions
are vectorised over x.

- "euler" (default): the exact solitary wave of the Euler equations (steady, irrotational),
  computed in-repo by the method of Dutykh & Clamond (2014, "Efficient computation of steady
  solitary gravity waves", Wave Motion 51, 86-99): the fluid domain is the conformal image of
  the strip -d < beta < 0, the surface elevation solves Babenko's equation
  (F^2 C - 1) eta = C(eta^2)/2 + eta C(eta) (C the operator of symbol k coth(k d), lengths
  over d, F = c / sqrt(g d)) by Petviashvili's iterations on a Fourier grid, and the velocity
  in the bulk is u - i v = c (1 - 1 / z_zeta) on the image of each level beta. Accurate to
  about 1e-12 in eta / d for a/d <= 0.7 (residual of the surface Bernoulli condition, tested).
- "boussinesq": the paper's Eq. 24-26, eta = a sech^2(k X), k = sqrt(3 a / (4 d^3)),
  c = sqrt(g (d + a)); velocities of Eq. 25-26 (Lee et al. 1982). Not a steady wave of any of
  the models: its depth-integrated flux differs from c eta (18% above it at the crest for
  a/d = 0.6), so it reshapes as it travels.
- "grimshaw": Grimshaw (1971) to third order in e = a/d (as in Fenton 1972):
  eta/d = e s^2 - 3/4 e^2 s^2 q^2 + e^3 (5/8 s^2 q^2 - 101/80 s^4 q^2), s = sech(kX),
  q = tanh(kX), k d = sqrt(3e/4) (1 - 5/8 e + 71/128 e^2), c^2/(g d) = 1 + e - e^2/20 - 3e^3/70.
- "sgn_exact": the exact solitary solution of the Serre-Green-Naghdi equations (Serre 1953),
  eta = a sech^2(k X), k = sqrt(3a / (4 d^2 (d + a))), c = sqrt(g (d + a)).

Flux: Q = integral of the horizontal velocity over the water column. For a steady wave mass
conservation in the wave's frame gives Q = c eta exactly ("euler", "grimshaw", "sgn_exact");
for Eq. 25 it is the integral of U_h from the bed to the surface. Every model starts from
these: SGN from (eta, Q), OpenFOAM from eta and the velocity field, the analytic model from
eta; so they hold the same mass (integral of eta) and momentum (integral of Q) and move at the
same crest speed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property, lru_cache
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from services.scene.model import Scene

THEORIES = ("euler", "boussinesq", "grimshaw", "sgn_exact")


def grimshaw_speed(e: float, depth: float, g: float) -> float:
    """Crest speed of Grimshaw's third-order solitary wave: c^2/(g d) = 1 + e - e^2/20 - 3e^3/70."""
    return math.sqrt(g * depth * (1.0 + e - e**2 / 20.0 - 3.0 * e**3 / 70.0))


@dataclass(frozen=True)
class EulerProfile:
    """The exact solitary wave of amplitude e = a/d in units d = g = 1 (crest at x = 0).

    froude: c / sqrt(g d); kappa: decay rate of the tails, eta ~ exp(-kappa |x|);
    x, eta: the surface; levels: (x, y, u, v) on the images of conformal levels
    beta = 0 .. -1 (rows; row 0 is the surface, the last row the bed), u, v in the frame where
    the water is at rest far from the wave; residual: largest |Bernoulli residual| at the
    surface (a check of the solution)."""

    e: float
    froude: float
    kappa: float
    mass: float
    x: np.ndarray
    eta: np.ndarray
    lx: np.ndarray
    ly: np.ndarray
    lu: np.ndarray
    lv: np.ndarray
    residual: float


def _decay_rate(f2: float) -> float:
    """kappa of the linear tails: sin(kappa) / kappa = F^2 cos(kappa)."""
    from scipy.optimize import brentq  # scipy is slow to import: only when a wave needs it

    return brentq(lambda s: math.sin(s) / s - f2 * math.cos(s), 1e-9, 1.5)


@lru_cache(maxsize=64)
def euler_profile(e: float, levels: int = 33) -> EulerProfile:
    """Solve Babenko's equation for the solitary wave of height e (Dutykh & Clamond 2014)."""
    if not 0.0 < e <= 0.79:
        raise ValueError(f"exact solitary wave: a/d = {e} outside (0, 0.79]")
    f2 = 1.0 + e - e**2 / 20.0 - 3.0 * e**3 / 70.0  # Grimshaw's speed as the first guess
    kappa = _decay_rate(f2)
    n = 4096 if e <= 0.6 else (8192 if e <= 0.7 else 16384)
    half = 17.0 * math.log(10.0) / kappa  # the tails decay to 1e-17 of the crest
    dxi = 2.0 * half / n
    xi = (np.arange(n) - n // 2) * dxi
    k = 2.0 * np.pi * np.fft.rfftfreq(n, dxi)
    sym = np.ones_like(k)
    sym[1:] = k[1:] / np.tanh(k[1:])
    weight = np.full(k.shape, 2.0)  # rfft inner products count the conjugate modes twice
    weight[0] = weight[-1] = 1.0

    def c_op(f: np.ndarray) -> np.ndarray:
        return np.fft.irfft(sym * np.fft.rfft(f), n)

    eta = e / np.cosh(0.5 * kappa * xi) ** 2  # KdV shape with the tail decay rate
    for _ in range(5000):
        ce = c_op(eta)
        # F^2 = 1 + 3 (potential energy) / mass, an exact identity of solitary waves
        f2 = 1.0 + 3.0 * (0.5 * np.sum((1.0 + ce) * eta**2)) / np.sum(eta * (1.0 + ce))
        lin = f2 * sym - 1.0
        eh = np.fft.rfft(eta)
        nl = 0.5 * sym * np.fft.rfft(eta**2) + np.fft.rfft(eta * ce)
        s = np.sum(weight * np.real(np.conj(eh) * lin * eh)) / np.sum(
            weight * np.real(np.conj(eh) * nl))
        new = np.fft.irfft(s**2 * nl / lin, n)  # Petviashvili: stabilising factor S^2
        new *= e / new.max()
        change = float(np.abs(new - eta).max())
        eta = new
        if change < 1e-14:
            break
    else:
        raise RuntimeError(f"exact solitary wave a/d = {e}: Petviashvili did not converge")
    eh = np.fft.rfft(eta)
    ce = np.fft.irfft(sym * eh, n)
    ex = np.fft.irfft(1j * k * eh, n)
    froude = math.sqrt(f2)
    residual = float(np.abs((f2 - 2.0 * eta) * ((1.0 + ce) ** 2 + ex**2) - f2).max())
    # The conformal map z(xi + i beta) = xi + i beta + X + i Y, Y = eta at beta = 0 and 0 at
    # the bed beta = -1; the mean of eta is the k = 0 mode (a uniform stretch).
    mean = float(eta.mean())
    kk = k[1:]
    em2 = np.exp(-2.0 * kk)
    lx, ly, lu, lv = (np.empty((levels, n)) for _ in range(4))
    for j, beta in enumerate(np.linspace(0.0, -1.0, levels)):
        damp = np.exp(kk * beta) / (1.0 - em2)
        sh = damp * (1.0 - np.exp(-2.0 * kk * (beta + 1.0)))  # sinh(k(b+1)) / sinh(k)
        ch = damp * (1.0 + np.exp(-2.0 * kk * (beta + 1.0)))  # cosh(k(b+1)) / sinh(k)
        yh = np.concatenate([[0.0], eh[1:] * sh])
        xh = np.concatenate([[0.0], -1j * eh[1:] * ch])
        y = beta + mean * (beta + 1.0) + np.fft.irfft(yh, n)
        x = (1.0 + mean) * xi + np.fft.irfft(xh, n)
        zx = (1.0 + mean) + np.fft.irfft(1j * np.concatenate([[0.0], kk]) * xh, n) + 1j * (
            np.fft.irfft(1j * np.concatenate([[0.0], kk]) * yh, n))
        w = froude * (1.0 - 1.0 / zx)  # u - i v, water at rest far away
        lx[j], ly[j], lu[j], lv[j] = x, y, w.real, -w.imag
    mass = float(dxi * np.sum(eta * (1.0 + ce)))
    return EulerProfile(e, froude, kappa, mass, lx[0].copy(), eta, lx, ly, lu, lv, residual)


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

    @cached_property
    def _exact(self) -> EulerProfile:
        return euler_profile(round(self.e, 12))

    @cached_property
    def _spline(self):
        """Cubic spline of the exact wave's surface, eta(X) in metres."""
        from scipy.interpolate import CubicSpline

        p = self._exact
        return CubicSpline(p.x * self.d, p.eta * self.d)

    @property
    def k(self) -> float:
        """Wave number of the sech^2 profile, 1/m ("euler": of the sech^2 wave of the same
        height and mass, 2 a / mass)."""
        e, d = self.e, self.d
        if self.theory == "boussinesq":
            return math.sqrt(3.0 * self.a / (4.0 * d**3))
        if self.theory == "grimshaw":
            return math.sqrt(0.75 * e) * (1.0 - 5.0 / 8.0 * e + 71.0 / 128.0 * e**2) / d
        if self.theory == "euler":
            return 2.0 * e / (self._exact.mass * d)
        return math.sqrt(3.0 * self.a / (4.0 * d**2 * (d + self.a)))

    def distance_to(self, fraction: float) -> float:
        """Distance from the crest at which eta has fallen to `fraction` of the height, m."""
        if self.theory != "euler":
            if self.theory == "grimshaw":  # its tail: a s^2 (1 - 3e/4 + 5e^2/8), s -> 0
                e = self.e
                fraction = fraction / (1.0 - 0.75 * e + 0.625 * e**2)
            return math.acosh(1.0 / math.sqrt(fraction)) / self.k
        p = self._exact
        right = p.x >= 0.0
        x, eta = p.x[right], p.eta[right] / self.e  # eta / a, falling from 1
        i = int(np.searchsorted(-eta, -fraction))
        if i >= len(x):
            return float(x[-1] * self.d)
        # the tail is exponential: interpolate log(eta) between the two points around it
        i = max(i, 1)
        lo, hi = math.log(eta[i - 1]), math.log(max(eta[i], 1e-300))
        w = (math.log(fraction) - lo) / (hi - lo)
        return float((x[i - 1] + w * (x[i] - x[i - 1])) * self.d)

    @property
    def c(self) -> float:
        """Crest speed, m/s."""
        if self.theory == "grimshaw":
            return grimshaw_speed(self.e, self.d, self.g)
        if self.theory == "euler":
            return self._exact.froude * math.sqrt(self.g * self.d)
        return math.sqrt(self.g * (self.d + self.a))

    @property
    def effective_length(self) -> float:
        """2 pi / k: the wavelength used where a formula needs one (Goda), m."""
        return 2.0 * math.pi / self.k

    @property
    def extent(self) -> float:
        """Half-length beyond which eta < 1e-4 a (x_c +- extent holds all but about 5e-5 of
        the wave's mass), m."""
        return self.distance_to(1e-4)

    def crest(self, t: float) -> float:
        return self.x0 + self.c * t

    def phase(self, x: np.ndarray | float, t: float) -> np.ndarray:
        return np.asarray(x, dtype=float) - self.crest(t)

    def eta(self, x: np.ndarray | float, t: float = 0.0) -> np.ndarray:
        """Surface elevation above still water (Eq. 24 for "boussinesq"), m."""
        X = self.phase(x, t)
        if self.theory == "euler":
            p = self._exact
            inside = np.abs(X) < p.x[-1] * self.d
            return np.where(inside, self._spline(np.clip(X, p.x[0] * self.d,
                                                         p.x[-1] * self.d)), 0.0)
        s2 = 1.0 / np.cosh(np.clip(self.k * X, -350.0, 350.0)) ** 2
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
        """Horizontal and vertical velocity at height y above the flat bed, m/s (Eq. 25-26 for
        "boussinesq"; the exact field for "euler"; depth-uniform u for the others). Above the
        surface the surface value (a cut cell's centre may lie above it)."""
        d, g = self.d, self.g
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        if self.theory == "boussinesq":
            eta, d1, d2, d3 = self._sech_derivs(x, t)
            y = np.minimum(y, d + eta)
            sq = math.sqrt(g * d)
            uh = sq / d * (eta * (1.0 - eta / (4.0 * d))
                           + d**2 / 3.0 * (1.0 - 1.5 * y**2 / d**2) * d2)
            uv = -y * sq / d * ((1.0 - eta / (2.0 * d)) * d1
                                + d**2 / 3.0 * (1.0 - 0.5 * y**2 / d**2) * d3)
            return uh, uv
        if self.theory == "euler":
            return self._exact_velocity(x, y, t)
        u = self.u_mean(x, t)
        # Vertical velocity linear in depth from continuity: w = -y du/dx.
        dx = 1e-4 * d
        ux = (self.u_mean(x + dx, t) - self.u_mean(x - dx, t)) / (2 * dx)
        return u + 0.0 * y, -y * ux

    def _exact_velocity(self, x: np.ndarray, y: np.ndarray, t: float
                        ) -> tuple[np.ndarray, np.ndarray]:
        """The exact wave's (u, v) at points: linear between the images of the conformal
        levels above and below each point (33 levels: 1e-4 relative)."""
        p, d = self._exact, self.d
        X, Y = np.broadcast_arrays(self.phase(x, t) / d, y / d - 1.0)
        shape = X.shape
        X, Y = X.ravel(), Y.ravel()
        m = p.lx.shape[0]
        ys = np.empty((m, X.size))
        us = np.empty((m, X.size))
        vs = np.empty((m, X.size))
        for j in range(m):  # each level's y, u, v above the points' abscissae
            ys[j] = np.interp(X, p.lx[j], p.ly[j])
            us[j] = np.interp(X, p.lx[j], p.lu[j], left=0.0, right=0.0)
            vs[j] = np.interp(X, p.lx[j], p.lv[j], left=0.0, right=0.0)
        # rows go from the surface (0) down to the bed (m - 1): y decreases with the row
        below = np.clip((ys > Y).sum(axis=0), 1, m - 1)  # first row under the point
        cols = np.arange(X.size)
        y0, y1 = ys[below - 1, cols], ys[below, cols]
        w = np.clip((Y - y1) / np.maximum(y0 - y1, 1e-300), 0.0, 1.0)
        u = w * us[below - 1, cols] + (1.0 - w) * us[below, cols]
        v = w * vs[below - 1, cols] + (1.0 - w) * vs[below, cols]
        sq = math.sqrt(self.g * d)
        return (sq * u).reshape(shape), (sq * v).reshape(shape)

    def flux(self, x: np.ndarray | float, t: float = 0.0) -> np.ndarray:
        """Depth-integrated horizontal velocity Q (m^2/s): c eta for the steady waves, the
        integral of Eq. 25 from the bed to the surface for "boussinesq"."""
        d, g = self.d, self.g
        if self.theory == "boussinesq":
            eta, _d1, d2, _d3 = self._sech_derivs(x, t)
            h = d + eta
            sq = math.sqrt(g * d)
            return sq / d * eta * (1.0 - eta / (4.0 * d)) * h + sq * d / 3.0 * d2 * (
                h - h**3 / (2.0 * d**2))
        return self.c * self.eta(x, t)

    def u_mean(self, x: np.ndarray | float, t: float = 0.0) -> np.ndarray:
        """Depth-averaged horizontal velocity Q / (d + eta), m/s."""
        return self.flux(x, t) / (self.d + self.eta(x, t))

    def mean_velocities(self, x: np.ndarray, t: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """Depth-averaged u and the vertical velocity at mid-depth (y = d/2)."""
        x = np.asarray(x, dtype=float)
        return self.u_mean(x, t), self.velocity(x, np.full(x.shape, 0.5 * self.d), t)[1]

    def eta_t(self, x: np.ndarray | float, t: float = 0.0) -> np.ndarray:
        """d eta / dt at fixed x (the wave is steady in X = x - c t), m/s."""
        h = 1e-6 * max(self.d, 1.0) / self.c
        return (self.eta(x, t + h) - self.eta(x, t - h)) / (2 * h)

    def _grid(self) -> tuple[np.ndarray, float]:
        n = 40001
        x = self.x0 + np.linspace(-3.0 * self.extent, 3.0 * self.extent, n)
        return x, float(x[1] - x[0])

    def mass(self) -> float:
        """Volume above still water per metre of crest, m^2."""
        x, dx = self._grid()
        return float(np.sum(self.eta(x)) * dx)

    def momentum(self) -> float:
        """Integral of Q over the wave (momentum over density), m^3/s."""
        x, dx = self._grid()
        return float(np.sum(self.flux(x)) * dx)


def wave_of(scene, theory: str | None = None) -> SolitaryWave:
    """The scene's incident wave (its wave.theory unless `theory` is given)."""
    w = scene.wave
    th = theory or w.theory
    return SolitaryWave(th, w.height, w.depth, scene.water.gravity, w.crest_x)


def wall_run_up(scene: Scene) -> float | None:
    """Reduced estimate of the run-up on the caisson face above still water, m (None without
    a wall): the weakly nonlinear R/d_w = 2e + e^2/2 + 3e^3/4 of a solitary wave on a vertical
    wall (Su & Mirie 1980) with e = H/d_w at the caisson base, capped at e = 1 (a rough
    estimate for a soft warning, not a measured figure)."""
    if scene.wall is None:
        return None
    dw = scene.water.still_level - scene.wall.y_base
    if dw <= 0:
        return 0.0
    e = min(scene.wave.height / dw, 1.0)
    return dw * (2 * e + e**2 / 2 + 0.75 * e**3)


def beach_run_up(scene: Scene) -> float | None:
    """Reduced estimate of the run-up on a plain 1:S beach above still water, m (None without
    one), for sizing a domain (a rough estimate, not a measured figure): Synolakis's (1987)
    non-breaking law R/d = 2.831 sqrt(S) (H/d)^(5/4) up to his breaking onset
    H_b/d = 0.818 S^(-10/9); above it the run-up at the onset grown as (H/H_b)^0.582, the
    exponent of his breaking fit R/d = 1.109 (H/d)^0.582 on 1:19.85 (0.595 d at H/d = 0.3
    there, against 0.544 d measured)."""
    beach = scene.scenario.beach
    if beach is None:
        return None
    d, hd, s = scene.wave.depth, scene.wave.height / scene.wave.depth, beach.slope
    onset = 0.818 * s ** (-10.0 / 9.0)
    law = 2.831 * math.sqrt(s) * min(hd, onset) ** 1.25
    return d * law * (max(hd / onset, 1.0) ** 0.582)
