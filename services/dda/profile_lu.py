"""Envelope (skyline) factorisations of the DDA system, and conjugate gradients
preconditioned by a cached one.

The matrix of Eq. 20 is block sparse (6 x 6 blocks, one block row per movable block, a
block per contact-coupled pair) and symmetric positive definite (sliding friction is a load
on the right-hand side, as in Shi's DDA; the inertia term c2 M of Eq. 18 keeps it well
conditioned). It is reordered by reverse Cuthill-McKee on the block graph, started at a
pseudo-peripheral node, which gathers the blocks near the diagonal, and factored
A = L D L^T without pivoting, as a scalar envelope whose rows start at whole blocks: each
entry of L is a dot product of two contiguous rows, the loop the compiler vectorises. On
the 211-block brick wall of bench/dda_vs_ntdda.py this took the factorisation from 2.5 to
1.3 ms and a pair of triangular solves from 0.11 to 0.05 ms (against 6 x 6 block loops in
the plain RCM order, one run on this 2-core machine with an OpenFOAM run on its other core).

The factorisation is kept and reused: from one open-close iteration to the next, and from
step to step, the matrix changes in a few contacts only, so the old factors are a
preconditioner under which conjugate gradients converge in a few iterations; when those
iterations cost more than a new factorisation would (its work, counted in iterations), the
factors are rebuilt from the current matrix (solver policy in kernel).
"""

from __future__ import annotations

import numba as nb
import numpy as np

from services.dda.assembly import _bsr_mv


@nb.njit(cache=True)
def _bfs(root, indices, indptr, lev, queue):
    """Breadth-first levels from root over the nodes with lev == -1 (its component): fills
    lev and queue (the component in BFS order); returns the component's size."""
    lev[root] = 0
    queue[0] = root
    n = 1
    head = 0
    while head < n:
        v = queue[head]
        head += 1
        for q in range(indptr[v], indptr[v + 1]):
            w = indices[q]
            if lev[w] == -1:
                lev[w] = lev[v] + 1
                queue[n] = w
                n += 1
    return n


@nb.njit(cache=True)
def _pseudo_peripheral(root, indices, indptr, deg, lev, queue):
    """George and Liu's (1979) pseudo-peripheral node of root's component: from root, the
    least-degree node of the deepest BFS level, again while the depth grows. Starting
    Cuthill-McKee there instead of at a least-degree node cut the profile LDL^T's work by
    39 % on the 211-block brick wall of bench/dda_vs_ntdda.py."""
    n = _bfs(root, indices, indptr, lev, queue)
    depth = lev[queue[n - 1]]
    while True:
        best = queue[n - 1]
        for k in range(n - 1, -1, -1):
            v = queue[k]
            if lev[v] != depth:
                break
            if deg[v] < deg[best]:
                best = v
        for k in range(n):
            lev[queue[k]] = -1
        n = _bfs(best, indices, indptr, lev, queue)
        d2 = lev[queue[n - 1]]
        if d2 <= depth:
            for k in range(n):
                lev[queue[k]] = -1
            return root
        root = best
        depth = d2


@nb.njit(cache=True)
def rcm_order(indices, indptr, nm):
    """Reverse Cuthill-McKee order of the block graph (BSR pattern), each component started
    at a pseudo-peripheral node: perm[new] = old."""
    deg = np.empty(nm, np.int64)
    for r in range(nm):
        deg[r] = indptr[r + 1] - indptr[r]
    seen = np.zeros(nm, np.bool_)
    lev = np.full(nm, -1, np.int64)
    queue = np.empty(nm, np.int64)
    order = np.empty(nm, np.int64)
    n = 0
    by_deg = np.argsort(deg, kind="mergesort")
    nbuf = np.empty(nm, np.int64)
    for s in range(nm):
        if seen[by_deg[s]]:
            continue
        root = _pseudo_peripheral(by_deg[s], indices, indptr, deg, lev, queue)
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
        for k in range(head):  # this component's nodes leave the search of the others
            lev[order[k]] = -2
    perm = order[::-1].copy()
    return perm


@nb.njit(cache=True)
def _block_profile(indices, indptr, nm, perm):
    """iperm and, per block row i of the permuted matrix, the first block column of its
    profile (the first nonzero block of row i, or of column i by symmetry)."""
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
    return iperm, first


@nb.njit(cache=True, fastmath=True, inline="always")
def _dot(a, b):
    """a . b over a's length (b at least as long): non-negative indices only, so the loop
    vectorises."""
    acc = 0.0
    for t in range(a.shape[0]):
        acc += a[t] * b[t]
    return acc


@nb.njit(cache=True, fastmath=True)
def _envelope_ldl(data, indices, indptr, nm, iperm, first_block):
    """Scalar envelope (skyline) LDL^T of the symmetric BSR matrix in the order iperm, with
    the profile of first_block widened to whole 6 x 6 blocks: row s = 6 i + a of L holds the
    columns 6 first_block[i] .. s - 1, stored contiguously at off[s], so every update is a
    dot product of two contiguous rows (the loop the compiler vectorises). Returns
    (first, off, low, dinv, multiply-adds)."""
    n = 6 * nm
    first = np.empty(n, np.int64)
    off = np.zeros(n + 1, np.int64)
    for i in range(nm):
        for a in range(6):
            s = 6 * i + a
            first[s] = 6 * first_block[i]
            off[s + 1] = off[s] + (s - first[s])
    low = np.zeros(off[n])
    diag = np.zeros(n)
    for r in range(nm):  # the lower triangle of A, scattered into the rows of L
        pr = iperm[r]
        for q in range(indptr[r], indptr[r + 1]):
            pc = iperm[indices[q]]
            if pc > pr or pc < first_block[pr]:  # upper triangle, or outside the profile
                continue
            blk = data[q]
            for a in range(6):
                s = 6 * pr + a
                base = off[s] - first[s] + 6 * pc
                for b in range(6):
                    t = 6 * pc + b
                    if t < s:
                        low[base + b] += blk[a, b]
                    elif t == s:
                        diag[s] += blk[a, b]
    dinv = np.empty(n)
    work = 0
    for s in range(n):
        fs = first[s]
        row = low[off[s]:off[s + 1]]  # row[j - fs] is L[s, j] (W[s, j] = L[s, j] D_j, built)
        for j in range(fs, s):
            fj = first[j]
            k0 = max(fs, fj)
            row[j - fs] -= _dot(row[k0 - fs:j - fs], low[off[j] + k0 - fj:off[j + 1]])
            work += j - k0
        d = diag[s]
        dj = dinv[fs:s]
        for t in range(s - fs):
            w = row[t]
            lj = w * dj[t]
            d -= w * lj
            row[t] = lj
        work += 2 * (s - fs)
        dinv[s] = 1.0 / d
    return first, off, low, dinv, work


@nb.njit(cache=True)
def _factors(data, indices, indptr, nm, perm, iperm, first_block):
    first, off, low, dinv, work = _envelope_ldl(data, indices, indptr, nm, iperm, first_block)
    # one preconditioned CG iteration: the matrix product (36 per stored block) and the two
    # triangular solves (two multiply-adds per stored entry of L, one per pivot)
    per_it = 2 * off[6 * nm] + 6 * nm + 36 * indices.shape[0]
    cost = np.array([work / max(float(per_it), 1.0)])
    return perm, iperm, first, off, low, dinv, cost


@nb.njit(cache=True)
def jacobi_factor(data, indices, indptr, nm):
    """The block-Jacobi preconditioner in ldl_factor's form (a profile of one block: the
    LDL^T of the diagonal blocks only), for the large models where a wider profile costs
    more than it saves."""
    perm = np.arange(nm)
    return _factors(data, indices, indptr, nm, perm, perm.copy(), perm.copy())


@nb.njit(cache=True)
def ldl_factor(data, indices, indptr, nm):
    """Envelope LDL^T of the symmetric BSR matrix (its lower triangle is read) in reverse
    Cuthill-McKee order: A = L D L^T, L unit lower, D diagonal, no pivoting (the matrix is
    symmetric positive definite). Returned as (perm, iperm, first, off, low, dinv, cost):
    perm[new] = old block, first[s] the first column of scalar row s of L and off[s] the
    start of L[s, first[s]:s] in low, dinv = 1 / D, cost[0] the factorisation's work counted
    in preconditioned CG iterations (both in multiply-adds)."""
    perm = rcm_order(indices, indptr, nm)
    iperm, first_block = _block_profile(indices, indptr, nm, perm)
    return _factors(data, indices, indptr, nm, perm, iperm, first_block)


@nb.njit(cache=True, fastmath=True)
def lu_solve(fac, b, out):
    """out (nm, 6) = (L D L^T)^-1 b for factors in ldl_factor's form (in the original
    order)."""
    perm, _iperm, first, off, low, dinv, _cost = fac
    nm = perm.shape[0]
    n = 6 * nm
    y = np.empty(n)
    for i in range(nm):
        for a in range(6):
            y[6 * i + a] = b[perm[i], a]
    for s in range(n):  # L y = b
        y[s] -= _dot(low[off[s]:off[s + 1]], y[first[s]:s])
    for s in range(n):  # D z = y
        y[s] *= dinv[s]
    for s in range(n - 1, -1, -1):  # L^T x = z, by columns
        row = low[off[s]:off[s + 1]]
        ys = y[first[s]:s]
        xs = y[s]
        for t in range(row.shape[0]):
            ys[t] -= row[t] * xs
    for i in range(nm):
        for a in range(6):
            out[perm[i], a] = y[6 * i + a]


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
