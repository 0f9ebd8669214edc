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


@nb.njit(cache=True)
def block_system(verts, voff, mom, rho, emat, stress, vel, acc, vloads, accel, mov, c2, c1, c0):
    """Diagonal blocks and right-hand side of the Newmark form of Eq. 16-18 for the movable
    blocks: kd = K + c2 M (K = S0 E on the strains), rhs = F + M (c1 v + c0 a), F the body
    force (rho S0 g), the initial-stress term -S0 sigma0 (Eq. 15) and the point loads T^T f.
    With Newmark's beta: c2 = 1/(beta h^2), c1 = 1/(beta h), c0 = 1/(2 beta) - 1; the paper's
    Eq. 17-18 (beta1 = 1/2) is c2 = 2/h^2, c1 = 2/h, c0 = 0."""
    nm = mov.shape[0]
    mass = mass_matrices(mom, rho)
    kd = np.empty((nm, 6, 6))
    rhs = np.zeros((nm, 6))
    g = np.empty(6)
    for k in range(nm):
        b = mov[k]
        s0 = mom[b, 0]
        x0, y0 = mom[b, 1], mom[b, 2]
        for i in range(6):
            for j in range(6):
                kd[k, i, j] = c2 * mass[b, i, j]
        for i in range(3):
            for j in range(3):
                kd[k, 3 + i, 3 + j] += s0 * emat[b, i, j]
        f = rhs[k]
        f[0] += rho[b] * s0 * accel[0]
        f[1] += rho[b] * s0 * accel[1]
        for i in range(3):
            f[3 + i] -= s0 * stress[b, i]
        for v in range(voff[b], voff[b + 1]):
            fx, fy = vloads[v, 0], vloads[v, 1]
            if fx != 0.0 or fy != 0.0:
                t_transpose_vec(verts[v, 0], verts[v, 1], x0, y0, fx, fy, g)
                for i in range(6):
                    f[i] += g[i]
        for i in range(6):
            acc_i = 0.0
            for j in range(6):
                acc_i += mass[b, i, j] * (c1 * vel[b, j] + c0 * acc[b, j])
            f[i] += acc_i
    return kd, rhs


@nb.njit(cache=True)
def vertex_displacements(verts, voff, mom, dfull, mov):
    """Largest |T D| over the vertices of the movable blocks (Shi's step-size check)."""
    umax = 0.0
    for k in range(mov.shape[0]):
        b = mov[k]
        d = dfull[b]
        for v in range(voff[b], voff[b + 1]):
            x = verts[v, 0] - mom[b, 1]
            y = verts[v, 1] - mom[b, 2]
            u = d[0] - y * d[2] + x * d[3] + 0.5 * y * d[5]
            w = d[1] + x * d[2] + y * d[4] + 0.5 * x * d[5]
            umax = max(umax, np.sqrt(u * u + w * w))
    return umax


@nb.njit(cache=True)
def move_vertices(verts, voff, mom, dfull, mov):
    """New vertex positions: exact rigid rotation by r0 about the centroid plus the linear
    strain part and the translation of Eq. 10 (avoids the growth of linearised rotation)."""
    for k in range(mov.shape[0]):
        b = mov[k]
        d = dfull[b]
        c, s = np.cos(d[2]), np.sin(d[2])
        x0, y0 = mom[b, 1], mom[b, 2]
        for v in range(voff[b], voff[b + 1]):
            x = verts[v, 0] - x0
            y = verts[v, 1] - y0
            verts[v, 0] = x0 + d[0] + c * x - s * y + d[3] * x + 0.5 * d[5] * y
            verts[v, 1] = y0 + d[1] + s * x + c * y + d[4] * y + 0.5 * d[5] * x
