"""Contact search for DDA (Shi 1992, ch. 4): broad phase and vertex-edge narrow phase.

Broad phase: axis-aligned boxes grown by the contact range, sort and sweep along x, so
the cost grows as N log N rather than N^2. Narrow phase: every convex vertex P of one
block against every edge of the other, kept when P lies within the range of the edge
(distance along the normal and position along the edge) and both edges adjacent to P
leave the edge's outer side (P is the vertex that would enter the edge: Shi's angle
condition). Reflex (concave) vertices never enter an edge; a convex vertex in a concave
corner of the other block gets one contact on each edge of the corner. Vertex-vertex
cases (P near a convex vertex Q) give up to four vertex-edge candidates; as Shi's entrance
rule, the one with the largest signed distance (the separating direction) is kept.

Contact length (for cohesion and tensile strength): half the overlap, along the contact
edge, of each edge adjacent to P that lies flat on it; a block face of length L lying on
an edge carries L in total over its two end contacts.
"""

from __future__ import annotations

import numba as nb
import numpy as np

# Columns of the float output of `detect`.
C_D0, C_T, C_L, C_NX, C_NY, C_ELL, C_PX, C_PY = range(8)
N_FCOL = 8
# Columns of the int output.
C_VTX, C_BV, C_EDG, C_BE, C_VV = range(5)
N_ICOL = 5


@nb.njit(cache=True)
def block_boxes(verts: np.ndarray, voff: np.ndarray) -> np.ndarray:
    nbk = voff.shape[0] - 1
    box = np.empty((nbk, 4))
    for b in range(nbk):
        v = verts[voff[b]:voff[b + 1]]
        box[b, 0] = v[:, 0].min()
        box[b, 1] = v[:, 1].min()
        box[b, 2] = v[:, 0].max()
        box[b, 3] = v[:, 1].max()
    return box


@nb.njit(cache=True)
def broad_phase(box: np.ndarray, fixed: np.ndarray, rng: float) -> np.ndarray:
    """Pairs (i < j) of blocks whose boxes, grown by rng, overlap; fixed-fixed pairs skipped."""
    nbk = box.shape[0]
    order = np.argsort(box[:, 0])
    cap = 4 * nbk + 16
    out = np.empty((cap, 2), np.int64)
    n = 0
    for a in range(nbk):
        i = order[a]
        xmax = box[i, 2] + 2.0 * rng
        for c in range(a + 1, nbk):
            j = order[c]
            if box[j, 0] > xmax:
                break
            if fixed[i] and fixed[j]:
                continue
            if box[j, 1] > box[i, 3] + 2.0 * rng or box[i, 1] > box[j, 3] + 2.0 * rng:
                continue
            if n == cap:
                new = np.empty((2 * cap, 2), np.int64)
                new[:n] = out[:n]
                out = new
                cap *= 2
            out[n, 0] = min(i, j)
            out[n, 1] = max(i, j)
            n += 1
    return out[:n]


@nb.njit(cache=True)
def _vertex_edges(verts, voff, cvx, bi, bj, box, rng, sin_tol, fo, io, n):
    """Candidates: convex vertices of block bi against the edges of block bj."""
    i0, i1 = voff[bi], voff[bi + 1]
    j0, j1 = voff[bj], voff[bj + 1]
    ni = i1 - i0
    nj = j1 - j0
    for a in range(ni):
        p = i0 + a
        if not cvx[p]:
            continue
        px, py = verts[p, 0], verts[p, 1]
        if (px < box[bj, 0] - rng or px > box[bj, 2] + rng
                or py < box[bj, 1] - rng or py > box[bj, 3] + rng):
            continue
        pp = i0 + (a - 1 + ni) % ni
        pn = i0 + (a + 1) % ni
        w1x, w1y = verts[pp, 0] - px, verts[pp, 1] - py
        w2x, w2y = verts[pn, 0] - px, verts[pn, 1] - py
        l1 = np.sqrt(w1x * w1x + w1y * w1y)
        l2 = np.sqrt(w2x * w2x + w2y * w2y)
        w1x /= l1
        w1y /= l1
        w2x /= l2
        w2y /= l2
        for k in range(nj):
            e0 = j0 + k
            e1 = j0 + (k + 1) % nj
            q0x, q0y = verts[e0, 0], verts[e0, 1]
            ex, ey = verts[e1, 0] - q0x, verts[e1, 1] - q0y
            el = np.sqrt(ex * ex + ey * ey)
            sx, sy = ex / el, ey / el
            nx, ny = sy, -sx
            rx, ry = px - q0x, py - q0y
            d = nx * rx + ny * ry
            if d > rng or d < -rng:
                continue
            tt = (sx * rx + sy * ry) / el
            if tt < -rng / el or tt > 1.0 + rng / el:
                continue
            c1 = nx * w1x + ny * w1y
            c2 = nx * w2x + ny * w2y
            if c1 < -sin_tol or c2 < -sin_tol:
                continue
            vv = -1
            if tt * el < rng and cvx[e0] and rx * rx + ry * ry < rng * rng:
                vv = e0
            elif (1.0 - tt) * el < rng and cvx[e1]:
                fx, fy = px - verts[e1, 0], py - verts[e1, 1]
                if fx * fx + fy * fy < rng * rng:
                    vv = e1
            if (tt < 0.0 or tt > 1.0) and vv < 0:
                continue
            # Contact length: half the overlap of each flat-lying adjacent edge.
            ell = 0.0
            sp = tt * el
            for w in range(2):
                q = pp if w == 0 else pn
                cw = c1 if w == 0 else c2
                if abs(cw) <= sin_tol:
                    sq = sx * (verts[q, 0] - q0x) + sy * (verts[q, 1] - q0y)
                    lo = max(min(sp, sq), 0.0)
                    hi = min(max(sp, sq), el)
                    if hi > lo:
                        ell += 0.5 * (hi - lo)
            if n == fo.shape[0]:
                return -1
            fo[n, C_D0] = d
            fo[n, C_T] = tt
            fo[n, C_L] = el
            fo[n, C_NX] = nx
            fo[n, C_NY] = ny
            fo[n, C_ELL] = ell
            fo[n, C_PX] = px
            fo[n, C_PY] = py
            io[n, C_VTX] = p
            io[n, C_BV] = bi
            io[n, C_EDG] = e0
            io[n, C_BE] = bj
            io[n, C_VV] = vv
            n += 1
    return n


@nb.njit(cache=True)
def _narrow(verts, voff, cvx, pairs, box, rng, sin_tol, cap):
    fo = np.empty((cap, N_FCOL))
    io = np.empty((cap, N_ICOL), np.int64)
    n = 0
    for k in range(pairs.shape[0]):
        i, j = pairs[k, 0], pairs[k, 1]
        n = _vertex_edges(verts, voff, cvx, i, j, box, rng, sin_tol, fo, io, n)
        if n < 0:
            return fo, io, -1
        n = _vertex_edges(verts, voff, cvx, j, i, box, rng, sin_tol, fo, io, n)
        if n < 0:
            return fo, io, -1
    return fo, io, n


@nb.njit(cache=True)
def _dedupe_vv(fo, io, n, nv):
    """Keep, of each vertex-vertex group, the candidate with the largest signed distance."""
    keep = np.ones(n, np.bool_)
    keys = np.full(n, -1, np.int64)
    for c in range(n):
        q = io[c, C_VV]
        if q >= 0:
            p = io[c, C_VTX]
            keys[c] = min(p, q) * nv + max(p, q)
    order = np.argsort(keys, kind="mergesort")
    a = 0
    while a < n:
        k = keys[order[a]]
        b = a + 1
        while b < n and keys[order[b]] == k:
            b += 1
        if k >= 0 and b - a > 1:
            best = order[a]
            for c in range(a + 1, b):
                o = order[c]
                if fo[o, C_D0] > fo[best, C_D0] + 1e-12 * fo[o, C_L]:
                    best = o
            for c in range(a, b):
                if order[c] != best:
                    keep[order[c]] = False
        a = b
    return keep


def detect(verts: np.ndarray, voff: np.ndarray, cvx: np.ndarray, fixed: np.ndarray,
           rng: float, sin_tol: float) -> tuple[np.ndarray, np.ndarray]:
    """All vertex-edge contacts within `rng`: (float (m, 8), int (m, 5)) sorted by key."""
    box = block_boxes(verts, voff)
    pairs = broad_phase(box, fixed, rng)
    cap = max(64, 4 * verts.shape[0])
    while True:
        fo, io, n = _narrow(verts, voff, cvx, pairs, box, rng, sin_tol, cap)
        if n >= 0:
            break
        cap *= 4
    fo, io = fo[:n], io[:n]
    keep = _dedupe_vv(fo, io, n, verts.shape[0])
    fo, io = fo[keep], io[keep]
    key = io[:, C_VTX] * verts.shape[0] + io[:, C_EDG]
    order = np.argsort(key, kind="stable")
    return fo[order], io[order]
