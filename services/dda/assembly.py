"""Global DDA system of Eq. 19-20, assembled from 6x6 submatrices (block sparse); the
solvers are in profile_lu, the policy choosing one in kernel.

Diagonal blocks: elastic stiffness plus the inertia term 2M/dt^2 of Eq. 18. Contacts add,
for a vertex P of block i against an edge of block j (Eq. 21 with the penalty P):
normal spring  P gn gn^T,  shear spring  Ks gs gs^T (locked),  and for a sliding contact the
Coulomb force mu N along the edge with N = -P d taken implicitly (a non-symmetric term
-sgn mu P gs gn^T), where gn = (T_i(P)^T n, -T_j(X)^T n) and gs likewise with the edge
tangent s. Fixed blocks carry no unknowns: their parts of the contact terms are dropped.
"""

from __future__ import annotations

import numba as nb
import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import spsolve


@nb.njit(cache=True)
def contact_vectors(fo_t, fo_l, fo_nx, fo_ny, px, py, bv, be, cen, edge_x, edge_y):
    """gn, gs (m, 12): generalised normal and shear directions of each vertex-edge contact."""
    m = bv.shape[0]
    gn = np.empty((m, 12))
    gs = np.empty((m, 12))
    for c in range(m):
        nx, ny = fo_nx[c], fo_ny[c]
        sx, sy = -ny, nx
        xi = px[c] - cen[bv[c], 0]
        yi = py[c] - cen[bv[c], 1]
        # contact point on the edge: q0 + t L s
        qx = edge_x[c] + fo_t[c] * fo_l[c] * sx
        qy = edge_y[c] + fo_t[c] * fo_l[c] * sy
        xj = qx - cen[be[c], 0]
        yj = qy - cen[be[c], 1]
        for k in range(2):
            fx = nx if k == 0 else sx
            fy = ny if k == 0 else sy
            g = gn if k == 0 else gs
            g[c, 0] = fx
            g[c, 1] = fy
            g[c, 2] = -yi * fx + xi * fy
            g[c, 3] = xi * fx
            g[c, 4] = yi * fy
            g[c, 5] = 0.5 * (yi * fx + xi * fy)
            g[c, 6] = -fx
            g[c, 7] = -fy
            g[c, 8] = -(-yj * fx + xj * fy)
            g[c, 9] = -xj * fx
            g[c, 10] = -yj * fy
            g[c, 11] = -0.5 * (yj * fx + xj * fy)
    return gn, gs


@nb.njit(cache=True)
def contact_gaps(gn, gs, d0, dm, bv, be, midx):
    """Normal gap d = d0 + gn . D and shear increment gs . D of every contact after a solve."""
    m = bv.shape[0]
    d = d0.copy()
    dsi = np.zeros(m)
    for c in range(m):
        for side in range(2):
            b = midx[bv[c]] if side == 0 else midx[be[c]]
            if b < 0:
                continue
            for r in range(6):
                d[c] += gn[c, 6 * side + r] * dm[b, r]
                dsi[c] += gs[c, 6 * side + r] * dm[b, r]
    return d, dsi


@nb.njit(cache=True)
def _contact_block(gn, gs, ann, ass, asn, c, a, b):
    """6x6 block (a, b in {0, 1}: vertex side, edge side) of contact c's matrix."""
    out = np.empty((6, 6))
    for r in range(6):
        nr = gn[c, 6 * a + r]
        sr = gs[c, 6 * a + r]
        for q in range(6):
            nq = gn[c, 6 * b + q]
            sq = gs[c, 6 * b + q]
            out[r, q] = ann[c] * nr * nq + sr * (ass[c] * sq + asn[c] * nq)
    return out


@nb.njit(cache=True)
def contact_rhs(gn, gs, rn, rs, bv, be, midx, rhs):
    """Adds the contact forces that do not depend on D, -rn gn - rs gs, to the right-hand
    side (n_mov, 6): rn = P d0 for a closed contact (plus its damper's share), rs = Ks ds0 for
    a locked one or -sgn mu P d0 for a sliding one."""
    for c in range(bv.shape[0]):
        fn = rn[c]
        fs = rs[c]
        if fn == 0.0 and fs == 0.0:
            continue
        for side in range(2):
            blk = midx[bv[c]] if side == 0 else midx[be[c]]
            if blk < 0:
                continue
            for r in range(6):
                rhs[blk, r] -= fn * gn[c, 6 * side + r] + fs * gs[c, 6 * side + r]


@nb.njit(cache=True)
def assemble_coo(kd, gn, gs, ann, ass, asn, bv, be, midx):
    nm = kd.shape[0]
    m = bv.shape[0]
    cap = 36 * (nm + 4 * m)
    rows = np.empty(cap, np.int64)
    cols = np.empty(cap, np.int64)
    vals = np.empty(cap)
    n = 0
    for b in range(nm):
        for r in range(6):
            for q in range(6):
                rows[n] = 6 * b + r
                cols[n] = 6 * b + q
                vals[n] = kd[b, r, q]
                n += 1
    for c in range(m):
        if ann[c] == 0.0 and ass[c] == 0.0 and asn[c] == 0.0:
            continue
        ids = (midx[bv[c]], midx[be[c]])
        for s1 in range(2):
            i = ids[s1]
            if i < 0:
                continue
            for s2 in range(2):
                j = ids[s2]
                if j < 0:
                    continue
                blk = _contact_block(gn, gs, ann, ass, asn, c, s1, s2)
                for r in range(6):
                    for q in range(6):
                        rows[n] = 6 * i + r
                        cols[n] = 6 * j + q
                        vals[n] = blk[r, q]
                        n += 1
    return rows[:n], cols[:n], vals[:n]


@nb.njit(cache=True)
def assemble_bsr(kd, gn, gs, ann, ass, asn, bv, be, midx):
    """Block-sparse (BSR) form of Eq. 20: data (nblk, 6, 6), indices, indptr; the 6x6
    submatrices K_ij of Eq. 20 with duplicates summed, rows sorted."""
    nm = kd.shape[0]
    m = bv.shape[0]
    cap = nm + 4 * m
    keys = np.empty(cap, np.int64)
    src = np.empty(cap, np.int64)  # -1 - b: diagonal block b; else 4 c + 2 s1 + s2
    n = 0
    for b in range(nm):
        keys[n] = b * nm + b
        src[n] = -1 - b
        n += 1
    for c in range(m):
        if ann[c] == 0.0 and ass[c] == 0.0 and asn[c] == 0.0:
            continue
        ids = (midx[bv[c]], midx[be[c]])
        for s1 in range(2):
            i = ids[s1]
            if i < 0:
                continue
            for s2 in range(2):
                j = ids[s2]
                if j < 0:
                    continue
                keys[n] = i * nm + j
                src[n] = 4 * c + 2 * s1 + s2
                n += 1
    keys = keys[:n]
    src = src[:n]
    # Bucket the entries by block row, then sort each (short) row by column: O(n).
    count = np.zeros(nm + 1, np.int64)
    for a in range(n):
        count[keys[a] // nm + 1] += 1
    for r in range(nm):
        count[r + 1] += count[r]
    fill = count[:-1].copy()
    order = np.empty(n, np.int64)
    for a in range(n):
        r = keys[a] // nm
        order[fill[r]] = a
        fill[r] += 1
    for r in range(nm):
        lo, hi = count[r], count[r + 1]
        for a in range(lo + 1, hi):  # insertion sort by key, stable
            o = order[a]
            k = keys[o]
            b = a - 1
            while b >= lo and keys[order[b]] > k:
                order[b + 1] = order[b]
                b -= 1
            order[b + 1] = o
    nblk = 0
    last = -1
    for a in range(n):
        k = keys[order[a]]
        if k != last:
            nblk += 1
            last = k
    data = np.zeros((nblk, 6, 6))
    indices = np.empty(nblk, np.int32)
    indptr = np.zeros(nm + 1, np.int32)
    diag = np.empty(nm, np.int64)
    q = -1
    last = -1
    for a in range(n):
        o = order[a]
        k = keys[o]
        if k != last:
            q += 1
            last = k
            r = k // nm
            indices[q] = k % nm
            indptr[r + 1] += 1
            if k % nm == r:
                diag[r] = q
        s = src[o]
        if s < 0:
            data[q] += kd[-1 - s]
        else:
            c = s // 4
            sa = 6 * ((s // 2) % 2)
            sb = 6 * (s % 2)
            an, aS, aF = ann[c], ass[c], asn[c]
            for r in range(6):
                nr = an * gn[c, sa + r]
                sr = gs[c, sa + r]
                for u in range(6):
                    data[q, r, u] += nr * gn[c, sb + u] + sr * (aS * gs[c, sb + u]
                                                                 + aF * gn[c, sb + u])
    for r in range(nm):
        indptr[r + 1] += indptr[r]
    return data, indices, indptr, diag


@nb.njit(cache=True, fastmath=True)
def _bsr_mv(data, indices, indptr, x, out):
    nm = indptr.shape[0] - 1
    for r in range(nm):
        o0 = o1 = o2 = o3 = o4 = o5 = 0.0
        for q in range(indptr[r], indptr[r + 1]):
            j = indices[q]
            a = data[q]
            x0, x1, x2, x3, x4, x5 = x[j, 0], x[j, 1], x[j, 2], x[j, 3], x[j, 4], x[j, 5]
            o0 += (a[0, 0] * x0 + a[0, 1] * x1 + a[0, 2] * x2
                   + a[0, 3] * x3 + a[0, 4] * x4 + a[0, 5] * x5)
            o1 += (a[1, 0] * x0 + a[1, 1] * x1 + a[1, 2] * x2
                   + a[1, 3] * x3 + a[1, 4] * x4 + a[1, 5] * x5)
            o2 += (a[2, 0] * x0 + a[2, 1] * x1 + a[2, 2] * x2
                   + a[2, 3] * x3 + a[2, 4] * x4 + a[2, 5] * x5)
            o3 += (a[3, 0] * x0 + a[3, 1] * x1 + a[3, 2] * x2
                   + a[3, 3] * x3 + a[3, 4] * x4 + a[3, 5] * x5)
            o4 += (a[4, 0] * x0 + a[4, 1] * x1 + a[4, 2] * x2
                   + a[4, 3] * x3 + a[4, 4] * x4 + a[4, 5] * x5)
            o5 += (a[5, 0] * x0 + a[5, 1] * x1 + a[5, 2] * x2
                   + a[5, 3] * x3 + a[5, 4] * x4 + a[5, 5] * x5)
        out[r, 0] = o0
        out[r, 1] = o1
        out[r, 2] = o2
        out[r, 3] = o3
        out[r, 4] = o4
        out[r, 5] = o5


def solve_direct(kd, gn, gs, ann, ass, asn, bv, be, midx, rhs) -> np.ndarray:
    """Reference: the same system by a sparse LU (for tests of the fast paths)."""
    nm = kd.shape[0]
    rows, cols, vals = assemble_coo(kd, gn, gs, ann, ass, asn, bv, be, midx)
    a = sp.csc_matrix((vals, (rows, cols)), shape=(6 * nm, 6 * nm))
    return spsolve(a, rhs.reshape(-1), permc_spec="MMD_AT_PLUS_A").reshape(nm, 6)
