"""Block profile (skyline) factorisations of the DDA system, and Krylov solvers
preconditioned by a cached one.

The matrix of Eq. 20 is block sparse (6 x 6 blocks, one block row per movable block, a
block per contact-coupled pair). It is reordered by reverse Cuthill-McKee on the block
graph, which gathers the blocks near the diagonal, and factored A = L D L^T without
pivoting between blocks (the system is symmetric positive definite: sliding friction is a
load on the right-hand side, as in Shi's DDA); the 6 x 6 pivot blocks are inverted by
Gauss-Jordan with partial pivoting.
The inertia term c2 M of Eq. 18 keeps every pivot block well away from singular.

The factorisation is kept and reused: from one open-close iteration to the next, and from
step to step, the matrix changes in a few contacts only, so the old factors are a
preconditioner under which conjugate gradients converge in a few iterations; when those
iterations cost more than a new factorisation would (its work, counted in iterations), the
factors are rebuilt from the current matrix (solver policy in kernel).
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


@nb.njit(cache=True, inline="always")
def _sub_abt6(a, b, out):
    """out -= a @ b^T for 6 x 6 blocks (one accumulated sum per entry)."""
    for i in range(6):
        for j in range(6):
            acc = 0.0
            for k in range(6):
                acc += a[i, k] * b[j, k]
            out[i, j] -= acc


@nb.njit(cache=True)
def jacobi_factor(data, indices, indptr, nm):
    """The block-Jacobi preconditioner in ldl_factor's form (a profile of zero width: only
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
    """out (nm, 6) = (L U)^-1 b for factors in ldl_factor's form, U = D L^T (in the original
    order)."""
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
    xi = np.empty(6)
    for i in range(nm - 1, -1, -1):
        di = dinv[i]
        for a in range(6):
            acc = 0.0
            for c in range(6):
                acc += di[a, c] * x[i, c]
            xi[a] = acc
        for a in range(6):
            x[i, a] = xi[a]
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
def ldl_factor(data, indices, indptr, nm):
    """Block profile LDL^T of the symmetric BSR matrix (its lower triangle is read), in RCM
    order: A = L D L^T, L unit lower, D block diagonal. Returned in lu_factor's form (perm,
    iperm, first, off, low, up, dinv, cost): first[i] the first block column of row i (and
    block row of column i) in the profile, off[i] the start of row i's blocks in low
    (L[i, first[i]:i]) and of column i's in up (U[first[i]:i, i], U = D L^T, so
    U[j, i] = D_j L[i, j]^T), dinv the inverses of D's blocks, cost[0] the factorisation's
    work counted in preconditioned iterations (two triangular solves and a matrix product
    each)."""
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
    diag = np.zeros((nm, 6, 6))
    for r in range(nm):
        pr = iperm[r]
        for q in range(indptr[r], indptr[r + 1]):
            pc = iperm[indices[q]]
            if pr == pc:
                diag[pr] += data[q]
            elif pr > pc:
                low[off[pr] + pc - first[pr]] += data[q]
    dinv = np.empty((nm, 6, 6))
    maxw = 0
    for i in range(nm):
        maxw = max(maxw, i - first[i])
    w = np.empty((maxw + 1, 6, 6))  # row i of L D (unscaled), as it is built
    for i in range(nm):
        fi = first[i]
        oi = off[i]
        for j in range(fi, i):
            fj = first[j]
            oj = off[j]
            # W[i, j] = A[i, j] - sum_k W[i, k] L[j, k]^T
            wij = w[j - fi]
            for a in range(6):
                for b in range(6):
                    wij[a, b] = low[oi + j - fi, a, b]
            for k in range(max(fi, fj), j):
                _sub_abt6(w[k - fi], low[oj + k - fj], wij)
            # L[i, j] = W[i, j] D_j^-1
            for a in range(6):
                for b in range(6):
                    acc = 0.0
                    for c in range(6):
                        acc += wij[a, c] * dinv[j, c, b]
                    low[oi + j - fi, a, b] = acc
        # D_i = A[i, i] - sum_k W[i, k] L[i, k]^T
        d = diag[i]
        for k in range(fi, i):
            _sub_abt6(w[k - fi], low[oi + k - fi], d)
        _inv6(d, dinv[i])
    # work in multiply-adds: a 6 x 6 block product is 216 (the updates of W, L = W D^-1, D
    # and U = D L^T below), a block times a 6-vector 36; one preconditioned CG iteration is
    # a matrix product (every stored block) and the two triangular solves with D^-1
    work = 0
    for i in range(nm):
        fi = first[i]
        for j in range(fi, i):
            work += (j - max(fi, first[j])) + 1
        work += 2 * (i - fi)
    per_it = (2 * off[nm] + nm) + indices.shape[0]
    cost = np.array([216.0 * work / max(36.0 * per_it, 1.0)])
    # the upper factor U[j, i] = D_j L[i, j]^T, stored at (off[i] + j - first[i])
    up = np.empty_like(low)
    for i in range(nm):
        fi = first[i]
        for j in range(fi, i):
            p = off[i] + j - fi
            for a in range(6):
                for b in range(6):
                    acc = 0.0
                    for c in range(6):
                        acc += diag[j, a, c] * low[p, b, c]
                    up[p, a, b] = acc
    return perm, iperm, first, off, low, up, dinv, cost


@nb.njit(cache=True)
def pcg_lu(data, indices, indptr, fac, b, x0, rtol, maxiter):
    """Conjugate gradients on the symmetric positive definite BSR matrix, preconditioned by
    the factors `fac` (ldl_factor of this matrix or an earlier one, or jacobi_factor): both
    symmetric positive definite. Returns (x, iterations, converged)."""
    nm = b.shape[0]
    x = x0.copy()
    r = np.empty_like(b)
    _bsr_mv(data, indices, indptr, x, r)
    bnorm = 0.0
    rnorm = 0.0
    for i in range(nm):
        for a in range(6):
            r[i, a] = b[i, a] - r[i, a]
            bnorm += b[i, a] * b[i, a]
            rnorm += r[i, a] * r[i, a]
    bnorm = np.sqrt(bnorm)
    if bnorm == 0.0:
        return np.zeros_like(b), 0, True
    tol = rtol * bnorm
    if np.sqrt(rnorm) <= tol:
        return x, 0, True
    z = np.empty_like(b)
    lu_solve(fac, r, z)
    p = z.copy()
    q = np.empty_like(b)
    rz = np.sum(r * z)
    for it in range(maxiter):
        _bsr_mv(data, indices, indptr, p, q)
        pq = np.sum(p * q)
        if pq <= 0.0:
            return x, it, False
        alpha = rz / pq
        rnorm = 0.0
        for i in range(nm):
            for a in range(6):
                x[i, a] += alpha * p[i, a]
                r[i, a] -= alpha * q[i, a]
                rnorm += r[i, a] * r[i, a]
        if np.sqrt(rnorm) <= tol:
            return x, it + 1, True
        lu_solve(fac, r, z)
        rz_new = np.sum(r * z)
        beta = rz_new / rz
        rz = rz_new
        for i in range(nm):
            for a in range(6):
                p[i, a] = z[i, a] + beta * p[i, a]
    return x, maxiter, False
