"""Goda's wave pressures on a vertical breakwater with Takahashi's impulsive coefficient.

Goda (1974; Goda 2000, "Random seas and design of maritime structures", section 4.2) with
the impulsive pressure coefficient alpha_I of Takahashi, Tanimoto & Shimosako (1994), as
tabulated in the Coastal Engineering Manual (VI-5-139). Head-on waves (beta = 0) and
lambda_1 = lambda_2 = lambda_3 = 1. Pressures are wave pressures in excess of the still-water
hydrostatic pressure.

    eta* = 0.75 (1 + cos b) H = 1.5 H
    p1 = (alpha1 + alpha*) rho g H,  p3 = alpha3 p1,  p4 = alpha4 p1,  pu = alpha1 alpha3 rho g H
    alpha1 = 0.6 + 1/2 [ (4 pi h / L) / sinh(4 pi h / L) ]^2
    alpha2 = min( (h_b - d) / (3 h_b) (H / d)^2, 2 d / H )
    alpha3 = 1 - h'/h (1 - 1 / cosh(2 pi h / L))
    alpha4 = 1 - h_c* / eta*,  h_c* = min(eta*, h_c)
    alpha* = max(alpha2, alpha_I),  alpha_I = alpha_I0 alpha_I1
    alpha_I0 = H/d if H <= 2d else 2
    alpha_I1 = cos(delta2) / cosh(delta1)            if delta2 <= 0
             = 1 / (cosh(delta1) cosh(delta2)^0.5)    if delta2 > 0
    delta1 = 20 delta11 if delta11 <= 0 else 15 delta11
    delta2 = 4.9 delta22 if delta22 <= 0 else 3 delta22
    delta11 = 0.93 (B_M / L - 0.12) + 0.36 ((h - d)/h - 0.6)
    delta22 = -0.36 (B_M / L - 0.12) + 0.93 ((h - d)/h - 0.6)

h: depth at the toe of the mound, h': depth at the caisson base, d: depth above the armour
(berm) crest, h_c: crest elevation above still water, B_M: berm width, h_b: depth at 5 H
seaward of the wall, L: wavelength at depth h.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class GodaInput:
    H: float  # design wave height, m
    L: float  # wavelength at depth h, m
    h: float  # depth at the toe of the mound, m
    h_base: float  # h': depth at the caisson base, m
    d: float  # depth above the armour layer / berm, m
    crest: float  # h_c: crest elevation above still water, m
    berm: float  # B_M: berm width in front of the caisson, m
    h_b: float  # depth at 5 H seaward of the wall, m


@dataclass(frozen=True)
class GodaResult:
    eta_star: float
    alpha1: float
    alpha2: float
    alpha3: float
    alpha4: float
    alpha_I0: float
    alpha_I1: float
    alpha_I: float
    alpha_star: float
    p1: float
    p3: float
    p4: float
    pu: float

    @property
    def impulsive(self) -> bool:
        """Takahashi's impulsive coefficient governs (alpha_I > alpha_2)."""
        return self.alpha_I > self.alpha2


def takahashi_alpha_i(H: float, d: float, h: float, berm: float, L: float) -> tuple[float, ...]:
    """(alpha_I0, alpha_I1, alpha_I) of Takahashi et al. (1994)."""
    a0 = H / d if H <= 2.0 * d else 2.0
    d11 = 0.93 * (berm / L - 0.12) + 0.36 * ((h - d) / h - 0.6)
    d22 = -0.36 * (berm / L - 0.12) + 0.93 * ((h - d) / h - 0.6)
    d1 = 20.0 * d11 if d11 <= 0 else 15.0 * d11
    d2 = 4.9 * d22 if d22 <= 0 else 3.0 * d22
    if d2 <= 0:
        a1 = math.cos(d2) / math.cosh(d1)
    else:
        a1 = 1.0 / (math.cosh(d1) * math.sqrt(math.cosh(d2)))
    return a0, a1, a0 * a1


def goda_takahashi(inp: GodaInput, rho: float, g: float) -> GodaResult:
    """Goda's pressures with alpha* = max(alpha2, alpha_I) (module docstring)."""
    H, L, h = inp.H, inp.L, inp.h
    eta_star = 1.5 * H
    kh2 = 4.0 * math.pi * h / L
    alpha1 = 0.6 + 0.5 * (kh2 / math.sinh(kh2)) ** 2
    alpha2 = min((inp.h_b - inp.d) / (3.0 * inp.h_b) * (H / inp.d) ** 2, 2.0 * inp.d / H)
    alpha3 = 1.0 - inp.h_base / h * (1.0 - 1.0 / math.cosh(2.0 * math.pi * h / L))
    hc_star = min(eta_star, inp.crest)
    alpha4 = 1.0 - hc_star / eta_star
    a0, a1, ai = takahashi_alpha_i(H, inp.d, h, inp.berm, L)
    astar = max(alpha2, ai)
    p1 = (alpha1 + astar) * rho * g * H
    return GodaResult(eta_star, alpha1, alpha2, alpha3, alpha4, a0, a1, ai, astar, p1,
                      alpha3 * p1, alpha4 * p1, alpha1 * alpha3 * rho * g * H)


def goda_profile(res: GodaResult, z: np.ndarray, h_base: float, crest: float) -> np.ndarray:
    """Wave pressure at elevation z above still water on the wall face (0 above the crest)."""
    z = np.asarray(z, dtype=float)
    below = res.p3 + (res.p1 - res.p3) * (z + h_base) / h_base
    above = res.p1 * np.clip(1.0 - z / res.eta_star, 0.0, None)
    p = np.where(z <= 0.0, below, above)
    return np.where((z >= -h_base) & (z <= crest), p, 0.0)
