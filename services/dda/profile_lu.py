"""Block profile (skyline) LU of the DDA system, and BiCGSTAB preconditioned by a cached one.

The matrix of Eq. 20 is block sparse (6 x 6 blocks, one block row per movable block, a
block per contact-coupled pair). It is reordered by reverse Cuthill-McKee on the block
graph, which gathers the blocks near the diagonal, and factored A = L U without pivoting
between blocks (L unit lower, U upper with the 6 x 6 pivot blocks on its diagonal, inverted
by Gauss-Jordan with partial pivoting). The inertia term c2 M of Eq. 18 keeps every pivot
block well away from singular; the contact terms are those of a symmetric positive definite
matrix plus, for sliding contacts, the small non-symmetric friction coupling.

The factorisation is kept and reused: from one open-close iteration to the next, and from
step to step, the matrix changes in a few contacts only, so the old factors are a
preconditioner under which BiCGSTAB converges in a few iterations; when those iterations
cost more than a new factorisation would (its work, counted in iterations), the factors are
rebuilt from the current matrix (solver policy in kernel).
"""

from __future__ import annotations

import numba as nb
import numpy as np

from services.dda.assembly import _bsr_mv, _inv6


@nb.njit(cache=True)
def rcm_order(indices, indptr, nm):
    """Reverse Cuthill-McKee order of the block graph (BSR pattern): perm[new] = old."""
    deg = np.empty(nm, np.int64)
    for r in range(nm):
        deg[r] = indptr[r + 1] - indptr[r]
    seen = np.zeros(nm, np.bool_)
    order = np.empty(nm, np.int64)
    n = 0
    by_deg = np.argsort(deg, kind="mergesort")
    nbuf = np.empty(nm, np.int64)
    for s in range(nm):
        root = by_deg[s]
        if seen[root]:
            continue
        seen[root] = True
        order[n] = root
        head = n
        n += 1
        while head < n:
            v = order[head]
            head += 1
            k = 0
            for q in range(indptr[v], indptr[v + 1]):
                w = indices[q]
                if not seen[w]:
                    seen[w] = True
                    nbuf[k] = w
                    k += 1
            if k:
                sub = nbuf[:k].copy()
                o = np.argsort(deg[sub], kind="mergesort")
                for a in range(k):
                    order[n] = sub[o[a]]
                    n += 1
    perm = order[::-1].copy()
    return perm


@nb.njit(cache=True)
def _matmul6(a, b, out, sign):
    """out += sign * a @ b for 6 x 6 blocks."""
    for i in range(6):
        for j in range(6):
            acc = 0.0
            for k in range(6):
                acc += a[i, k] * b[k, j]
            out[i, j] += sign * acc


@nb.njit(cache=True)
def lu_factor(data, indices, indptr, nm):
    """Block profile LU of the BSR matrix in RCM order. Returns (perm, iperm, first, off,
    low, up, dinv, cost): first[i] the first block column of row i (and block row of column i) in
    the profile, off[i] the start of row i's blocks in low (L[i, first[i]:i]) and of column
    i's in up (U[first[i]:i, i]), dinv the inverses of U's diagonal blocks, cost[0] the
    factorisation's work in preconditioned BiCGSTAB iterations."""
    perm = rcm_order(indices, indptr, nm)
    iperm = np.empty(nm, np.int64)
    for k in range(nm):
        iperm[perm[k]] = k
    first = np.arange(nm)
    for r in range(nm):
        pr = iperm[r]
        for q in range(indptr[r], indptr[r + 1]):
            pc = iperm[indices[q]]
            if pc < first[pr]:
                first[pr] = pc
            if pr < first[pc]:
                first[pc] = pr
    off = np.zeros(nm + 1, np.int64)
    for i in range(nm):
        off[i + 1] = off[i] + (i - first[i])
    low = np.zeros((off[nm], 6, 6))
    up = np.zeros((off[nm], 6, 6))
    diag = np.zeros((nm, 6, 6))
    for r in range(nm):
        pr = iperm[r]
        for q in range(indptr[r], indptr[r + 1]):
            pc = iperm[indices[q]]
            if pr == pc:
                diag[pr] += data[q]
            elif pr > pc:
                low[off[pr] + pc - first[pr]] += data[q]
            else:
                up[off[pc] + pr - first[pc]] += data[q]
    dinv = np.empty((nm, 6, 6))
    tmp = np.empty((6, 6))
    # Block products of the factorisation, against those of one preconditioned BiCGSTAB
    # iteration (two triangular solves over the profile and two matrix products): the
    # number of iterations a factorisation is worth (kept in `cost`).
    work = 0
    for i in range(nm):
        fi = first[i]
        for j in range(fi, i):
            work += 2 * (j - max(fi, first[j])) + 1
        work += i - fi
    per_it = 2 * (2 * off[nm] + nm) + 2 * indices.shape[0]
    cost = np.array([work / max(per_it, 1)])
    for i in range(nm):
        fi = first[i]
        # U[j, i] for j = first[i] .. i-1: A[j, i] - sum_k L[j, k] U[k, i]
        for j in range(fi, i):
            fj = first[j]
            uji = up[off[i] + j - fi]
            for k in range(max(fi, fj), j):
                _matmul6(low[off[j] + k - fj], up[off[i] + k - fi], uji, -1.0)
        # L[i, j] = (A[i, j] - sum_k L[i, k] U[k, j]) U[j, j]^-1
        for j in range(fi, i):
            fj = first[j]
            lij = low[off[i] + j - fi]
            for k in range(max(fi, fj), j):
                _matmul6(low[off[i] + k - fi], up[off[j] + k - fj], lij, -1.0)
            tmp[:, :] = 0.0
            _matmul6(lij, dinv[j], tmp, 1.0)
            lij[:, :] = tmp
        # U[i, i] = A[i, i] - sum_k L[i, k] U[k, i]
        d = diag[i]
        for k in range(fi, i):
            _matmul6(low[off[i] + k - fi], up[off[i] + k - fi], d, -1.0)
        _inv6(d, dinv[i])
    return perm, iperm, first, off, low, up, dinv, cost


@nb.njit(cache=True)
def jacobi_factor(data, indices, indptr, nm):
    """The block-Jacobi preconditioner in lu_factor's form (a profile of zero width: only
    the inverses of the diagonal blocks), for the large models where a profile LU costs more
    than it saves."""
    perm = np.arange(nm)
    first = np.arange(nm)
    off = np.zeros(nm + 1, np.int64)
    empty = np.zeros((0, 6, 6))
    diag = np.zeros((nm, 6, 6))
    for r in range(nm):
        for q in range(indptr[r], indptr[r + 1]):
            if indices[q] == r:
                diag[r] += data[q]
    dinv = np.empty((nm, 6, 6))
    for i in range(nm):
        _inv6(diag[i], dinv[i])
    return perm, perm.copy(), first, off, empty, empty.copy(), dinv, np.zeros(1)


@nb.njit(cache=True)
def lu_solve(fac, b, out):
    """out (nm, 6) = (L U)^-1 b for the factors of lu_factor (in the original order)."""
    perm, _iperm, first, off, low, up, dinv, _cost = fac
    nm = perm.shape[0]
    y = np.empty((nm, 6))
    for i in range(nm):
        y[i] = b[perm[i]]
    for i in range(nm):
        fi = first[i]
        yi = y[i]
        for j in range(fi, i):
            lij = low[off[i] + j - fi]
            yj = y[j]
            for a in range(6):
                acc = 0.0
                for c in range(6):
                    acc += lij[a, c] * yj[c]
                yi[a] -= acc
    x = y  # in place, backward by columns
    for i in range(nm - 1, -1, -1):
        xi = np.empty(6)
        di = dinv[i]
        for a in range(6):
            acc = 0.0
            for c in range(6):
                acc += di[a, c] * x[i, c]
            xi[a] = acc
        x[i] = xi
        fi = first[i]
        for j in range(fi, i):
            uji = up[off[i] + j - fi]
            for a in range(6):
                acc = 0.0
                for c in range(6):
                    acc += uji[a, c] * xi[c]
                x[j, a] -= acc
    for i in range(nm):
        out[perm[i]] = x[i]


@nb.njit(cache=True)
def bicgstab_lu(data, indices, indptr, fac, b, x0, rtol, maxiter):
    """BiCGSTAB (van der Vorst 1992) on the BSR matrix, right-preconditioned by the LU
    factors `fac` (of this matrix or an earlier one). Returns (x, iterations, converged)."""
    x = x0.copy()
    r = np.empty_like(b)
    _bsr_mv(data, indices, indptr, x, r)
    r = b - r
    bnorm = np.sqrt(np.sum(b * b))
    if bnorm == 0.0:
        return np.zeros_like(b), 0, True
    if np.sqrt(np.sum(r * r)) <= rtol * bnorm:
        return x, 0, True
    rhat = r.copy()
    p = np.zeros_like(b)
    v = np.zeros_like(b)
    ph = np.empty_like(b)
    sh = np.empty_like(b)
    t = np.empty_like(b)
    rho = 1.0
    alpha = 1.0
    omega = 1.0
    for it in range(maxiter):
        rho_new = np.sum(rhat * r)
        if rho_new == 0.0 or omega == 0.0:
            return x, it, False
        beta = (rho_new / rho) * (alpha / omega)
        p = r + beta * (p - omega * v)
        lu_solve(fac, p, ph)
        _bsr_mv(data, indices, indptr, ph, v)
        den = np.sum(rhat * v)
        if den == 0.0:
            return x, it, False
        alpha = rho_new / den
        s = r - alpha * v
        if np.sqrt(np.sum(s * s)) <= rtol * bnorm:
            return x + alpha * ph, it + 1, True
        lu_solve(fac, s, sh)
        _bsr_mv(data, indices, indptr, sh, t)
        tt = np.sum(t * t)
        omega = np.sum(t * s) / tt if tt > 0.0 else 0.0
        x = x + alpha * ph + omega * sh
        r = s - omega * t
        if np.sqrt(np.sum(r * r)) <= rtol * bnorm:
            return x, it + 1, True
        rho = rho_new
    return x, maxiter, False
