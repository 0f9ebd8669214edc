"""The DDA time stepper (Shi 1992; paper Eq. 16-21): open-close iteration and step control.

One sub-step of size h from the current geometry:
1. contacts within the range are found at the start (contact.detect) and take over the
   state, shear stretch and bond of the same contact of the last sub-step (joints: the same
   block pair and contact point, whichever vertex-edge candidate the geometry picks);
2. the system (K + c2 M) D = F + M (c1 v + c0 a) (Eq. 18 in Newmark form) plus the contact
   springs is solved, the contact states are re-judged by the open-close rules (joints), and
   the solve repeats until no state changes; then the bonds are checked on that solution by
   the extended Mohr-Coulomb criterion with tension cut-off, and if one breaks the
   iteration goes on;
3. if that takes more than the iteration limit, or a vertex moves more than
   max_displacement_ratio times the block size, h is cut and the sub-step redone;
   otherwise the step is accepted: a and v by Newmark, the vertices move (rigid rotation
   exactly, strains linearly), stresses accumulate, and h grows back towards the largest.

Time integration: Eq. 17 as the paper states it (Newmark beta1 = 1/2, beta2 = 1, Shi's
scheme). Its numerical damping makes an impact lose energy as roughly exp(-pi omega h / 4),
omega the contact's frequency, so an impact's restitution depends on the step. With
Params.restitution set, impacts are taken out of that: from the step in which a contact
closes faster than an impact speed (|g| / omega, at least 1 mm/s) until it opens again or
has been closed for two of its periods, the steps are Newmark's average acceleration
(beta = 1/4, gamma = 1/2, no numerical damping) of at most 0.2 / omega, and a normal dashpot
c = 2 zeta sqrt(P m_c) on every closed contact (m_c the rigid-body mass a point impact there
moves, joints.effective_mass; zeta from e, joints.damping_ratio) gives the restitution e
whatever dt. Slower contacts (settling, resting, ringing) keep Shi's damped steps.

Bonds (cohesion and tension, the paper's section 4.3): concrete placed between units. When
the joint has cohesion or tensile strength, every contact closer than Params.bond_distance
between blocks that may bond (`bondable`) is bonded at the first sub-step that is not part of
a static relaxation, i.e. after the settling; see joints for the failure rules.
"""

from __future__ import annotations

import math
import pickle
from dataclasses import dataclass

import numpy as np

from services.dda import assembly
from services.dda.blocks import (
    block_system,
    elastic_matrix,
    move_vertices,
    vertex_displacements,
)
from services.dda.contact import (
    C_BE,
    C_BV,
    C_D0,
    C_EDG,
    C_ELL,
    C_L,
    C_NX,
    C_NY,
    C_PX,
    C_PY,
    C_T,
    C_VTX,
    detect,
)
from services.dda.geometry import all_moments, convex_vertices
from services.dda.joints import (
    INTACT,
    LOCK,
    LOST,
    OPEN,
    SLIDE,
    bond_failures,
    damping_ratio,
    effective_mass,
    judge_contacts,
    match_history,
    pair_frames,
    take_history,
)

__all__ = ["LOCK", "OPEN", "SLIDE", "DdaModel", "Params", "StepFailed"]

# Successive cuts of one sub-step for an open-close iteration that does not settle; past
# them the last iterate is taken (and counted in stats["nonconverged"]).
MAX_OPEN_CLOSE_CUTS = 4
# Newmark (beta, gamma): Shi's Eq. 17 and the average acceleration rule for impacts.
SHI = (0.5, 1.0)
TRAPEZOIDAL = (0.25, 0.5)
# Largest omega h of an impact step (about 16 steps a half period; the period comes out
# longer by (omega h)^2 / 12 = 0.3%), and the slowest approach that is an impact, m/s.
IMPACT_OMEGA_H = 0.05
IMPACT_SPEED_MIN = 1e-3
# A step is ended at an expected contact closing or opening unless that is closer than this
# fraction of the impact step (then the next step takes it).
IMPACT_EVENT_MIN = 0.05


@dataclass
class Params:
    """Numerical and joint parameters of a DDA model."""

    penalty: float = 2e8
    shear_ratio: float = 1.0
    friction: float = 0.6  # tan(phi)
    cohesion: float = 0.0  # Pa, of bonded contacts
    tensile: float = 0.0  # Pa, of bonded contacts
    dt_max: float = 1e-3
    dt_min: float = 1e-7
    max_disp_ratio: float = 0.01
    max_iterations: int = 12
    range_ratio: float = 0.02
    tol_ratio: float = 1e-7
    angle_tol_deg: float = 3.0
    growth: float = 1.25
    velocity_ratio: float = 1.0
    plane: str = "strain"
    restitution: float | None = None  # normal restitution of a point impact; None: Eq. 17
    bond_distance: float = 0.015  # m: contacts closer than this are bonded
    bond_min_length: float = 0.1  # m: bond length of a point contact (tip or corner on a face)


def _empty_history() -> dict[str, np.ndarray]:
    return {"hkey": np.zeros(0, np.int64), "hpair": np.zeros(0, np.int64),
            "hpt": np.zeros((0, 2)), "hnp": np.zeros((0, 2)), "hstate": np.zeros(0, np.int8),
            "hsgn": np.zeros(0, np.int8), "htref": np.zeros(0), "hstretch": np.zeros(0),
            "hbond": np.zeros(0, np.int64), "hgap": np.zeros(0), "himp": np.zeros(0)}


class StepFailed(RuntimeError):
    """The sub-step could not be made to converge above the smallest time step."""


class DdaModel:
    """A set of polygonal blocks, their state and the DDA stepper."""

    def __init__(self, polygons: list[np.ndarray], fixed: list[bool] | np.ndarray,
                 density: np.ndarray, young: np.ndarray, poisson: np.ndarray,
                 params: Params, gravity: float = 9.81, bondable: np.ndarray | None = None):
        self.p = params
        self.nb = len(polygons)
        nvs = [len(v) for v in polygons]
        self.voff = np.zeros(self.nb + 1, np.int64)
        self.voff[1:] = np.cumsum(nvs)
        self.verts = np.ascontiguousarray(np.vstack(polygons).astype(float))
        self.cvx = np.concatenate([convex_vertices(np.asarray(v, float)) for v in polygons])
        self.fixed = np.asarray(fixed, bool).copy()
        self.rho = np.asarray(density, float).copy()
        self.emat = np.array([elastic_matrix(e, nu, params.plane)
                              for e, nu in zip(young, poisson, strict=True)])
        self.mov = np.flatnonzero(~self.fixed)
        self.midx = np.full(self.nb, -1, np.int64)
        self.midx[self.mov] = np.arange(self.mov.size)
        self.vblock = np.repeat(np.arange(self.nb), nvs)
        self.vmov = ~self.fixed[self.vblock]
        mom = all_moments(self.verts, self.voff)
        self.cen0 = mom[:, 1:3].copy()
        sizes = np.array([np.ptp(v, axis=0).max() for v in polygons])
        self.size = float(sizes[self.mov].min()) if self.mov.size else float(sizes.max())
        self.strength = params.cohesion > 0 or params.tensile > 0
        self.rng = max(params.range_ratio, 2.5 * params.max_disp_ratio) * self.size
        if self.strength:  # bonded contacts must stay within the search range until they fail
            self.rng = max(self.rng, 2.0 * params.bond_distance)
        self.eps = params.tol_ratio * self.size
        self.sin_tol = math.sin(math.radians(params.angle_tol_deg))
        self.impacts = params.restitution is not None
        self.zeta = damping_ratio(params.restitution) if self.impacts else 0.0
        self.bondable = (np.ones((self.nb, self.nb), bool) if bondable is None
                         else np.asarray(bondable, bool).copy())
        self.body_accel = np.array([0.0, -gravity])
        self.vertex_loads = np.zeros_like(self.verts)
        self.load_fn = None  # callable(verts) -> (n_vertices, 2) extra vertex forces
        self.settling = False
        # State.
        self.t = 0.0
        self.h = params.dt_max
        self.cen = self.cen0.copy()
        self.rot = np.zeros(self.nb)
        self.vel = np.zeros((self.nb, 6))
        # Newmark needs the acceleration at the start of a step: at t = 0 the contact springs
        # are unstretched, so it is the body acceleration.
        self.acc = np.zeros((self.nb, 6))
        self.acc[self.mov, 0:2] = self.body_accel
        self.stress = np.zeros((self.nb, 3))
        for k, v in _empty_history().items():
            setattr(self, k, v)
        # Bond registry: one row per bond made (joints module docstring).
        self.bond_pending = self.strength
        self.bond_blocks = np.zeros((0, 2), np.int64)
        self.bond_point = np.zeros((0, 2))
        self.bond_length = np.zeros(0)
        self.bond_gap = np.zeros(0)
        self.bond_made_t = np.zeros(0)
        self.bond_failed_t = np.zeros(0)  # -1 while intact
        self.bond_mode = np.zeros(0, np.int8)  # joints.BOND_MODES
        self.stats = {"substeps": 0, "cuts": 0, "iterations": 0, "nonconverged": 0,
                      "state_changes": 0, "bonds_broken": 0, "transfers": 0, "impact_steps": 0}
        self.last: dict[str, np.ndarray] = {}
        self._init_contacts()

    # ---------------------------------------------------------------- contacts
    def _detect(self):
        fo, io = detect(self.verts, self.voff, self.cvx, self.fixed, self.rng, self.sin_tol)
        key = io[:, C_VTX] * self.verts.shape[0] + io[:, C_EDG]
        pair, npair = pair_frames(io[:, C_BV], io[:, C_BE], fo[:, C_NX], fo[:, C_NY], self.nb)
        return fo, io, key, pair, npair

    def _init_contacts(self) -> None:
        """Contacts closed at the start (within the open-close tolerance) are locked."""
        fo, _io, key, pair, npair = self._detect()
        closed = fo[:, C_D0] <= self.eps
        n = int(closed.sum())
        self.hkey = key[closed]
        self.hpair = pair[closed]
        self.hpt = fo[closed][:, [C_PX, C_PY]].copy()
        self.hnp = npair[closed].copy()
        self.hstate = np.full(n, LOCK, np.int8)
        self.htref = fo[closed, C_T].copy()
        self.hstretch = np.zeros(n)
        self.hsgn = np.zeros(n, np.int8)
        self.hbond = np.full(n, -1, np.int64)
        self.hgap = np.zeros(n)
        self.himp = np.full(n, -1.0)

    def _history(self, fo, io, key, pair, npair):
        """State, slip sign, shear stretch, bond and bond gap of each contact from the last
        sub-step, and the bonds whose contact has no successor (left the search range)."""
        src, exact, used = match_history(key, pair, fo[:, [C_PX, C_PY]], npair, self.hkey,
                                         self.hpair, self.hpt, self.hnp,
                                         self.rng + self.p.max_disp_ratio * self.size)
        state, sgn, ds0, bond, gap = take_history(
            src, exact, npair, fo[:, C_T], fo[:, C_L], self.hstate, self.hsgn, self.htref,
            self.hstretch, self.hnp, self.hbond, self.hgap)
        self.stats["transfers"] += int(np.count_nonzero((src >= 0) & ~exact))
        lost = self.hbond[~used]
        imp = np.full(src.size, -1.0)
        imp[src >= 0] = self.himp[src[src >= 0]]
        return state, ds0, sgn, bond, gap, imp, lost[lost >= 0]

    def make_bonds(self) -> int:
        """Bond every contact closer than bond_distance between blocks that may bond
        (concrete placed between units): locked, its normal spring at rest at the current
        gap, its length the contact length (at least bond_min_length). Returns the number
        of bonds made."""
        p = self.p
        self.bond_pending = False
        fo, io, key, pair, npair = self._detect()
        state, ds0, sgn, bond, gap, imp, _lost = self._history(fo, io, key, pair, npair)
        bv, be = io[:, C_BV], io[:, C_BE]
        d0 = fo[:, C_D0]
        new = (d0 < p.bond_distance) & self.bondable[bv, be] & (bond < 0)
        idx = np.flatnonzero(new)
        nb0 = self.bond_failed_t.size
        ids = np.arange(nb0, nb0 + idx.size)
        bond[idx] = ids
        gap[idx] = np.maximum(d0[idx], 0.0)
        # a sliding contact is locked by the bond with the stretch that carries its force
        was_slide = state[idx] == SLIDE
        ks = p.penalty * p.shear_ratio
        ds0[idx[was_slide]] = (sgn[idx[was_slide]] * p.friction
                               * np.maximum(-p.penalty * d0[idx[was_slide]], 0.0) / ks)
        state[idx] = LOCK
        lohi = np.column_stack([np.minimum(bv, be), np.maximum(bv, be)])
        self.bond_blocks = np.vstack([self.bond_blocks, lohi[idx]])
        self.bond_point = np.vstack([self.bond_point, fo[idx][:, [C_PX, C_PY]]])
        self.bond_length = np.concatenate([self.bond_length,
                                           np.maximum(fo[idx, C_ELL], p.bond_min_length)])
        self.bond_gap = np.concatenate([self.bond_gap, gap[idx]])
        self.bond_made_t = np.concatenate([self.bond_made_t, np.full(idx.size, self.t)])
        self.bond_failed_t = np.concatenate([self.bond_failed_t, np.full(idx.size, -1.0)])
        self.bond_mode = np.concatenate([self.bond_mode, np.full(idx.size, INTACT, np.int8)])
        keep = state > OPEN
        self._store_history(fo, io, key, pair, npair, keep, state, sgn, ds0,
                            np.zeros(key.size), bond, gap, imp, fo[:, [C_PX, C_PY]])
        return int(idx.size)

    def _store_history(self, fo, io, key, pair, npair, keep, state, sgn, stretch, dsi, bond,
                       gap, imp, points) -> None:
        # Shear reference (edge parameter) such that (t - tref) L is the stretch at the start
        # of the next step, the vertex having moved by dsi along the edge.
        length = fo[:, C_L]
        self.hkey = key[keep]
        self.hpair = pair[keep]
        self.hpt = np.ascontiguousarray(points[keep])
        self.hnp = np.ascontiguousarray(npair[keep])
        self.hstate = state[keep].astype(np.int8)
        self.hsgn = sgn[keep].astype(np.int8)
        self.htref = (fo[:, C_T] + (dsi - stretch) / length)[keep]
        self.hstretch = stretch[keep]
        self.hbond = bond[keep]
        self.hgap = gap[keep]
        self.himp = imp[keep]

    # ---------------------------------------------------------------- one sub-step
    @staticmethod
    def _newmark(h: float, scheme: tuple[float, float]) -> tuple[float, float, float]:
        """c2, c1, c0 of a = c2 D - c1 v - c0 a_n (Newmark beta)."""
        beta = scheme[0]
        return 1.0 / (beta * h * h), 1.0 / (beta * h), 0.5 / beta - 1.0

    def _block_terms(self, h: float, scheme, mom):
        vl = self.vertex_loads
        if self.load_fn is not None:
            vl = vl + self.load_fn(self.verts)
        c2, c1, c0 = self._newmark(h, scheme)
        return block_system(self.verts, self.voff, mom, self.rho, self.emat, self.stress,
                            self.vel, self.acc, vl, self.body_accel, self.mov, c2, c1, c0)

    def _normal_speed(self, gn, io, v):
        """Rate of the normal gap of every contact for block velocities v (nb, 6)."""
        bv, be = io[:, C_BV], io[:, C_BE]
        return (np.einsum("ck,ck->c", gn[:, :6], v[bv])
                + np.einsum("ck,ck->c", gn[:, 6:], v[be]))

    def _damper(self, h, scheme, gn, io, coef):
        """Per contact: the dashpot's coefficient on D (c gamma / (beta h)) and the part of
        its force that does not depend on D (c g_n . v_const), with v_{n+1} = a1 D + v_const
        by Newmark; zero without damping."""
        m = io.shape[0]
        if coef is None or m == 0:
            return np.zeros(m), np.zeros(m)
        beta, gamma = scheme
        _c2, c1, c0 = self._newmark(h, scheme)
        vconst = (self.vel + h * (1 - gamma) * self.acc
                  - gamma * h * (c1 * self.vel + c0 * self.acc))
        vconst[self.fixed] = 0.0
        return coef * gamma / (beta * h), coef * self._normal_speed(gn, io, vconst)

    def _attempt(self, h, kd, rhs0, fo, io, gn, gs, damp, state0, ds0, sgn0, bond0, gap0):
        """Open-close iteration at step size h, then the bonds on its solution.
        Returns (ok, D, state, sgn, bond, gap, broke, d, dsi)."""
        p = self.p
        kn = p.penalty
        ks = p.penalty * p.shear_ratio
        mu = p.friction
        d0 = fo[:, C_D0]
        bv, be = io[:, C_BV], io[:, C_BE]
        state, sgn, bond, gap = state0.copy(), sgn0.copy(), bond0.copy(), gap0.copy()
        broke = np.zeros(state.size, np.int8)
        dn, rn_damp = damp
        nm = self.mov.size
        dm = np.zeros((nm, 6))
        d, dsi = d0.copy(), np.zeros(state.size)
        for _it in range(p.max_iterations):
            self.stats["iterations"] += 1
            closed = state > OPEN
            ann = np.where(closed, kn + dn, 0.0)
            ass = np.where(state == LOCK, ks, 0.0)
            asn = np.where(state == SLIDE, -sgn * mu * kn, 0.0)
            rn = np.where(closed, kn * (d0 - gap) + rn_damp, 0.0)
            rs = ass * ds0 + asn * d0
            rhs = rhs0.copy()
            assembly.contact_rhs(gn, gs, rn, rs, bv, be, self.midx, rhs)
            guess = dm if _it else h * self.vel[self.mov]
            dm = assembly.solve(kd, gn, gs, ann, ass, asn, bv, be, self.midx, rhs, x0=guess)
            d, dsi = assembly.contact_gaps(gn, gs, d0, dm, bv, be, self.midx)
            new, nsgn, changed = judge_contacts(state, sgn, bond, d, dsi, ds0, kn, ks, mu,
                                                self.eps)
            if changed == 0:
                nbroke = (bond_failures(state, sgn, bond, gap, d, dsi, ds0, self.bond_length,
                                        kn, ks, mu, p.cohesion, p.tensile, broke)
                          if bond.size and bond.max() >= 0 else 0)
                if nbroke == 0:
                    return True, dm, state, sgn, bond, gap, broke, d, dsi
                self.stats["state_changes"] += nbroke
                continue
            self.stats["state_changes"] += int(changed)
            state, sgn = new, nsgn
        return False, dm, state, sgn, bond, gap, broke, d, dsi

    def _impact_setup(self, h, fo, io, gn, mom, state0, imp0):
        """With a restitution set: the contacts' dashpot coefficients, their normal speeds and
        impact speeds, whether this step is an impact step (a contact in an impact, or an
        open one that closes within h faster than its impact speed) and the step limit."""
        p = self.p
        mc = effective_mass(gn, io[:, C_BV], io[:, C_BE], self.midx, mom, self.rho)
        omega = np.sqrt(p.penalty / np.maximum(mc, 1e-300))
        vn = self._normal_speed(gn, io, self.vel)
        vimp = np.maximum(float(np.hypot(*self.body_accel)) / omega, IMPACT_SPEED_MIN)
        d0 = fo[:, C_D0]
        in_impact = (imp0 >= 0.0) & (state0 > OPEN)
        closing = (state0 == OPEN) & (d0 + vn * h < 0.0) & (-vn > vimp)
        hot = in_impact | closing
        if not hot.any():
            return 2.0 * self.zeta * np.sqrt(p.penalty * mc), vn, vimp, omega, False, math.inf
        h_lim = float(IMPACT_OMEGA_H / omega[hot].max())
        # End the step where a contact of the impact is expected to close or open (the gap
        # at zero, to first order), so that no step carries a spring for part of its length.
        with np.errstate(divide="ignore", invalid="ignore"):
            t_close = np.where(closing & (d0 > 0.0), d0 / -vn, np.inf)
            t_open = np.where(in_impact & (d0 < 0.0) & (vn > 0.0), -d0 / vn, np.inf)
        t_ev = min(float(t_close.min()), float(t_open.min()))
        if IMPACT_EVENT_MIN * h_lim < t_ev < h_lim:
            h_lim = t_ev
        return 2.0 * self.zeta * np.sqrt(p.penalty * mc), vn, vimp, omega, True, h_lim

    def substep(self, h: float) -> float:
        """Advance by at most h (less if the step is cut); returns the step size taken."""
        p = self.p
        if self.bond_pending and not self.settling:
            self.make_bonds()
        fo, io, key, pair, npair = self._detect()
        state0, ds0, sgn0, bond0, gap0, imp0, lost = self._history(fo, io, key, pair, npair)
        edge_xy = self.verts[io[:, C_EDG]]
        mom = all_moments(self.verts, self.voff)
        cen = np.ascontiguousarray(mom[:, 1:3])
        gn, gs = assembly.contact_vectors(
            fo[:, C_T], fo[:, C_L], fo[:, C_NX], fo[:, C_NY], fo[:, C_PX], fo[:, C_PY],
            io[:, C_BV], io[:, C_BE], cen, edge_xy[:, 0].copy(), edge_xy[:, 1].copy())
        scheme, coef, imp_info = SHI, None, None
        if self.impacts and not self.settling and io.shape[0]:
            coef, vn, vimp, omega, hot, h_lim = self._impact_setup(h, fo, io, gn, mom, state0,
                                                                   imp0)
            if hot:
                scheme = TRAPEZOIDAL
                if h > h_lim:
                    h = max(h_lim, p.dt_min)
                    self.h = h
            imp_info = (vn, vimp, omega)
        oc_cuts = 0
        while True:
            kd, rhs0 = self._block_terms(h, scheme, mom)
            damp = self._damper(h, scheme, gn, io, coef)
            ok, dm, state, sgn, bond, gap, broke, d, dsi = self._attempt(
                h, kd, rhs0, fo, io, gn, gs, damp, state0, ds0, sgn0, bond0, gap0)
            dfull = np.zeros((self.nb, 6))
            dfull[self.mov] = dm
            umax = vertex_displacements(self.verts, self.voff, mom, dfull, self.mov)
            allowed = p.max_disp_ratio * self.size
            if ok and umax <= allowed:
                break
            if not ok and umax <= allowed and oc_cuts >= MAX_OPEN_CLOSE_CUTS:
                self.stats["nonconverged"] += 1
                break
            if h <= p.dt_min * (1 + 1e-9):
                if not ok:
                    self.stats["nonconverged"] += 1
                    break
                raise StepFailed(
                    f"displacement {umax:.3g} m in a step of {h:.3g} s exceeds "
                    f"{allowed:.3g} m at the smallest time step")
            self.stats["cuts"] += 1
            if not ok:
                oc_cuts += 1
                h_new = h / 3.0
            else:
                h_new = h * max(0.1, min(0.5, 0.9 * allowed / umax))
            h = max(h_new, p.dt_min)
            self.h = h
        imp = self._impact_flags(imp_info, state0, state, imp0)
        self._accept(h, scheme, mom, dfull, dm, fo, io, key, pair, npair, state, sgn, bond,
                     gap, imp, broke, bond0, lost, d, dsi, ds0)
        return h

    def _impact_flags(self, info, state0, state, imp0):
        """Impact start time of each contact after the step (-1: none): kept while closed
        and younger than two of the contact's periods; set when it closed faster than its
        impact speed."""
        if info is None:
            return np.full(state.size, -1.0)
        vn, vimp, omega = info
        closed = state > OPEN
        young = (imp0 >= 0.0) & (self.t - imp0 < 4.0 * math.pi / omega)
        new = (state0 == OPEN) & closed & (-vn > vimp)
        return np.where(closed & young, imp0, np.where(new, self.t, -1.0))

    def _accept(self, h, scheme, mom, dfull, dm, fo, io, key, pair, npair, state, sgn, bond,
                gap, imp, broke, bond0, lost, d, dsi, ds0) -> None:
        p = self.p
        mv = self.mov
        gamma = scheme[1]
        c2, c1, c0 = self._newmark(h, scheme)
        v, a = self.vel[mv], self.acc[mv]
        a_new = c2 * dm - c1 * v - c0 * a
        v_new = v + h * ((1.0 - gamma) * a + gamma * a_new)
        self.vel[mv] = p.velocity_ratio * v_new
        self.acc[mv] = p.velocity_ratio * a_new
        move_vertices(self.verts, self.voff, mom, dfull, mv)
        self.cen[mv] += dm[:, 0:2]
        self.rot[mv] += dm[:, 2]
        self.stress[mv] += np.einsum("bij,bj->bi", self.emat[mv], dm[:, 3:6])
        # Contact history for the next sub-step: the locked spring's stretch, or for a
        # sliding contact the stretch that carries mu N.
        keep = state > OPEN
        ks = p.penalty * p.shear_ratio
        slide_force = sgn * p.friction * np.maximum(-p.penalty * d, 0.0)
        stretch = np.where(state == SLIDE, slide_force / ks, ds0 + dsi)
        self._store_history(fo, io, key, pair, npair, keep, state, sgn, stretch, dsi, bond,
                            gap, imp, self.verts[io[:, C_VTX]])
        t_end = self.t + h
        if lost.size:
            self.bond_failed_t[lost] = self.t
            self.bond_mode[lost] = LOST
        hit = np.flatnonzero(broke)
        if hit.size:
            ids = bond0[hit]
            self.bond_failed_t[ids] = t_end
            self.bond_mode[ids] = broke[hit]
            self.stats["bonds_broken"] += int(ids.size)
        self.last = {"fo": fo, "io": io, "state": state, "sgn": sgn, "gap": d, "dsi": dsi,
                     "ds0": ds0, "bond": bond, "bond_gap": gap}
        self.t = t_end
        self.stats["substeps"] += 1
        if scheme is TRAPEZOIDAL:
            self.stats["impact_steps"] += 1

    # ---------------------------------------------------------------- driving
    def advance(self, duration: float) -> None:
        """Advance exactly by `duration` with as many sub-steps as needed."""
        t_end = self.t + duration
        remaining = duration
        while remaining > 1e-12 * max(duration, 1e-300):
            hh = min(self.h, remaining)
            if remaining - hh < 1e-6 * hh:
                hh = remaining
            taken = self.substep(hh)
            remaining -= taken
            if taken == hh and hh == self.h:
                self.h = min(self.p.dt_max, self.h * self.p.growth)
        self.t = t_end

    def settle(self, duration: float, dt: float) -> None:
        """Static relaxation (Shi's dynamic ratio 0: velocities and accelerations dropped
        after every step) for `duration` at step `dt`; the blocks end at rest on their
        supports. The clock is reset afterwards; the displacements stay in the pose. Bonds
        are made after it, at the first dynamic sub-step."""
        if duration <= 0:
            return
        saved = (self.p.velocity_ratio, self.p.dt_max, self.h, self.t)
        self.p.velocity_ratio, self.p.dt_max, self.h = 0.0, dt, dt
        self.settling = True
        try:
            self.advance(duration)
        finally:
            self.p.velocity_ratio, self.p.dt_max = saved[0], saved[1]
            self.settling = False
        self.h, self.t = saved[2], saved[3]
        self.vel[:] = 0.0
        self.acc[:] = 0.0

    # ---------------------------------------------------------------- outputs / state
    def pose(self) -> np.ndarray:
        out = np.zeros((self.nb, 3))
        out[:, 0:2] = self.cen - self.cen0
        out[:, 2] = self.rot
        out[self.fixed] = 0.0
        return out

    def vertices(self) -> list[np.ndarray]:
        return [self.verts[self.voff[b]:self.voff[b + 1]].copy() for b in range(self.nb)]

    def contact_state(self) -> dict[str, np.ndarray]:
        """Contacts of the last sub-step: vertex points, (vertex block, edge block), normal
        and shear spring force (N/m; positive normal = compression), state 0/1/2 (open,
        sliding, locked) and bond id (-1: none); and the bonds made: blocks, point, length,
        time made, failure time (-1 while intact) and mode (joints.BOND_MODES)."""
        p = self.p
        bonds = {"bond_blocks": self.bond_blocks.copy(), "bond_points": self.bond_point.copy(),
                 "bond_length": self.bond_length.copy(), "bond_made_t": self.bond_made_t.copy(),
                 "bond_failed_t": self.bond_failed_t.copy(),
                 "bond_mode": self.bond_mode.astype(int)}
        if not self.last:
            fo, io, _key, _pair, _np = self._detect()
            m = fo.shape[0]
            return {"points": fo[:, [C_PX, C_PY]].copy(), "blocks": io[:, [C_BV, C_BE]].copy(),
                    "normal_force": np.zeros(m), "shear_force": np.zeros(m),
                    "state": np.zeros(m, int), "bond": np.full(m, -1, int), **bonds}
        fo, io, state, d = self.last["fo"], self.last["io"], self.last["state"], self.last["gap"]
        sgn, dsi, ds0 = self.last["sgn"], self.last["dsi"], self.last["ds0"]
        bond, gap = self.last["bond"], self.last["bond_gap"]
        normal = np.where(state > OPEN, -p.penalty * (d - gap), 0.0)
        slide = sgn * p.friction * np.maximum(normal, 0.0)
        shear = np.where(state == LOCK, p.penalty * p.shear_ratio * (ds0 + dsi),
                         np.where(state == SLIDE, slide, 0.0))
        return {"points": fo[:, [C_PX, C_PY]].copy(), "blocks": io[:, [C_BV, C_BE]].copy(),
                "normal_force": normal, "shear_force": shear, "state": state.astype(int),
                "bond": bond.astype(int), **bonds}

    def bonded_joints(self) -> np.ndarray:
        """Block pairs (lo, hi) with at least one bond made, sorted (n, 2)."""
        if not self.bond_blocks.size:
            return np.zeros((0, 2), np.int64)
        return np.unique(self.bond_blocks, axis=0)

    _STATE = ("t", "h", "verts", "cen", "rot", "vel", "acc", "stress", "hkey", "hpair", "hpt",
              "hnp", "hstate", "htref", "hstretch", "hsgn", "hbond", "hgap", "himp", "body_accel",
              "vertex_loads", "bond_pending", "bond_blocks", "bond_point", "bond_length",
              "bond_gap", "bond_made_t", "bond_failed_t", "bond_mode", "stats", "last")

    def save(self) -> bytes:
        state = {k: getattr(self, k) for k in self._STATE}
        return pickle.dumps(state, protocol=pickle.HIGHEST_PROTOCOL)

    def restore(self, blob: bytes) -> None:
        state = pickle.loads(blob)
        for k in self._STATE:
            v = state[k]
            if isinstance(v, np.ndarray):
                v = v.copy()
            elif isinstance(v, dict):
                v = {a: (b.copy() if isinstance(b, np.ndarray) else b) for a, b in v.items()}
            setattr(self, k, v)
