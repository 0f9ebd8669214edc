"""The DDA time stepper compiled whole (numba): `advance` runs every sub-step of an interval
without returning to Python, so a small model costs what its arithmetic costs.

One sub-step of size h (Shi 1992; paper Eq. 16-21), as solver.DdaModel documents it:
contacts within the range are found at the start and take over their history (joints);
the Newmark form of Eq. 18 plus the contact springs is solved and the contacts judged again
until no contact opens or closes; the bonds are checked on that solution; the step is cut
when the iteration does not settle or a vertex would move too far; then accelerations,
velocities, vertices and stresses are updated.

Linear solves (policy in `_solve`): the system is symmetric positive definite (sliding
friction is a right-hand side load, as in Shi's DDA). Up to DENSE_LIMIT unknowns the
envelope LDL^T of every matrix (a direct solve); up to `n_direct` movable blocks
conjugate gradients preconditioned by an envelope LDL^T that is kept from solve to solve and
rebuilt once the iterations under it cost more than a quarter of the factorisation's own
work (profile_lu counts both in multiply-adds; of the thresholds 0.1, 0.15, 0.25, 0.5 and 1,
0.25 was fastest on the 69- and 211-block brick walls of bench/dda_vs_ntdda.py: 1.77 ms a
step at 211 against 1.98 at 0.5 and 2.70 at 1, measured with the block-profile factors that
came before the envelope ones and not measured again since); above, conjugate gradients with the
block-Jacobi preconditioner, falling back to the profile factors when it does not converge.

Parameters come in two arrays (PF floats, PI ints, indices below); the state arrays are
changed in place; the contact history, the last sub-step's contacts and the cached factors
are returned.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from services.dda.assembly import assemble_bsr, contact_gaps, contact_rhs, contact_vectors
from services.dda.blocks import block_system, move_vertices, vertex_displacements
from services.dda.contact import (
    C_BE,
    C_BV,
    C_D0,
    C_EDG,
    C_L,
    C_NX,
    C_NY,
    C_PX,
    C_PY,
    C_T,
    C_VTX,
    _dedupe_vv,
    _narrow,
    block_boxes,
    broad_phase,
)
from services.dda.geometry import all_moments, point_in_polygon
from services.dda.joints import (
    LOCK,
    LOST,
    OPEN,
    SLIDE,
    bond_failures,
    effective_mass,
    judge_contacts,
    match_history,
    pair_frames,
    take_history,
)
from services.dda.loads import _vertex_forces
from services.dda.profile_lu import jacobi_factor, ldl_factor, lu_solve, pcg_lu

# PF: float parameters.
(F_KN, F_KS, F_MU, F_COH, F_TEN, F_DT_MAX, F_DT_MIN, F_ALLOWED, F_EPS, F_RNG, F_SIN_TOL,
 F_GROWTH, F_VRATIO, F_ZETA, F_MATCH_TOL, F_PEN_MAX) = range(16)
N_PF = 16
# PI: int parameters.
I_MAXIT, I_IMPACTS, I_REITERATE, I_SETTLING, I_DENSE_LIMIT, I_N_DIRECT, I_MAXKRYLOV = range(7)
N_PI = 7
MAX_KRYLOV = 500  # BiCGSTAB iterations before a solve counts as not converged
# Stats counters.
(S_SUBSTEPS, S_CUTS, S_ITERATIONS, S_NONCONVERGED, S_STATE_CHANGES, S_BONDS_BROKEN,
 S_TRANSFERS, S_IMPACT_STEPS, S_FACTORIZATIONS, S_KRYLOV, S_SHEAR_CHANGES) = range(11)
STAT_NAMES = ("substeps", "cuts", "iterations", "nonconverged", "state_changes",
              "bonds_broken", "transfers", "impact_steps", "factorizations",
              "krylov_iterations", "shear_changes")
# Status of `advance`, and the kinds of failure in its info array [kind, block a, block b,
# value, limit]: a vertex moving too far at the smallest step, a contact penetrating too
# deep at the smallest step, a block passing through another.
OK, FAILED = 0, 1
FAIL_DISPLACEMENT, FAIL_PENETRATION, FAIL_PASS_THROUGH = 1, 2, 3

DENSE_LIMIT = 96  # unknowns up to which a dense LU is used
ITER_RTOL = 1e-9  # relative residual of the iterative solves (D to about 1e-9)
REFACTOR_ITERATIONS = 4  # least CG iterations a cached factorisation is given before a rebuild
MAX_OPEN_CLOSE_CUTS = 4
# Impacts (solver docstring): largest omega h of an impact step, slowest impact approach
# (m/s), and the fraction of the impact step below which an expected closing or opening is
# left to the next step.
IMPACT_OMEGA_H = 0.05
IMPACT_SPEED_MIN = 1e-3
IMPACT_EVENT_MIN = 0.05
SHI = (0.5, 1.0)
TRAPEZOIDAL = (0.25, 0.5)


@nb.njit(cache=True)
def detect(verts, voff, cvx, fixed, rng, sin_tol):
    """All vertex-edge contacts within rng (contact module): (fo, io, key) sorted by key, and
    the broad phase's block pairs."""
    nv = verts.shape[0]
    box = block_boxes(verts, voff)
    pairs = broad_phase(box, fixed, rng)
    cap = max(64, 4 * nv)
    while True:
        fo, io, n = _narrow(verts, voff, cvx, pairs, box, rng, sin_tol, cap)
        if n >= 0:
            break
        cap *= 4
    fo = fo[:n]
    io = io[:n]
    keep = _dedupe_vv(fo, io, n, nv)
    idx = np.flatnonzero(keep)
    fo = fo[idx]
    io = io[idx]
    key = io[:, C_VTX] * nv + io[:, C_EDG]
    order = np.argsort(key, kind="mergesort")
    return fo[order], io[order], key[order], pairs


@nb.njit(cache=True)
def deep_vertex(verts, voff, pairs, limit):
    """A vertex inside another block deeper than `limit` (a block passing through another,
    its contact lost): (its block, the other block, depth), or (-1, -1, 0)."""
    for k in range(pairs.shape[0]):
        for side in range(2):
            a = pairs[k, side]
            b = pairs[k, 1 - side]
            poly = verts[voff[b]:voff[b + 1]]
            nbv = poly.shape[0]
            for v in range(voff[a], voff[a + 1]):
                px, py = verts[v, 0], verts[v, 1]
                if not point_in_polygon(px, py, poly):
                    continue
                depth = math.inf
                for e in range(nbv):
                    x0, y0 = poly[e, 0], poly[e, 1]
                    ex = poly[(e + 1) % nbv, 0] - x0
                    ey = poly[(e + 1) % nbv, 1] - y0
                    ll = ex * ex + ey * ey
                    tq = min(1.0, max(0.0, ((px - x0) * ex + (py - y0) * ey) / ll))
                    dx = px - x0 - tq * ex
                    dy = py - y0 - tq * ey
                    depth = min(depth, math.sqrt(dx * dx + dy * dy))
                if depth > limit:
                    return a, b, depth
    return -1, -1, 0.0


@nb.njit(cache=True)
def _newmark(h, scheme):
    beta = scheme[0]
    return 1.0 / (beta * h * h), 1.0 / (beta * h), 0.5 / beta - 1.0


@nb.njit(cache=True)
def _normal_speed(gn, bv, be, v):
    m = bv.shape[0]
    out = np.zeros(m)
    for c in range(m):
        acc = 0.0
        for r in range(6):
            acc += gn[c, r] * v[bv[c], r] + gn[c, 6 + r] * v[be[c], r]
        out[c] = acc
    return out


@nb.njit(cache=True)
def _solve(kd, gn, gs, ann, ass, bv, be, midx, rhs, x0, pi, stats, fac, fac_ok):
    """D (nm, 6) of Eq. 20, a symmetric positive definite system (policy in the module
    docstring). Returns (D, fac, fac_ok)."""
    nm = kd.shape[0]
    if nm == 0:
        return np.zeros((0, 6)), fac, fac_ok
    data, indices, indptr, _diag = assemble_bsr(kd, gn, gs, ann, ass, np.zeros(ann.shape[0]),
                                                bv, be, midx)
    b = np.ascontiguousarray(rhs)
    if 6 * nm <= pi[I_DENSE_LIMIT]:  # small: factor every time, a direct solve
        fac = ldl_factor(data, indices, indptr, nm)
        x = np.empty((nm, 6))
        lu_solve(fac, b, x)
        return x, fac, False
    if nm > pi[I_N_DIRECT]:
        jac = jacobi_factor(data, indices, indptr, nm)
        x, its, ok = pcg_lu(data, indices, indptr, jac, b, x0, ITER_RTOL, pi[I_MAXKRYLOV])
        stats[S_KRYLOV] += its
        if ok:
            return x, fac, fac_ok
        fac_ok = False
    fresh = not fac_ok
    if fresh:
        fac = ldl_factor(data, indices, indptr, nm)
        fac_ok = True
        stats[S_FACTORIZATIONS] += 1
    worth = max(fac[6][0], float(REFACTOR_ITERATIONS))
    maxit = pi[I_MAXKRYLOV] if fresh else np.int64(worth) + 1
    x, its, ok = pcg_lu(data, indices, indptr, fac, b, x0, ITER_RTOL, maxit)
    stats[S_KRYLOV] += its
    if ok:
        if its > 0.25 * worth:  # aged: rebuild at the next solve (0.25: measured best)
            fac_ok = False
        return x, fac, fac_ok
    if fresh:
        return x, fac, fac_ok
    # the old factors did not do: rebuild them from this matrix and solve again
    fac = ldl_factor(data, indices, indptr, nm)
    stats[S_FACTORIZATIONS] += 1
    x, its, ok = pcg_lu(data, indices, indptr, fac, b, x0, ITER_RTOL, pi[I_MAXKRYLOV])
    stats[S_KRYLOV] += its
    return x, fac, True


@nb.njit(cache=True)
def _damper(h, scheme, gn, bv, be, coef, vel, acc, fixed):
    m = bv.shape[0]
    if m == 0 or coef.shape[0] == 0:
        return np.zeros(m), np.zeros(m)
    beta, gamma = scheme
    _c2, c1, c0 = _newmark(h, scheme)
    vconst = vel + h * (1 - gamma) * acc - gamma * h * (c1 * vel + c0 * acc)
    for b in range(fixed.shape[0]):
        if fixed[b]:
            vconst[b] = 0.0
    return coef * (gamma / (beta * h)), coef * _normal_speed(gn, bv, be, vconst)


@nb.njit(cache=True)
def _attempt(h, kd, rhs0, fo, io, gn, gs, dn, rn_damp, state0, ds0, sgn0, bond0, gap0,
             vel, mov, midx, bond_length, pf, pi, stats, fac, fac_ok):
    """Open-close iteration at step h, then the bonds on its solution."""
    kn = pf[F_KN]
    ks = pf[F_KS]
    mu = pf[F_MU]
    d0 = fo[:, C_D0]
    bv = io[:, C_BV]
    be = io[:, C_BE]
    m = state0.shape[0]
    state, sgn = state0.copy(), sgn0.copy()
    bond, gap = bond0.copy(), gap0.copy()
    broke = np.zeros(m, np.int8)
    nm = mov.shape[0]
    dm = np.zeros((nm, 6))
    d = d0.copy()
    dsi = np.zeros(m)
    new, nsgn = state.copy(), sgn.copy()
    any_bond = False
    for c in range(m):
        if bond[c] >= 0:
            any_bond = True
            break
    for it in range(pi[I_MAXIT]):
        stats[S_ITERATIONS] += 1
        ann = np.zeros(m)
        ass = np.zeros(m)
        rn = np.zeros(m)
        rs = np.zeros(m)
        for c in range(m):
            st = state[c]
            if st > OPEN:
                ann[c] = kn + dn[c]
                rn[c] = kn * (d0[c] - gap[c]) + rn_damp[c]
            if st == LOCK:
                ass[c] = ks
                rs[c] = ks * ds0[c]
            elif st == SLIDE:
                # Shi's sliding friction: mu N along the slip, N = P max(-d, 0) with the gap d
                # of the last solve (the step's start in its first one), a load on the
                # right-hand side, so the system stays symmetric
                rs[c] = sgn[c] * mu * kn * max(-d[c], 0.0)
        rhs = rhs0.copy()
        contact_rhs(gn, gs, rn, rs, bv, be, midx, rhs)
        if it == 0:
            guess = np.empty((nm, 6))
            for k in range(nm):
                guess[k] = h * vel[mov[k]]
        else:
            guess = dm
        dm, fac, fac_ok = _solve(kd, gn, gs, ann, ass, bv, be, midx, rhs, guess, pi, stats,
                                 fac, fac_ok)
        d, dsi = contact_gaps(gn, gs, d0, dm, bv, be, midx)
        new, nsgn, n_oc, n_sh, n_start = judge_contacts(state, sgn, bond, d, dsi, ds0, kn, ks,
                                                        mu, pf[F_EPS])
        stats[S_STATE_CHANGES] += n_oc + n_sh
        stats[S_SHEAR_CHANGES] += n_sh
        if n_oc == 0 and (n_start == 0 or pi[I_REITERATE] == 0):
            nbroke = 0
            if any_bond:
                nbroke = bond_failures(new, nsgn, bond, gap, d, dsi, ds0, bond_length, kn, ks,
                                       mu, pf[F_COH], pf[F_TEN], broke)
            if nbroke == 0:
                return True, dm, state, sgn, new, nsgn, bond, gap, broke, d, dsi, fac, fac_ok
            stats[S_STATE_CHANGES] += nbroke
        state, sgn = new, nsgn
    return False, dm, state, sgn, new, nsgn, bond, gap, broke, d, dsi, fac, fac_ok


@nb.njit(cache=True)
def _substep(h, verts, voff, cvx, fixed, rho, emat, mov, midx, cen, rot, vel, acc, stress,
             hist, bond_length, bond_failed_t, bond_mode, vloads, pi0, pi1, pt, plen,
             pressure, accel, tt, pf, pi, stats, fac, fac_ok):
    """One sub-step of at most h. Returns (status, h taken, failure info, history, last,
    fac, fac_ok)."""
    (hkey, hpair, hpt, hnp, hstate, hsgn, htref, hstretch, hbond, hgap, himp) = hist
    nb_ = voff.shape[0] - 1
    settling = pi[I_SETTLING] != 0
    fo, io, key, pairs = detect(verts, voff, cvx, fixed, pf[F_RNG], pf[F_SIN_TOL])
    m = key.shape[0]
    info = np.zeros(5)
    da, db, depth = deep_vertex(verts, voff, pairs, pf[F_PEN_MAX])
    if da >= 0:
        info[0], info[1], info[2], info[3], info[4] = (FAIL_PASS_THROUGH, da, db, depth,
                                                       pf[F_PEN_MAX])
        z8 = np.zeros(m, np.int8)
        zf = np.zeros(m)
        return (FAILED, h, info, hist, (fo, io, z8, z8, zf, zf, zf, np.full(m, -1, np.int64),
                                        zf), fac, fac_ok)
    bv = io[:, C_BV].copy()
    be = io[:, C_BE].copy()
    pair, npair = pair_frames(bv, be, fo[:, C_NX].copy(), fo[:, C_NY].copy(), nb_)
    pts = np.empty((m, 2))
    for c in range(m):
        pts[c, 0] = fo[c, C_PX]
        pts[c, 1] = fo[c, C_PY]
    src, exact, used = match_history(key, pair, pts, npair, hkey, hpair, hpt, hnp,
                                     pf[F_MATCH_TOL])
    for c in range(m):
        if src[c] >= 0 and not exact[c]:
            stats[S_TRANSFERS] += 1
    fo_t = fo[:, C_T].copy()
    fo_l = fo[:, C_L].copy()
    state0, sgn0, ds0, bond0, gap0 = take_history(src, exact, npair, fo_t, fo_l, hstate, hsgn,
                                                  htref, hstretch, hnp, hbond, hgap)
    imp0 = np.full(m, -1.0)
    for c in range(m):
        if src[c] >= 0:
            imp0[c] = himp[src[c]]
    t = tt[0]
    for q in range(hbond.shape[0]):  # bonds whose contact left the search range
        if not used[q] and hbond[q] >= 0:
            bond_failed_t[hbond[q]] = t
            bond_mode[hbond[q]] = LOST
    mom = all_moments(verts, voff)
    cen_now = np.ascontiguousarray(mom[:, 1:3])
    edge = io[:, C_EDG]
    ex = np.empty(m)
    ey = np.empty(m)
    for c in range(m):
        ex[c] = verts[edge[c], 0]
        ey[c] = verts[edge[c], 1]
    gn, gs = contact_vectors(fo_t, fo_l, fo[:, C_NX].copy(), fo[:, C_NY].copy(),
                             pts[:, 0].copy(), pts[:, 1].copy(), bv, be, cen_now, ex, ey)
    # loads on the current geometry
    vl = vloads.copy()
    if pressure.shape[0]:
        vl += _vertex_forces(verts, pi0, pi1, pt, plen, pressure, verts.shape[0])
    # impacts
    scheme = SHI
    coef = np.zeros(0)
    impacts = pi[I_IMPACTS] != 0 and not settling and m > 0
    vn = np.zeros(m)
    vimp = np.zeros(m)
    omega = np.zeros(m)
    if impacts:
        mc = effective_mass(gn, bv, be, midx, mom, rho)
        gmag = math.sqrt(accel[0] ** 2 + accel[1] ** 2)
        coef = 2.0 * pf[F_ZETA] * np.sqrt(pf[F_KN] * mc)
        vn = _normal_speed(gn, bv, be, vel)
        hot = False
        w_max = 0.0
        t_ev = math.inf
        for c in range(m):
            omega[c] = math.sqrt(pf[F_KN] / max(mc[c], 1e-300))
            vimp[c] = max(gmag / omega[c], IMPACT_SPEED_MIN)
            d0c = fo[c, C_D0]
            in_imp = imp0[c] >= 0.0 and state0[c] > OPEN
            closing = state0[c] == OPEN and d0c + vn[c] * h < 0.0 and -vn[c] > vimp[c]
            if in_imp or closing:
                hot = True
                w_max = max(w_max, omega[c])
                if closing and d0c > 0.0:
                    t_ev = min(t_ev, d0c / -vn[c])
                if in_imp and d0c < 0.0 and vn[c] > 0.0:
                    t_ev = min(t_ev, -d0c / vn[c])
        if hot:
            scheme = TRAPEZOIDAL
            h_lim = IMPACT_OMEGA_H / w_max
            if IMPACT_EVENT_MIN * h_lim < t_ev < h_lim:
                h_lim = t_ev
            if h > h_lim:
                h = max(h_lim, pf[F_DT_MIN])
                tt[1] = h
    oc_cuts = 0
    allowed = pf[F_ALLOWED]
    status = OK
    while True:
        c2, c1, c0 = _newmark(h, scheme)
        kd, rhs0 = block_system(verts, voff, mom, rho, emat, stress, vel, acc, vl, accel, mov,
                                c2, c1, c0)
        dn, rn_damp = _damper(h, scheme, gn, bv, be, coef, vel, acc, fixed)
        (ok, dm, st_used, sg_used, st_next, sg_next, bond, gap, broke, d, dsi, fac,
         fac_ok) = _attempt(h, kd, rhs0, fo, io, gn, gs, dn, rn_damp, state0, ds0, sgn0,
                            bond0, gap0, vel, mov, midx, bond_length, pf, pi, stats, fac,
                            fac_ok)
        dfull = np.zeros((nb_, 6))
        for k in range(mov.shape[0]):
            dfull[mov[k]] = dm[k]
        umax = vertex_displacements(verts, voff, mom, dfull, mov)
        pen = 0.0
        worst = -1
        for c in range(m):
            if st_used[c] > OPEN and -d[c] > pen:
                pen = -d[c]
                worst = c
        deep = pen > pf[F_PEN_MAX]
        if ok and umax <= allowed and not deep:
            break
        if not ok and umax <= allowed and not deep and oc_cuts >= MAX_OPEN_CLOSE_CUTS:
            stats[S_NONCONVERGED] += 1
            break
        if h <= pf[F_DT_MIN] * (1 + 1e-9):
            if not ok and not deep:
                stats[S_NONCONVERGED] += 1
                break
            status = FAILED
            if deep:
                info[0], info[1], info[2] = FAIL_PENETRATION, bv[worst], be[worst]
                info[3], info[4] = pen, pf[F_PEN_MAX]
            else:
                info[0], info[3], info[4] = FAIL_DISPLACEMENT, umax, allowed
            break
        stats[S_CUTS] += 1
        if not ok and not deep:
            oc_cuts += 1
            h_new = h / 3.0
        elif deep:
            h_new = h / 3.0
        else:
            h_new = h * max(0.1, min(0.5, 0.9 * allowed / umax))
        h = max(h_new, pf[F_DT_MIN])
        tt[1] = h
    if status == FAILED:
        return status, h, info, hist, (fo, io, state0, sgn0, d, dsi, ds0, bond0,
                                       gap0), fac, fac_ok
    # impact flags for the next step
    imp = np.full(m, -1.0)
    if impacts:
        for c in range(m):
            closed = st_next[c] > OPEN
            if not closed:
                continue
            if imp0[c] >= 0.0 and t - imp0[c] < 4.0 * math.pi / omega[c]:
                imp[c] = imp0[c]
            elif state0[c] == OPEN and -vn[c] > vimp[c]:
                imp[c] = t
        stats[S_IMPACT_STEPS] += 1 if scheme[0] == TRAPEZOIDAL[0] else 0
    # Newmark update
    gamma = scheme[1]
    c2, c1, c0 = _newmark(h, scheme)
    vr = pf[F_VRATIO]
    for k in range(mov.shape[0]):
        b = mov[k]
        for r in range(6):
            a_new = c2 * dm[k, r] - c1 * vel[b, r] - c0 * acc[b, r]
            v_new = vel[b, r] + h * ((1.0 - gamma) * acc[b, r] + gamma * a_new)
            vel[b, r] = vr * v_new
            acc[b, r] = vr * a_new
    move_vertices(verts, voff, mom, dfull, mov)
    for k in range(mov.shape[0]):
        b = mov[k]
        cen[b, 0] += dm[k, 0]
        cen[b, 1] += dm[k, 1]
        rot[b] += dm[k, 2]
        for i in range(3):
            acc_s = 0.0
            for j in range(3):
                acc_s += emat[b, i, j] * dm[k, 3 + j]
            stress[b, i] += acc_s
    # history for the next step (states judged on this solution)
    kn = pf[F_KN]
    ks = pf[F_KS]
    n_keep = 0
    for c in range(m):
        if st_next[c] > OPEN:
            n_keep += 1
    nk = np.empty(n_keep, np.int64)
    npr = np.empty(n_keep, np.int64)
    npt = np.empty((n_keep, 2))
    nnp = np.empty((n_keep, 2))
    nst = np.empty(n_keep, np.int8)
    nsg = np.empty(n_keep, np.int8)
    ntr = np.empty(n_keep)
    nsr = np.empty(n_keep)
    nbd = np.empty(n_keep, np.int64)
    ngp = np.empty(n_keep)
    nim = np.empty(n_keep)
    q = 0
    vtx = io[:, C_VTX]
    for c in range(m):
        if st_next[c] <= OPEN:
            continue
        if st_used[c] == SLIDE:
            stretch = sg_used[c] * pf[F_MU] * max(-kn * d[c], 0.0) / ks
        else:
            stretch = ds0[c] + dsi[c]
        nk[q] = key[c]
        npr[q] = pair[c]
        npt[q, 0] = verts[vtx[c], 0]
        npt[q, 1] = verts[vtx[c], 1]
        nnp[q, 0] = npair[c, 0]
        nnp[q, 1] = npair[c, 1]
        nst[q] = st_next[c]
        nsg[q] = sg_next[c]
        ntr[q] = fo_t[c] + (dsi[c] - stretch) / fo_l[c]
        nsr[q] = stretch
        nbd[q] = bond[c]
        ngp[q] = gap[c]
        nim[q] = imp[c]
        q += 1
    t_end = t + h
    for c in range(m):
        if broke[c] != 0:
            bond_failed_t[bond0[c]] = t_end
            bond_mode[bond0[c]] = broke[c]
            stats[S_BONDS_BROKEN] += 1
    stats[S_SUBSTEPS] += 1
    tt[0] = t_end
    return (status, h, info, (nk, npr, npt, nnp, nst, nsg, ntr, nsr, nbd, ngp, nim),
            (fo, io, st_used, sg_used, d, dsi, ds0, bond, gap), fac, fac_ok)


@nb.njit(cache=True)
def advance(duration, verts, voff, cvx, fixed, rho, emat, mov, midx, cen, rot, vel, acc,
            stress, hist, bond_length, bond_failed_t, bond_mode, vloads, pi0, pi1, pt, plen,
            pressure, accel, tt, pf, pi, stats, last, fac, fac_ok):
    """Advance exactly by `duration` (tt = [t, h] in place; h grows back by the growth
    factor after a cut). Returns (status, info, h, history, last, fac, fac_ok): status
    FAILED, with info [kind, block a, block b, value, limit], when a step at the smallest dt
    still moved a vertex too far or let a contact penetrate too deep, or a block is found
    inside another."""
    t_end = tt[0] + duration
    remaining = duration
    while remaining > 1e-12 * max(duration, 1e-300):
        hh = min(tt[1], remaining)
        if remaining - hh < 1e-6 * hh:
            hh = remaining
        (status, taken, info, hist, last, fac, fac_ok) = _substep(
            hh, verts, voff, cvx, fixed, rho, emat, mov, midx, cen, rot, vel, acc, stress,
            hist, bond_length, bond_failed_t, bond_mode, vloads, pi0, pi1, pt, plen, pressure,
            accel, tt, pf, pi, stats, fac, fac_ok)
        if status != OK:
            return status, info, taken, hist, last, fac, fac_ok
        remaining -= taken
        if taken == hh and hh == tt[1]:  # a whole step, not cut: grow back
            tt[1] = min(pf[F_DT_MAX], tt[1] * pf[F_GROWTH])
    tt[0] = t_end
    return OK, np.zeros(5), tt[1], hist, last, fac, fac_ok
