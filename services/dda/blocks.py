"""Block submatrices of Shi's DDA (paper Eq. 10-16): T, mass, elastic stiffness, loads.

Unknowns per block (Eq. 10): D = (u0, v0, r0, ex, ey, gxy) at the centroid (x0, y0),
T(x, y) = [[1, 0, -(y-y0), x-x0, 0, (y-y0)/2], [0, 1, x-x0, 0, y-y0, (x-x0)/2]].
"""

from __future__ import annotations

import numba as nb
import numpy as np


def elastic_matrix(young: float, poisson: float, plane: str) -> np.ndarray:
    """E of Eq. 13 for (ex, ey, gxy) with engineering shear strain; plane stress or strain."""
    e, nu = float(young), float(poisson)
    if plane == "strain":
        c = e / ((1.0 + nu) * (1.0 - 2.0 * nu))
        return c * np.array([[1 - nu, nu, 0.0], [nu, 1 - nu, 0.0], [0.0, 0.0, (1 - 2 * nu) / 2]])
    c = e / (1.0 - nu * nu)
    return c * np.array([[1.0, nu, 0.0], [nu, 1.0, 0.0], [0.0, 0.0, (1 - nu) / 2]])


@nb.njit(cache=True)
def t_transpose_vec(x: float, y: float, x0: float, y0: float, fx: float, fy: float,
                    out: np.ndarray) -> None:
    """out (6,) = T(x, y)^T (fx, fy): the generalised force of a point force (Eq. 10)."""
    dx = x - x0
    dy = y - y0
    out[0] = fx
    out[1] = fy
    out[2] = -dy * fx + dx * fy
    out[3] = dx * fx
    out[4] = dy * fy
    out[5] = 0.5 * (dy * fx + dx * fy)


@nb.njit(cache=True)
def mass_matrices(mom: np.ndarray, rho: np.ndarray) -> np.ndarray:
    """M = rho int T^T T dA (Eq. 15), exact from the area and second moments; (nb, 6, 6)."""
    nbk = mom.shape[0]
    out = np.zeros((nbk, 6, 6))
    for b in range(nbk):
        s0, sxx, syy, sxy = mom[b, 0], mom[b, 3], mom[b, 4], mom[b, 5]
        m = out[b]
        m[0, 0] = s0
        m[1, 1] = s0
        m[2, 2] = sxx + syy
        m[2, 3] = -sxy
        m[2, 4] = sxy
        m[2, 5] = 0.5 * (sxx - syy)
        m[3, 3] = sxx
        m[3, 5] = 0.5 * sxy
        m[4, 4] = syy
        m[4, 5] = 0.5 * sxy
        m[5, 5] = 0.25 * (sxx + syy)
        for i in range(6):
            for j in range(i):
                m[i, j] = m[j, i]
        for i in range(6):
            for j in range(6):
                m[i, j] *= rho[b]
    return out
