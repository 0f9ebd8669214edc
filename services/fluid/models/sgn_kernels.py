"""Numba kernels of the 1D Serre-Green-Naghdi solver (see sgn.py for the equations).

Finite volume on a uniform grid of N cells with two ghost cells each side (index j = i + 2):
MUSCL reconstruction of (zeta, h, u), hydrostatic reconstruction (Audusse et al. 2004) with
an HLL flux for the shallow-water part, and the dispersive (non-hydrostatic) acceleration
a_nh from a tridiagonal elliptic problem solved by the Thomas algorithm. SSP-RK2 in time.

Boundary kinds: 0 = reflecting wall moving with velocity uw (acceleration aw),
1 = characteristic (Riemann invariant) boundary with a target state (h_t, u_t): the incoming
invariant comes from the target, the outgoing one from the interior (generating-absorbing).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

NG = 2  # ghost cells each side
NOHYD = 2


@njit(cache=True, inline="always")
def _minmod2(a, b):
    if a * b <= 0.0:
        return 0.0
    return a if abs(a) < abs(b) else b


@njit(cache=True, inline="always")
def _slope(dl, dr, kind):
    if kind == 0:  # minmod
        return _minmod2(dl, dr)
    if kind == 1:  # van Albada
        p = dl * dr
        if p <= 0.0:
            return 0.0
        return p * (dl + dr) / (dl * dl + dr * dr)
    # monotonised central
    if dl * dr <= 0.0:
        return 0.0
    s = 0.5 * (dl + dr)
    m = min(abs(2.0 * dl), abs(2.0 * dr), abs(s))
    return m if s > 0.0 else -m


@njit(cache=True)
def fill_ghosts(h, q, be, he, ue, g, heps, lk, lh, lu, lw, rk, rh, ru, rw):
    """Interior + ghost depth and velocity (he, ue, length N + 4)."""
    n = h.shape[0]
    for i in range(n):
        hi = h[i]
        he[i + NG] = hi
        ue[i + NG] = q[i] / hi if hi > heps else 0.0
    # left
    if lk == 0:
        he[1] = he[2]
        he[0] = he[3]
        ue[1] = 2.0 * lw - ue[2]
        ue[0] = 2.0 * lw - ue[3]
    else:
        rp = lu + 2.0 * math.sqrt(g * max(lh, 0.0))
        rm = ue[2] - 2.0 * math.sqrt(g * he[2])
        ug = 0.5 * (rp + rm)
        cg = 0.25 * (rp - rm)
        hg = cg * cg / g if cg > 0.0 else 0.0
        he[0] = he[1] = hg
        ue[0] = ue[1] = ug if hg > heps else 0.0
    # right
    m = n + NG
    if rk == 0:
        he[m] = he[m - 1]
        he[m + 1] = he[m - 2]
        ue[m] = 2.0 * rw - ue[m - 1]
        ue[m + 1] = 2.0 * rw - ue[m - 2]
    else:
        rm = ru - 2.0 * math.sqrt(g * max(rh, 0.0))
        rp = ue[m - 1] + 2.0 * math.sqrt(g * he[m - 1])
        ug = 0.5 * (rp + rm)
        cg = 0.25 * (rp - rm)
        hg = cg * cg / g if cg > 0.0 else 0.0
        he[m] = he[m + 1] = hg
        ue[m] = ue[m + 1] = ug if hg > heps else 0.0


@njit(cache=True)
def thomas(lo, di, up, r, x):
    """Solve the tridiagonal system lo x_{i-1} + di x_i + up x_{i+1} = r (in place on di, r)."""
    n = di.shape[0]
    for i in range(1, n):
        w = lo[i] / di[i - 1]
        di[i] -= w * up[i - 1]
        r[i] -= w * r[i - 1]
    x[n - 1] = r[n - 1] / di[n - 1]
    for i in range(n - 2, -1, -1):
        x[i] = (r[i] - up[i] * x[i + 1]) / di[i]


@njit(cache=True)
def rhs(h, q, be, bd, dx, g, heps, hdisp, limiter, dispersive, omega, lk, lh, lu, lw, rk, rh,
        ru, rw, aw, porf, ca_n, dh, dq, anh, fw):
    """Tendencies dh/dt, dq/dt of the SGN equations; fills anh (non-hydrostatic acceleration).

    be: bed at cells incl. ghosts (N + 4); bd: the smoothed bed of the dispersive operator
    (its slope and curvature must not depend on the grid at kinks of the bed).
    porf: fraction of the water column inside the porous layer (N); ca_n = m - 1, m the
    layer's inertia factor (services/scene/porous.py).
    fw (2): the momentum flux (over rho) through the right boundary face as the last cell
    sees it, when that boundary is a wall: fw[0] hydrostatic (the scheme's flux), fw[1]
    non-hydrostatic (the discrete flux of the dispersive operator there, times the last
    cell's dispersion weight); rho (fw[0] + fw[1]) is the model's force on the wall.
    Returns the largest wave speed |u| + sqrt(g h).
    """
    n = h.shape[0]
    m = n + 2 * NG
    he = np.empty(m)
    ue = np.empty(m)
    fill_ghosts(h, q, be, he, ue, g, heps, lk, lh, lu, lw, rk, rh, ru, rw)
    ze = he + be
    # MUSCL reconstruction for cells j = 1 .. m - 2
    zl = np.empty(m)
    zr = np.empty(m)
    hl = np.empty(m)
    hr = np.empty(m)
    ul = np.empty(m)
    ur = np.empty(m)
    for j in range(1, m - 1):
        if he[j - 1] <= heps or he[j] <= heps or he[j + 1] <= heps:
            sz = 0.0
            sh = 0.0
            su = 0.0
        else:
            sz = _slope(ze[j] - ze[j - 1], ze[j + 1] - ze[j], limiter)
            sh = _slope(he[j] - he[j - 1], he[j + 1] - he[j], limiter)
            su = _slope(ue[j] - ue[j - 1], ue[j + 1] - ue[j], limiter)
        zl[j] = ze[j] - 0.5 * sz
        zr[j] = ze[j] + 0.5 * sz
        hl[j] = he[j] - 0.5 * sh
        hr[j] = he[j] + 0.5 * sh
        ul[j] = ue[j] - 0.5 * su
        ur[j] = ue[j] + 0.5 * su
    # faces f = 0 .. n between cells j = f + 1 and j = f + 2
    fh = np.empty(n + 1)
    fq = np.empty(n + 1)
    cl = np.empty(n + 1)  # correction for the cell left of the face
    cr = np.empty(n + 1)  # correction for the cell right of the face
    smax = 0.0
    for f in range(n + 1):
        jl = f + 1
        jr = f + 2
        bl = zr[jl] - hr[jl]
        br = zl[jr] - hl[jr]
        bs = max(bl, br)
        hls = max(0.0, zr[jl] - bs)
        hrs = max(0.0, zl[jr] - bs)
        hls = min(hls, hr[jl]) if hr[jl] > 0.0 else 0.0
        hrs = min(hrs, hl[jr]) if hl[jr] > 0.0 else 0.0
        uls = ur[jl] if hls > heps else 0.0
        urs = ul[jr] if hrs > heps else 0.0
        cls = math.sqrt(g * hls)
        crs = math.sqrt(g * hrs)
        sl = min(uls - cls, urs - crs)
        sr = max(uls + cls, urs + crs)
        fl0 = hls * uls
        fl1 = hls * uls * uls + 0.5 * g * hls * hls
        fr0 = hrs * urs
        fr1 = hrs * urs * urs + 0.5 * g * hrs * hrs
        if sr - sl <= 1e-300:
            fh[f] = 0.0
            fq[f] = 0.5 * (fl1 + fr1)
        elif sl >= 0.0:
            fh[f] = fl0
            fq[f] = fl1
        elif sr <= 0.0:
            fh[f] = fr0
            fq[f] = fr1
        else:
            inv = 1.0 / (sr - sl)
            fh[f] = (sr * fl0 - sl * fr0 + sl * sr * (hrs - hls)) * inv
            fq[f] = (sr * fl1 - sl * fr1 + sl * sr * (hrs * urs - hls * uls)) * inv
        cl[f] = 0.5 * g * (hr[jl] * hr[jl] - hls * hls)
        cr[f] = 0.5 * g * (hl[jr] * hl[jr] - hrs * hrs)
        a = max(abs(uls) + cls, abs(urs) + crs)
        if a > smax:
            smax = a
    for i in range(n):
        j = i + NG
        dh[i] = -(fh[i + 1] - fh[i]) / dx
        src = -0.5 * g * (hl[j] + hr[j]) * ((zr[j] - hr[j]) - (zl[j] - hl[j]))
        dq[i] = (-((fq[i + 1] + cl[i + 1]) - (fq[i] + cr[i])) + src) / dx
    fw[0] = fq[n] + cl[n]
    fw[1] = 0.0
    for i in range(n):
        anh[i] = 0.0
    if dispersive:
        fw[1] = _dispersion(he, ue, bd, ze, dx, g, hdisp, omega, lk, rk, aw, anh)
        for i in range(n):
            dq[i] += h[i] * anh[i]
    for i in range(n):
        if porf[i] > 0.0:
            dq[i] /= 1.0 + porf[i] * ca_n
    return smax


@njit(cache=True)
def _dispersion(he, ue, be, ze, dx, g, hdisp, omega, lk, rk, aw, anh):
    """Solve (h + hT) a_nh = hT[g zeta_x] - hQ(u) (see sgn.py) for the interior cells, then
    weight a_nh by omega (1: dispersive, 0: breaking, hydrostatic).

    The operators are in flux form, h a_nh = -(Psi_{i+1/2} - Psi_{i-1/2}) / dx - (bed terms),
    with Psi the discrete depth-integrated non-hydrostatic pressure (over rho) of the SGN
    closure, Psi = -(h^3/3) a_x + h^2 b_x a / 2 + 2/3 h^3 u_x^2 + h^2 u^2 b_xx / 2 on faces
    (a = a_nh - g zeta_x); returns Psi on the right wall face times the last cell's weight
    (0 when the right boundary is not a wall): the model's non-hydrostatic wall force."""
    m = he.shape[0]
    n = m - 2 * NG
    w = np.zeros(m)  # g zeta_x
    bx = np.zeros(m)
    bxx = np.zeros(m)
    ux = np.zeros(m)
    fpx = np.zeros(m)
    for j in range(1, m - 1):
        w[j] = g * (ze[j + 1] - ze[j - 1]) / (2.0 * dx)
        bx[j] = (be[j + 1] - be[j - 1]) / (2.0 * dx)
        bxx[j] = (be[j + 1] - 2.0 * be[j] + be[j - 1]) / (dx * dx)
        ux[j] = (ue[j + 1] - ue[j - 1]) / (2.0 * dx)
        hj = he[j]
        fpx[j] = 2.0 / 3.0 * hj**3 * ux[j] ** 2 + 0.5 * hj * hj * ue[j] ** 2 * bxx[j]
    lo = np.zeros(n)
    di = np.ones(n)
    up = np.zeros(n)
    r = np.zeros(n)
    idx2 = 1.0 / (dx * dx)
    i4 = 1.0 / (4.0 * dx)
    last_active = False
    for i in range(n):
        j = i + NG
        act = he[j] > hdisp and he[j - 1] > hdisp and he[j + 1] > hdisp
        # hydrostatic next to characteristic boundaries (their ghosts carry no dispersion)
        if (lk == 1 and i < NOHYD) or (rk == 1 and i > n - 3):
            act = False
        if omega[i] < 1e-3:  # breaking: dispersion off
            act = False
        if i == n - 1:
            last_active = act
        if not act:
            continue
        hj = he[j]
        h3p = (0.5 * (hj + he[j + 1])) ** 3 / 3.0
        h3m = (0.5 * (hj + he[j - 1])) ** 3 / 3.0
        hbm = he[j - 1] ** 2 * bx[j - 1]
        hbp = he[j + 1] ** 2 * bx[j + 1]
        hb0 = hj * hj * bx[j]
        cm = -h3m * idx2 - hbm * i4 + hb0 * i4
        c0 = hj * (1.0 + bx[j] ** 2) + (h3p + h3m) * idx2
        cp = -h3p * idx2 + hbp * i4 - hb0 * i4
        lo[i] = cm
        di[i] = c0
        up[i] = cp
        htw = cm * w[j - 1] + (c0 - hj) * w[j] + cp * w[j + 1]
        hq = (fpx[j + 1] - fpx[j - 1]) / (2.0 * dx) + bx[j] * (
            hj * hj * ux[j] ** 2 + hj * ue[j] ** 2 * bxx[j])
        r[i] = htw - hq
    # boundary ghosts of a_nh: wall: odd about the wall value (0 left, aw right); else Neumann
    if di[0] != 1.0 or lo[0] != 0.0:
        di[0] += lo[0] * (-1.0 if lk == 0 else 1.0)
    lo[0] = 0.0
    if up[n - 1] != 0.0:
        if rk == 0:
            di[n - 1] -= up[n - 1]
            r[n - 1] -= 2.0 * aw * up[n - 1]
        else:
            di[n - 1] += up[n - 1]
    up[n - 1] = 0.0
    thomas(lo, di, up, r, anh)
    psi = 0.0
    if rk == 0 and last_active:
        jl = n + NG - 1  # the last cell and its mirror ghost
        jg = jl + 1
        a_l = anh[n - 1] - w[jl]
        a_g = (2.0 * aw - anh[n - 1]) - w[jg]  # a_nh odd about the wall's acceleration
        h3 = (0.5 * (he[jl] + he[jg])) ** 3 / 3.0
        psi = (-h3 * (a_g - a_l) / dx
               + 0.25 * (he[jl] ** 2 * bx[jl] * a_l + he[jg] ** 2 * bx[jg] * a_g)
               + 0.5 * (fpx[jl] + fpx[jg]))
        psi *= omega[n - 1]
    for i in range(n):
        anh[i] *= omega[i]
    return psi


@njit(cache=True)
def porous_drag(h, q, porf, alpha, beta, ca_n, dt, heps):
    """Implicit (backward Euler) Forchheimer drag du/dt = -f (alpha u + beta u|u|)/(1 + f ca_n).

    alpha = A / rho, beta = B / rho (Eq. 3-5); exact solution of the implicit quadratic.
    """
    for i in range(h.shape[0]):
        f = porf[i]
        if f <= 0.0 or h[i] <= heps:
            continue
        s = f / (1.0 + f * ca_n)
        u = q[i] / h[i]
        a1 = 1.0 + dt * s * alpha
        b1 = dt * s * beta
        au = abs(u)
        if b1 > 0.0:
            un = (-a1 + math.sqrt(a1 * a1 + 4.0 * b1 * au)) / (2.0 * b1)
        else:
            un = au / a1
        q[i] = h[i] * (un if u >= 0.0 else -un)


@njit(cache=True)
def rk2_step(h, q, be, bd, dx, dt, g, heps, hdisp, limiter, dispersive, omega, lk, lh0, lu0,
             lh1, lu1, lw0, lw1, rk, rh0, ru0, rh1, ru1, rw0, rw1, aw, porf, ca_n, alpha,
             beta):
    """One SSP-RK2 (Heun) step of length dt in place; boundary data at the start (0) and end (1)
    of the step. Returns the largest wave speed seen."""
    n = h.shape[0]
    dh = np.empty(n)
    dq = np.empty(n)
    anh = np.empty(n)
    fw = np.empty(2)
    h0 = h.copy()
    q0 = q.copy()
    s1 = rhs(h, q, be, bd, dx, g, heps, hdisp, limiter, dispersive, omega, lk, lh0, lu0, lw0,
             rk, rh0, ru0, rw0, aw, porf, ca_n, dh, dq, anh, fw)
    h1 = h0 + dt * dh
    q1 = q0 + dt * dq
    for i in range(n):
        if h1[i] < 0.0:
            h1[i] = 0.0
        if h1[i] <= heps:
            q1[i] = 0.0
    s2 = rhs(h1, q1, be, bd, dx, g, heps, hdisp, limiter, dispersive, omega, lk, lh1, lu1, lw1,
             rk, rh1, ru1, rw1, aw, porf, ca_n, dh, dq, anh, fw)
    for i in range(n):
        h[i] = 0.5 * (h0[i] + h1[i] + dt * dh[i])
        q[i] = 0.5 * (q0[i] + q1[i] + dt * dq[i])
        if h[i] < 0.0:
            h[i] = 0.0
        if h[i] <= heps:
            q[i] = 0.0
    porous_drag(h, q, porf, alpha, beta, ca_n, dt, heps)
    return max(s1, s2)


@njit(cache=True)
def max_speed(h, q, g, heps):
    s = 0.0
    for i in range(h.shape[0]):
        if h[i] > heps:
            v = abs(q[i] / h[i]) + math.sqrt(g * h[i])
            if v > s:
                s = v
    return s
