"""DDA joints: contact identity from step to step, the open-close rules, and bonds.

Contact identity. A contact is carried from one sub-step to the next per block pair and
contact point, not per (vertex, edge) candidate: a new contact takes the history (state,
slip direction, shear spring stretch, bond) of the previous contact with the same vertex and
edge, or else of the unmatched previous contact of the same block pair whose contact point
lies nearest (within a distance), with a normal within 60 degrees. So a corner-to-corner
contact keeps its state and bond when the geometry picks the other vertex-edge candidate of
the corner (the roles of the two blocks swap), and a vertex that slides across a corner onto
the adjacent edge keeps its state. The shear stretch and slip direction are kept in the pair's
frame (normal from the lower to the higher block index), which is the same number in either
role; onto a turned edge they are projected.

Open-close rules (Shi 1992, ch. 4) for a contact without a bond: open -> locked when the
vertex penetrates by more than eps; closed -> open when the gap opens by more than eps / 10
(the hysteresis keeps a contact that carries nothing from flipping open and closed within
a step; the tension it allows, P eps / 10, is negligible);
locked -> sliding when the shear spring force exceeds mu N; sliding -> locked when the
spring-slider stretch falls below mu N / Ks by more than eps / 10 (the slip reverses by
more than ntdda's shear tolerance, so that a contact that carries nothing does not flip
between locked and sliding at every step).
The open-close iteration of a step has converged when no contact opens or closes and none
starts to slide (a sliding one that locks again, or reverses, does so from the next step);
with Params.reiterate_shear off, a contact that starts to slide also waits for the next
step, as in Shi's code and ntdda.

Bonds model concrete placed between units (the paper's section 4.3, after Kaidi et al.
2012): a bonded contact is a locked spring pair whose normal spring is at rest at the gap
g0 the concrete filled (N = -P (d - g0), negative in tension). It fails by the extended
Mohr-Coulomb criterion with tension cut-off: in tension when N < -sigma_t l, in shear when
|Ks ds| > c l + N tan(phi) with N negative in tension; l is the bond's contact length, fixed
when it is made. A failed bond is gone for good; the contact goes on with friction only.
Bonds are checked on the converged open-close solution of a step; the failing ones break and
the iteration goes on, so a brittle cascade can happen within one step.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

OPEN, SLIDE, LOCK = 0, 1, 2
# Bond failure modes, as logged.
INTACT, TENSION, SHEAR, LOST = 0, 1, 2, 3
BOND_MODES = ("intact", "tension", "shear", "lost")
# A closed contact opens past this fraction of the closing tolerance eps (ntdda's ratio of
# its "opencriteria" to its "openclose").
OPEN_FRACTION = 0.1
# Largest angle between the normals of two contacts that may be the same one (cos 60 deg).
MATCH_COS = 0.5


@nb.njit(cache=True)
def pair_frames(io_bv, io_be, fo_nx, fo_ny, nb_total):
    """Per contact: the block-pair key (lo * nb + hi) and the normal in the pair's frame,
    pointing from the lower to the higher block index."""
    m = io_bv.shape[0]
    pair = np.empty(m, np.int64)
    npair = np.empty((m, 2))
    for c in range(m):
        a, b = io_bv[c], io_be[c]
        s = 1.0 if a > b else -1.0  # the edge normal points from the edge block to the vertex
        lo = min(a, b)
        hi = max(a, b)
        pair[c] = lo * nb_total + hi
        npair[c, 0] = s * fo_nx[c]
        npair[c, 1] = s * fo_ny[c]
    return pair, npair


@nb.njit(cache=True)
def match_history(key, pair, pt, npair, hkey, hpair, hpt, hnp, tol):
    """Previous contact of each new one: src (m,) index into the history or -1, and whether
    the match is the same vertex-edge candidate (exact) or the nearest unmatched contact of
    the same block pair (within tol, normals within 60 degrees). Also the history entries
    that found no successor. hkey is sorted."""
    m = key.shape[0]
    nh = hkey.shape[0]
    src = np.full(m, -1, np.int64)
    exact = np.zeros(m, np.bool_)
    used = np.zeros(nh, np.bool_)
    if nh == 0:
        return src, exact, used
    for c in range(m):
        q = np.searchsorted(hkey, key[c])
        if q < nh and hkey[q] == key[c]:
            src[c] = q
            exact[c] = True
            used[q] = True
    order = np.argsort(hpair, kind="mergesort")
    hps = hpair[order]
    tol2 = tol * tol
    for c in range(m):
        if src[c] >= 0:
            continue
        lo = np.searchsorted(hps, pair[c])
        hi = np.searchsorted(hps, pair[c], side="right")
        best = -1
        bestd = tol2
        for a in range(lo, hi):
            q = order[a]
            if used[q]:
                continue
            if npair[c, 0] * hnp[q, 0] + npair[c, 1] * hnp[q, 1] < MATCH_COS:
                continue
            dx = pt[c, 0] - hpt[q, 0]
            dy = pt[c, 1] - hpt[q, 1]
            dd = dx * dx + dy * dy
            if dd < bestd:
                bestd = dd
                best = q
        if best >= 0:
            src[c] = best
            used[best] = True
    return src, exact, used


@nb.njit(cache=True)
def take_history(src, exact, npair, fo_t, fo_l, hstate, hsgn, htref, hstretch, hnp, hbond,
                 hgap):
    """Initial state, slip direction, shear stretch ds0, bond id and bond rest gap of every
    new contact from its matched predecessor (open, unbonded and unstretched without one).
    An exact match measures the stretch from the locked reference point on the edge (Shi);
    a transferred one projects the previous stretch onto its own tangent."""
    m = src.shape[0]
    state = np.zeros(m, np.int8)
    sgn = np.zeros(m, np.int8)
    ds0 = np.zeros(m)
    bond = np.full(m, -1, np.int64)
    gap = np.zeros(m)
    for c in range(m):
        q = src[c]
        if q < 0:
            continue
        state[c] = hstate[q]
        bond[c] = hbond[q]
        gap[c] = hgap[q]
        if exact[c]:
            sgn[c] = hsgn[q]
            ds0[c] = (fo_t[c] - htref[q]) * fo_l[c]
        else:
            # tangents (-n_y, n_x) of the pair frame, old and new: their dot is n_old . n_new
            cs = npair[c, 0] * hnp[q, 0] + npair[c, 1] * hnp[q, 1]
            ds0[c] = hstretch[q] * cs
            sgn[c] = hsgn[q]
    return state, sgn, ds0, bond, gap


@nb.njit(cache=True)
def judge_contacts(state, sgn, bond, d, dsi, ds0, kn, ks, mu, eps):
    """One open-close judgement of the unbonded contacts (rules in the module docstring);
    bonded ones stay locked (their failure is judged by bond_failures). Returns
    (state, sgn, n_open_close, n_shear, n_start): the judged states, how many contacts opened
    or closed, how many changed between locked and sliding (or their slip direction), and how
    many of those started to slide."""
    m = state.shape[0]
    new = state.copy()
    nsgn = sgn.copy()
    n_oc = 0
    n_sh = 0
    n_start = 0
    for c in range(m):
        st = state[c]
        if bond[c] >= 0:
            new[c] = LOCK
        elif st == OPEN:
            if d[c] < -eps:
                new[c] = LOCK
        elif d[c] > OPEN_FRACTION * eps:
            new[c] = OPEN
        else:
            cap = mu * max(-kn * d[c], 0.0)
            tot = ds0[c] + dsi[c]
            if st == LOCK:
                if abs(ks * tot) > cap:
                    new[c] = SLIDE
                    nsgn[c] = 1 if tot > 0.0 else -1
            elif sgn[c] * ks * tot < cap - ks * OPEN_FRACTION * eps:
                new[c] = LOCK
        if (new[c] == OPEN) != (st == OPEN):
            n_oc += 1
        elif new[c] != st or nsgn[c] != sgn[c]:
            n_sh += 1
            if st == LOCK:
                n_start += 1
    return new, nsgn, n_oc, n_sh, n_start


@nb.njit(cache=True)
def bond_failures(state, sgn, bond, gap, d, dsi, ds0, blen, kn, ks, mu, coh, ten, broke):
    """Extended Mohr-Coulomb with tension cut-off on every bonded contact of a converged
    solution: N = -P (d - g0) < -sigma_t l breaks it in tension; |Ks ds| > c l + N tan(phi)
    (N negative in tension) in shear. A broken contact loses its bond (bond = -1), is marked
    in `broke` (TENSION or SHEAR) and goes on as a frictional contact: open if its gap is
    open, else sliding after a shear failure and locked after a tension failure (to be judged
    again). Arrays are changed in place; returns the number of bonds broken."""
    n = 0
    for c in range(state.shape[0]):
        b = bond[c]
        if b < 0:
            continue
        normal = -kn * (d[c] - gap[c])
        length = blen[b]
        tot = ds0[c] + dsi[c]
        mode = INTACT
        if normal < -ten * length:
            mode = TENSION
        elif abs(ks * tot) > coh * length + mu * normal:
            mode = SHEAR
        if mode == INTACT:
            continue
        broke[c] = mode
        bond[c] = -1
        gap[c] = 0.0
        n += 1
        if d[c] > 0.0:
            state[c] = OPEN
        elif mode == SHEAR:
            state[c] = SLIDE
            sgn[c] = 1 if tot > 0.0 else -1
        else:
            state[c] = LOCK
    return n


@nb.njit(cache=True)
def effective_mass(gn, bv, be, midx, mom, rho):
    """Rigid-body effective mass of each contact along its normal: 1 / m_c = sum over the two
    blocks of g^T M_r^-1 g with M_r = diag(m, m, I) on the rigid dofs (u, v, r); a fixed block
    has infinite mass. The mass a point impact at the contact moves (for the damper)."""
    m = bv.shape[0]
    out = np.empty(m)
    for c in range(m):
        inv = 0.0
        for side in range(2):
            b = bv[c] if side == 0 else be[c]
            if midx[b] < 0:
                continue
            mass = rho[b] * mom[b, 0]
            inertia = rho[b] * (mom[b, 3] + mom[b, 4])
            o = 6 * side
            inv += (gn[c, o] ** 2 + gn[c, o + 1] ** 2) / mass + gn[c, o + 2] ** 2 / inertia
        out[c] = 1.0 / inv if inv > 0.0 else 0.0
    return out


def damping_ratio(restitution: float) -> float:
    """Damping ratio zeta of a linear spring-dashpot whose free half-period of contact ends
    with the normal velocity scaled by e: e = exp(-pi zeta / sqrt(1 - zeta^2)) (the gap
    closes and reopens at zero penetration); e = 0 gives critical damping."""
    e = float(restitution)
    if e >= 1.0:
        return 0.0
    if e <= 0.0:
        return 1.0
    le = math.log(e)
    return -le / math.sqrt(math.pi ** 2 + le * le)
