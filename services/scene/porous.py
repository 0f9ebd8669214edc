"""The porous armour layer's resistance: one law, every fluid model's coefficients from it.

Law "van_gent" (default): the extended Forchheimer equation of van Gent (1995, "Wave
interaction with permeable coastal structures", PhD thesis, TU Delft; also van Gent 1995,
Coastal Eng. 26, 207-218), written for the superficial (Darcy, filter) velocity u, the
discharge per unit total area:

    I = a u + b u|u| + c du/dt,                         I = -(1 / (rho g)) dp/dx
    a = alpha (1 - n)^2 / n^3  nu / (g D50^2)            (s/m)
    b = beta (1 + 7.5 / KC) (1 - n) / n^3  1 / (g D50)   (s^2/m^2)
    c = (1 + C_A) / (n g),  C_A = gamma (1 - n) / n      (s^2/m)

with alpha = fluid.porous_layer.mu1 (van Gent: 1000), beta = mu2 (1.1) and gamma = 0.34
(van Gent 1995; the same gamma as Jensen et al. 2014 and Higuera et al. 2014 use in VARANS).
In SI, per unit volume: -dp/dx = A u + B u|u| + rho m du/dt with

    A = rho g a = alpha (1 - n)^2 / n^3 mu / D50^2        (kg m^-3 s^-1 = Pa s / m^2)
    B = rho g b = beta (1 + 7.5/KC) (1 - n) / n^3 rho / D50   (kg m^-4)
    m = rho g c / rho = (1 + C_A) / n                      (dimensionless inertia factor)

Law "paper": the paper's Eq. 4-5 taken with its Eq. 8, kept to reproduce the paper. Eq. 4
(A = mu1 (1-n)^3 / n^2 mu / D50^2) has Engelund's (1953) porosity factor, not van Gent's
(1-n)^2 / n^3; Eq. 5 (B = mu2 (1 + 7.5/KC) (1-n) / n^2 rho / D50) has n^2 where both
Engelund and van Gent have n^3; and Eq. 8 applies them to the pore velocity <U>/n with an
inertia (1 + C_A) on d<U>/dt (Eq. 3 has C_A rho / n instead). In the superficial velocity this
is A_s = A / n, B_s = B / n^2, m = 1 + C_A, C_A = fluid.porous_layer.added_mass_CA. For the
paper's layer (n = 0.49) its quadratic resistance is 1/n = 2.04 times van Gent's at the
same KC (10.5 against 5.16 1/m per unit mass at KC = 91).

KC = T_o U_M / (n D50) (van Gent 1995): U_M, the largest superficial velocity in the layer,
comes from the layer's own momentum balance m du/dt = -g eta_x(t) - (A u + B u|u|) / rho under
the incident solitary wave (its long-wave pressure gradient, rho g eta_x; sech^2 profile of
Eq. 24), solved together with B(KC) by fixed-point iteration; T_o = 2 pi / (k c) is the
wave's effective period. (For the paper's layer and wave the free-stream crest velocity,
sqrt(g d) H / d, gives KC = 91; the velocity in the layer, U_M = 0.56 m/s, gives KC = 8.5,
which raises van Gent's B by 74%.)

Every model derives from `PorousLaw`: SGN applies A u + B u|u| to its depth-averaged velocity
(the column in the layer moves as filter flow) with inertia 1 + f (m - 1) on the fraction f
of the column in the layer; OpenFOAM's DarcyForchheimer source -(mu d + rho |U| f / 2) U
(v1912 halves f: F = 0.5 f in DarcyForchheimer::calcTransformModelData) acts on the cell
velocity, which is the superficial velocity (v1912 has no porosity in the inertia or
convection terms and no inertia coefficient), so d = A / mu and f = 2 B / rho.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

LAWS = ("van_gent", "paper")
GAMMA_VAN_GENT = 0.34  # van Gent (1995): added-mass coefficient C_A = gamma (1 - n) / n


@dataclass(frozen=True)
class PorousLaw:
    """The layer's resistance for the superficial velocity u (module docstring)."""

    law: str
    porosity: float  # n
    d50: float  # m
    mu1: float  # alpha of van Gent (the paper's mu_1)
    mu2: float  # beta of van Gent (the paper's mu_2)
    keulegan_carpenter: float  # KC
    added_mass: float  # C_A
    linear: float  # A, kg m^-3 s^-1: -dp/dx per unit superficial velocity
    quadratic: float  # B, kg m^-4: -dp/dx per unit superficial velocity squared
    inertia: float  # m: rho m du/dt is the fluid's inertia per unit volume of the layer
    layer_velocity: float  # U_M, m/s: largest superficial velocity in the layer (for KC)

    def gradient(self, u: np.ndarray | float) -> np.ndarray:
        """-dp/dx (Pa/m) of a steady flow at superficial velocity u (m/s)."""
        u = np.asarray(u, dtype=float)
        return self.linear * u + self.quadratic * u * np.abs(u)

    def darcy_forchheimer(self, rho: float, mu: float) -> tuple[float, float]:
        """(d, f) of OpenFOAM's DarcyForchheimer model, whose source is
        -(mu d + rho |U| f / 2) U (v1912 halves f), for the same resistance."""
        return self.linear / mu, 2.0 * self.quadratic / rho


def coefficients(law: str, n: float, d50: float, mu1: float, mu2: float, kc: float,
                 rho: float, mu: float, added_mass: float) -> tuple[float, float, float]:
    """(A, B, m) for the superficial velocity (module docstring)."""
    if law == "van_gent":
        a = mu1 * (1.0 - n) ** 2 / n**3 * mu / d50**2
        b = mu2 * (1.0 + 7.5 / kc) * (1.0 - n) / n**3 * rho / d50
        return a, b, (1.0 + added_mass) / n
    if law == "paper":
        a = mu1 * (1.0 - n) ** 3 / n**2 * mu / d50**2  # Eq. 4
        b = mu2 * (1.0 + 7.5 / kc) * (1.0 - n) / n**2 * rho / d50  # Eq. 5
        return a / n, b / n**2, 1.0 + added_mass  # Eq. 8: A <U>/n + B |<U>/n| <U>/n
    raise ValueError(f"unknown porous law {law!r}; expected one of {LAWS}")


def layer_velocity(height: float, depth: float, g: float, a: float, b: float, m: float
                   ) -> float:
    """Largest superficial velocity in the layer under a solitary wave of this height:
    m du/dt = -g eta_x(t) - a u - b u|u| (a = A/rho, b = B/rho), eta = H sech^2(k (x - c t))
    (Eq. 24) at a fixed point; trapezoidal rule (second order) with the exact root of its
    implicit quadratic, 1200 steps over the wave (2e-6 relative)."""
    k = math.sqrt(3.0 * height / (4.0 * depth**3))
    c = math.sqrt(g * (depth + height))
    span = 8.0 / (k * c)  # from eta = 4e-7 H before the crest to as much after it
    steps = 1200
    dt = 2.0 * span / steps
    kx = -k * c * (-span + dt * np.arange(steps + 1))  # k (x - c t) at x = 0
    force = (2.0 * g * height * k * np.tanh(kx) / np.cosh(kx) ** 2).tolist()  # -g eta_x
    u, peak = 0.0, 0.0
    c1 = m + 0.5 * dt * a
    c2 = 0.5 * dt * b
    for i in range(steps):
        rhs = m * u + dt * (0.5 * (force[i] + force[i + 1]) - 0.5 * a * u - 0.5 * b * u * abs(u))
        # the positive root of c2 s^2 + c1 s = |rhs| in the form without cancellation (it
        # holds for c2 -> 0 too, where the textbook form divides 0 by 0)
        s = 2.0 * abs(rhs) / (c1 + math.sqrt(c1 * c1 + 4.0 * c2 * abs(rhs)))
        u = math.copysign(s, rhs)
        peak = max(peak, abs(u))
    return peak


def porous_law(law: str, porosity: float, d50: float, mu1: float, mu2: float,
               gamma: float, added_mass_ca: float, kc: float | None, height: float,
               depth: float, rho: float, mu: float, g: float) -> PorousLaw:
    """The layer's law; KC from the velocity in the layer unless given (module docstring)."""
    n = porosity
    ca = gamma * (1.0 - n) / n if law == "van_gent" else added_mass_ca
    k = math.sqrt(3.0 * height / (4.0 * depth**3))
    c = math.sqrt(g * (depth + height))
    t_o = 2.0 * math.pi / (k * c)
    if kc is not None:
        a, b, m = coefficients(law, n, d50, mu1, mu2, kc, rho, mu, ca)
        u_m = layer_velocity(height, depth, g, a / rho, b / rho, m)
        return PorousLaw(law, n, d50, mu1, mu2, kc, ca, a, b, m, u_m)

    from scipy.optimize import brentq  # here: scipy is slow to import, scenes are built often

    def mismatch(kc_try: float) -> float:
        a, b, m = coefficients(law, n, d50, mu1, mu2, kc_try, rho, mu, ca)
        return t_o * layer_velocity(height, depth, g, a / rho, b / rho, m) / (n * d50) - kc_try

    # KC = T_o U_M(KC) / (n D50): the free-stream KC bounds it from above (the drag slows the
    # layer); at small KC the resistance ~ 1/KC makes U_M ~ sqrt(KC), so T_o U_M / (n D50) > KC
    hi = t_o * math.sqrt(g * depth) * height / depth / (n * d50)
    kc = brentq(mismatch, 1e-6 * hi, hi, xtol=1e-10 * hi)
    a, b, m = coefficients(law, n, d50, mu1, mu2, kc, rho, mu, ca)
    u_m = layer_velocity(height, depth, g, a / rho, b / rho, m)
    return PorousLaw(law, n, d50, mu1, mu2, kc, ca, a, b, m, u_m)
