"""Exact polygon integrals for DDA (Shi 1992): area, first and second moments.

The mass matrix of Eq. 15 is the integral of m T^T T over the block, T of Eq. 10 being
linear in (x - x0, y - y0); so it needs only the area S0 and the second moments
Sxx = int (x-x0)^2, Syy = int (y-y0)^2, Sxy = int (x-x0)(y-y0) about the centroid (the
first moments vanish there). All follow exactly from the boundary by Green's theorem
(shoelace-type sums), for convex and concave simple polygons alike.
"""

from __future__ import annotations

import numba as nb
import numpy as np


@nb.njit(cache=True)
def polygon_moments(v: np.ndarray) -> np.ndarray:
    """(S0, cx, cy, Sxx, Syy, Sxy) of a CCW simple polygon (n, 2); moments about the centroid."""
    n = v.shape[0]
    # Shift by the first vertex to keep the sums well conditioned.
    ox, oy = v[0, 0], v[0, 1]
    a = 0.0
    sx = 0.0
    sy = 0.0
    for i in range(n):
        j = (i + 1) % n
        xi, yi = v[i, 0] - ox, v[i, 1] - oy
        xj, yj = v[j, 0] - ox, v[j, 1] - oy
        c = xi * yj - xj * yi
        a += c
        sx += (xi + xj) * c
        sy += (yi + yj) * c
    a *= 0.5
    cx = sx / (6.0 * a)
    cy = sy / (6.0 * a)
    sxx = 0.0
    syy = 0.0
    sxy = 0.0
    for i in range(n):
        j = (i + 1) % n
        xi, yi = v[i, 0] - ox - cx, v[i, 1] - oy - cy
        xj, yj = v[j, 0] - ox - cx, v[j, 1] - oy - cy
        c = xi * yj - xj * yi
        sxx += (xi * xi + xi * xj + xj * xj) * c
        syy += (yi * yi + yi * yj + yj * yj) * c
        sxy += (xi * yj + 2.0 * xi * yi + 2.0 * xj * yj + xj * yi) * c
    out = np.empty(6)
    out[0] = a
    out[1] = cx + ox
    out[2] = cy + oy
    out[3] = sxx / 12.0
    out[4] = syy / 12.0
    out[5] = sxy / 24.0
    return out


@nb.njit(cache=True)
def all_moments(verts: np.ndarray, voff: np.ndarray) -> np.ndarray:
    """polygon_moments for every block of a flat vertex array; (n_blocks, 6)."""
    nbk = voff.shape[0] - 1
    out = np.empty((nbk, 6))
    for b in range(nbk):
        out[b] = polygon_moments(verts[voff[b]:voff[b + 1]])
    return out


@nb.njit(cache=True)
def point_in_polygon(px: float, py: float, v: np.ndarray) -> bool:
    """Even-odd test: is (px, py) strictly inside the polygon v (n, 2)?"""
    n = v.shape[0]
    inside = False
    j = n - 1
    for i in range(n):
        xi, yi = v[i, 0], v[i, 1]
        xj, yj = v[j, 0], v[j, 1]
        if (yi > py) != (yj > py):
            xc = xi + (py - yi) * (xj - xi) / (yj - yi)
            if px < xc:
                inside = not inside
        j = i
    return inside


def convex_vertices(v: np.ndarray) -> np.ndarray:
    """True at each vertex of a CCW polygon whose interior angle is below 180 degrees."""
    prev = np.roll(v, 1, axis=0)
    nxt = np.roll(v, -1, axis=0)
    a = v - prev
    b = nxt - v
    return (a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]) > 0.0
