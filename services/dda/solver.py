"""The DDA time stepper (Shi 1992; paper Eq. 17-21): open-close iteration and step control.

One sub-step of size h from the current geometry:
1. contacts within the range are found at the start (contact.detect) and take over the
   state, shear reference and bond of the same vertex-edge pair from the last sub-step;
2. the system (K + 2M/h^2) D = F + 2M/h v (Eq. 18) plus the contact springs is solved,
   the contact states are re-judged (open -> locked when the vertex penetrates; closed ->
   open past the tension cut-off; locked -> sliding past Mohr-Coulomb mu N + c l; sliding ->
   locked when the slip reverses), and the solve repeats until no state changes;
3. if that takes more than the iteration limit, or a vertex moves more than
   max_displacement_ratio times the block size, h is cut and the sub-step redone;
   otherwise the step is accepted, v = 2 D / h - v (Eq. 17 with beta1 = 1/2, beta2 = 1),
   the vertices move (rigid rotation exactly, strains linearly), stresses accumulate, and
   h grows back towards the largest step.
"""

from __future__ import annotations

import math
import pickle
from dataclasses import dataclass

import numpy as np

from services.dda import assembly
from services.dda.blocks import elastic_matrix, mass_matrices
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

OPEN, SLIDE, LOCK = 0, 1, 2
# Successive cuts of one sub-step for an open-close iteration that does not settle; past
# them the last iterate is taken (and counted in stats["nonconverged"]).
MAX_OPEN_CLOSE_CUTS = 4


@dataclass
class Params:
    """Numerical and joint parameters of a DDA model."""

    penalty: float = 2e8
    shear_ratio: float = 1.0
    friction: float = 0.6  # tan(phi)
    cohesion: float = 0.0  # Pa
    tensile: float = 0.0  # Pa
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


class StepFailed(RuntimeError):
    """The sub-step could not be made to converge above the smallest time step."""


class DdaModel:
    """A set of polygonal blocks, their state and the DDA stepper."""

    def __init__(self, polygons: list[np.ndarray], fixed: list[bool] | np.ndarray,
                 density: np.ndarray, young: np.ndarray, poisson: np.ndarray,
                 params: Params, gravity: float = 9.81):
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
        self.rng = max(params.range_ratio, 2.5 * params.max_disp_ratio) * self.size
        self.eps = params.tol_ratio * self.size
        self.sin_tol = math.sin(math.radians(params.angle_tol_deg))
        self.body_accel = np.array([0.0, -gravity])
        self.vertex_loads = np.zeros_like(self.verts)
        self.load_fn = None  # callable(verts) -> (n_vertices, 2) extra vertex forces
        # State.
        self.t = 0.0
        self.h = params.dt_max
        self.cen = self.cen0.copy()
        self.rot = np.zeros(self.nb)
        self.vel = np.zeros((self.nb, 6))
        self.stress = np.zeros((self.nb, 3))
        self.hkey = np.zeros(0, np.int64)
        self.hstate = np.zeros(0, np.int8)
        self.htref = np.zeros(0)
        self.hsgn = np.zeros(0, np.int8)
        self.hbond = np.zeros(0, bool)
        self.stats = {"substeps": 0, "cuts": 0, "iterations": 0, "nonconverged": 0,
                      "state_changes": 0}
        self.last: dict[str, np.ndarray] = {}
        self._init_contacts()

    # ---------------------------------------------------------------- contacts
    def _detect(self):
        fo, io = detect(self.verts, self.voff, self.cvx, self.fixed, self.rng, self.sin_tol)
        key = io[:, C_VTX] * self.verts.shape[0] + io[:, C_EDG]
        return fo, io, key

    def _init_contacts(self) -> None:
        """Contacts closed at the start are locked, and bonded if the joint has strength."""
        fo, _io, key = self._detect()
        closed = fo[:, C_D0] <= self.eps
        self.hkey = key[closed]
        self.hstate = np.full(self.hkey.size, LOCK, np.int8)
        self.htref = fo[closed, C_T].copy()
        self.hsgn = np.zeros(self.hkey.size, np.int8)
        bonded = (self.p.cohesion > 0) or (self.p.tensile > 0)
        self.hbond = np.full(self.hkey.size, bonded, bool)

    def _history(self, key, fo):
        m = key.size
        state = np.zeros(m, np.int8)
        tref = fo[:, C_T].copy()
        sgn = np.zeros(m, np.int8)
        bond = np.zeros(m, bool)
        if self.hkey.size and m:
            pos = np.searchsorted(self.hkey, key)
            pos = np.minimum(pos, self.hkey.size - 1)
            hit = self.hkey[pos] == key
            hp = pos[hit]
            state[hit] = self.hstate[hp]
            sgn[hit] = self.hsgn[hp]
            bond[hit] = self.hbond[hp]
            closed = hit.copy()
            closed[hit] = self.hstate[hp] > OPEN
            tref[closed] = self.htref[pos[closed]]
        ds0 = (fo[:, C_T] - tref) * fo[:, C_L]
        return state, ds0, sgn, bond

    # ---------------------------------------------------------------- one sub-step
    def _block_terms(self, h: float):
        mom = all_moments(self.verts, self.voff)
        area = mom[:, 0]
        cen = np.ascontiguousarray(mom[:, 1:3])
        mass = mass_matrices(mom, self.rho)
        f = np.zeros((self.nb, 6))
        f[:, 0:2] = (self.rho * area)[:, None] * self.body_accel[None, :]
        f[:, 3:6] -= area[:, None] * self.stress
        vl = self.vertex_loads
        if self.load_fn is not None:
            vl = vl + self.load_fn(self.verts)
        if np.any(vl):
            x = self.verts[:, 0] - cen[self.vblock, 0]
            y = self.verts[:, 1] - cen[self.vblock, 1]
            fx, fy = vl[:, 0], vl[:, 1]
            g = np.column_stack([fx, fy, -y * fx + x * fy, x * fx, y * fy, 0.5 * (y * fx + x * fy)])
            np.add.at(f, self.vblock, g)
        mv = self.mov
        kd = mass[mv] * (2.0 / (h * h))
        kd[:, 3:6, 3:6] += area[mv, None, None] * self.emat[mv]
        rhs = f[mv] + (2.0 / h) * np.einsum("bij,bj->bi", mass[mv], self.vel[mv])
        return cen, kd, rhs

    def _attempt(self, h, cen, kd, rhs0, fo, io, gn, gs, state0, ds0, sgn0, bond0):
        """Open-close iteration at step size h. Returns (ok, D, state, sgn, bond, d, dsi)."""
        p = self.p
        kn = p.penalty
        ks = p.penalty * p.shear_ratio
        mu = p.friction
        d0 = fo[:, C_D0]
        ell = fo[:, C_ELL]
        bv, be = io[:, C_BV], io[:, C_BE]
        state, sgn, bond = state0.copy(), sgn0.copy(), bond0.copy()
        m = state.size
        nm = self.mov.size
        eps = self.eps
        d = d0.copy()
        dsi = np.zeros(m)
        dm = np.zeros((nm, 6))
        for _it in range(p.max_iterations):
            self.stats["iterations"] += 1
            closed = state > OPEN
            ann = np.where(closed, kn, 0.0)
            ass = np.where(state == LOCK, ks, 0.0)
            asn = np.where(state == SLIDE, -sgn * mu * kn, 0.0)
            rhs = rhs0.copy()
            assembly.contact_rhs(gn, gs, ann, ass, asn, d0, ds0, bv, be, self.midx, rhs)
            dm = assembly.solve(kd, gn, gs, ann, ass, asn, bv, be, self.midx, rhs,
                                x0=dm if _it else None)
            dfull = np.zeros((self.nb, 6))
            dfull[self.mov] = dm
            dd = np.concatenate([dfull[bv], dfull[be]], axis=1)
            d = d0 + np.einsum("ij,ij->i", gn, dd)
            dsi = np.einsum("ij,ij->i", gs, dd)
            new = state.copy()
            nsgn = sgn.copy()
            normal = -kn * d
            tcap = np.where(bond, p.tensile * ell, 0.0)
            # open -> locked
            new[(~closed) & (d < -eps)] = LOCK
            # closed -> open beyond the tension cut-off (a broken bond never heals)
            opening = closed & (d > tcap / kn)
            new[opening] = OPEN
            bond &= ~opening
            # locked -> sliding beyond Mohr-Coulomb
            lk = closed & ~opening & (state == LOCK)
            shear = ks * (ds0 + dsi)
            cap = mu * np.maximum(normal, 0.0) + np.where(bond, p.cohesion * ell, 0.0)
            slip = lk & (np.abs(shear) > cap + ks * eps)  # hysteresis band ks eps
            new[slip] = SLIDE
            nsgn[slip] = np.sign(ds0 + dsi)[slip].astype(np.int8)
            bond &= ~slip
            # sliding -> locked when the slip would reverse: the shear stretch of a
            # spring-slider (elastic part ds0 + dsi) falls below the capacity. This is the
            # exact complement of the lock -> slide test, so one contact cannot cycle.
            sl = closed & ~opening & (state == SLIDE)
            stick = sl & (sgn * ks * (ds0 + dsi) < cap)
            new[stick] = LOCK
            changed = np.count_nonzero((new != state) | (nsgn != sgn))
            self.stats["state_changes"] += int(changed)
            if changed == 0:
                return True, dm, state, sgn, bond, d, dsi
            state, sgn = new, nsgn
        return False, dm, state, sgn, bond, d, dsi

    def _max_vertex_displacement(self, dm: np.ndarray, cen: np.ndarray) -> float:
        if dm.size == 0:
            return 0.0
        dfull = np.zeros((self.nb, 6))
        dfull[self.mov] = dm
        dv = dfull[self.vblock]
        x = self.verts[:, 0] - cen[self.vblock, 0]
        y = self.verts[:, 1] - cen[self.vblock, 1]
        u = dv[:, 0] - y * dv[:, 2] + x * dv[:, 3] + 0.5 * y * dv[:, 5]
        v = dv[:, 1] + x * dv[:, 2] + y * dv[:, 4] + 0.5 * x * dv[:, 5]
        return float(np.sqrt(u * u + v * v).max())

    def substep(self, h: float) -> float:
        """Advance by at most h (less if the step is cut); returns the step size taken."""
        p = self.p
        fo, io, key = self._detect()
        state0, ds0, sgn0, bond0 = self._history(key, fo)
        edge_xy = self.verts[io[:, C_EDG]]
        oc_cuts = 0
        while True:
            cen, kd, rhs0 = self._block_terms(h)
            gn, gs = assembly.contact_vectors(
                fo[:, C_T], fo[:, C_L], fo[:, C_NX], fo[:, C_NY], fo[:, C_PX], fo[:, C_PY],
                io[:, C_BV], io[:, C_BE], cen, edge_xy[:, 0].copy(), edge_xy[:, 1].copy())
            ok, dm, state, sgn, bond, d, dsi = self._attempt(
                h, cen, kd, rhs0, fo, io, gn, gs, state0, ds0, sgn0, bond0)
            umax = self._max_vertex_displacement(dm, cen)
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
        self._accept(h, cen, dm, fo, io, key, state, sgn, bond, d, dsi, ds0)
        return h

    def _accept(self, h, cen, dm, fo, io, key, state, sgn, bond, d, dsi, ds0) -> None:
        p = self.p
        mv = self.mov
        dfull = np.zeros((self.nb, 6))
        dfull[mv] = dm
        self.vel[mv] = p.velocity_ratio * (2.0 * dm / h - self.vel[mv])
        # Vertices: exact rigid rotation about the centroid, strains linear (Eq. 10).
        dv = dfull[self.vblock]
        x = self.verts[:, 0] - cen[self.vblock, 0]
        y = self.verts[:, 1] - cen[self.vblock, 1]
        c, s = np.cos(dv[:, 2]), np.sin(dv[:, 2])
        nx = cen[self.vblock, 0] + dv[:, 0] + c * x - s * y + dv[:, 3] * x + 0.5 * dv[:, 5] * y
        ny = cen[self.vblock, 1] + dv[:, 1] + s * x + c * y + dv[:, 4] * y + 0.5 * dv[:, 5] * x
        sel = self.vmov
        self.verts[sel, 0] = nx[sel]
        self.verts[sel, 1] = ny[sel]
        self.cen[mv] += dm[:, 0:2]
        self.rot[mv] += dm[:, 2]
        self.stress[mv] += np.einsum("bij,bj->bi", self.emat[mv], dm[:, 3:6])
        # Contact history for the next sub-step.
        keep = state > OPEN
        self.hkey = key[keep]
        self.hstate = state[keep]
        # Shear reference (edge parameter) such that (t - tref) L is the elastic shear
        # stretch at the start of the next step: the locked spring's stretch, or for a
        # sliding contact the stretch that carries the friction force mu N.
        kn = p.penalty
        ks = kn * p.shear_ratio
        normal = np.where(state > OPEN, -kn * d, 0.0)
        slide_force = sgn * p.friction * np.maximum(normal, 0.0)
        stretch = np.where(state == SLIDE, slide_force / ks, ds0 + dsi)
        t_new = fo[:, C_T] + dsi / fo[:, C_L]
        self.htref = (t_new - stretch / fo[:, C_L])[keep]
        self.hsgn = sgn[keep]
        self.hbond = bond[keep]
        shear = np.where(state == LOCK, ks * (ds0 + dsi),
                         np.where(state == SLIDE, slide_force, 0.0))
        self.last = {
            "points": fo[:, [C_PX, C_PY]].copy(),
            "blocks": io[:, [C_BV, C_BE]].copy(),
            "normal_force": normal,
            "shear_force": shear,
            "state": state.astype(int),
            "gap": d.copy(),
        }
        self.t += h
        self.stats["substeps"] += 1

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
        if not self.last:
            fo, io, _key = self._detect()
            m = fo.shape[0]
            return {"points": fo[:, [C_PX, C_PY]].copy(), "blocks": io[:, [C_BV, C_BE]].copy(),
                    "normal_force": np.zeros(m), "shear_force": np.zeros(m),
                    "state": np.zeros(m, int)}
        return {k: v.copy() for k, v in self.last.items() if k != "gap"}

    _STATE = ("t", "h", "verts", "cen", "rot", "vel", "stress", "hkey", "hstate", "htref",
              "hsgn", "hbond", "body_accel", "vertex_loads", "stats", "last")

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
