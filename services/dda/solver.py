"""The DDA model (Shi 1992; paper Eq. 16-21): its state, bonding, outputs and save/restore;
the stepping itself is compiled whole in `kernel` (one call advances a coupling window).

One sub-step of size h from the current geometry:
1. contacts within the range are found at the start (contact.detect) and take over the
   state, shear stretch and bond of the same contact of the last sub-step (joints: the same
   block pair and contact point, whichever vertex-edge candidate the geometry picks);
2. the system (K + c2 M) D = F + M (c1 v + c0 a) (Eq. 18 in Newmark form) plus the contact
   springs is solved, the contact states are re-judged by the open-close rules (joints), and
   the solve repeats until no contact opens or closes or starts to slide; then the bonds are
   checked on that solution by the extended Mohr-Coulomb criterion with tension cut-off, and
   if one breaks the iteration goes on;
3. if that takes more than the iteration limit, a vertex moves more than
   max_displacement_ratio times the block size, or a contact penetrates deeper than
   max_penetration_ratio of the contact range, h is cut and the sub-step redone; at the
   smallest step the run fails (StepFailed names the blocks), as it does when a vertex is
   found inside another block. Otherwise the step is accepted: a and v by Newmark, the
   vertices move (rigid rotation exactly, strains linearly), stresses accumulate, and h
   grows back towards the largest.

Time integration: Eq. 17 as the paper states it (Newmark beta1 = 1/2, beta2 = 1, Shi's
scheme). Its numerical damping makes an impact lose energy as roughly exp(-pi omega h / 4),
omega the contact's frequency, so an impact's restitution depends on the step. With
Params.restitution set, impacts are taken out of that: from the step in which a contact
closes faster than an impact speed (|g| / omega, at least 1 mm/s) until it opens again or
has been closed for two of its periods, the steps are Newmark's average acceleration
(beta = 1/4, gamma = 1/2, no numerical damping) of at most 0.05 / omega, ended where a
contact of the impact is expected to close or open, and a normal dashpot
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
from dataclasses import dataclass

import numpy as np

from services.dda import kernel
from services.dda.blocks import elastic_matrix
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
    C_VV,
)
from services.dda.geometry import all_moments, convex_vertices
from services.dda.joints import (
    BOND_MODES,
    INTACT,
    LOCK,
    OPEN,
    SLIDE,
    damping_ratio,
    match_history,
    pair_frames,
    take_history,
)

__all__ = ["LOCK", "OPEN", "SLIDE", "DdaModel", "Params", "StepFailed"]

# Blocks above which conjugate gradients with the block-Jacobi preconditioner are used
# rather than CG under a cached profile LDL^T (kernel._solve). Measured on ntdda's brick
# wall (`bench/dda_vs_ntdda.py --sizes 211,821 --n-direct K`, ms per step, 2 cores, one of
# them busy with an OpenFOAM run): at 211 blocks the cached factors take 2.6 ms a step and
# Jacobi-CG 3.6 (its 79 iterations a solve against the factors' 1-10), at 821 blocks the
# factors take 39 ms and Jacobi-CG 17.5: their fill grows about as N^1.5 on a brick wall.
N_DIRECT = 400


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
    reiterate_shear: bool = True  # solve again when a contact starts to slide (off: ntdda)
    lock_initial: bool = True  # contacts closed at t = 0 start locked, as in ntdda (else open)
    bond_distance: float = 0.015  # m: contacts closer than this are bonded
    bond_min_length: float = 0.1  # m: bond length of a point contact (tip or corner on a face)
    n_direct: int = N_DIRECT
    max_penetration_ratio: float = 0.5  # deepest contact penetration / the contact range


_HIST = ("hkey", "hpair", "hpt", "hnp", "hstate", "hsgn", "htref", "hstretch", "hbond",
         "hgap", "himp")
_HIST_DTYPES = (np.int64, np.int64, np.float64, np.float64, np.int8, np.int8, np.float64,
                np.float64, np.int64, np.float64, np.float64)
_LAST = ("fo", "io", "state", "sgn", "gap", "dsi", "ds0", "bond", "bond_gap")


def _no_factors():
    z = np.zeros(0, np.int64)
    f = np.zeros(0)
    return (z, z, z, z, f, f, np.zeros(1))


class StepFailed(RuntimeError):
    """A step could not be taken: it did not converge, or let a contact penetrate too deep,
    above the smallest time step, or a block was found inside another. `blocks` names the
    pair (indices; -1 when none)."""

    def __init__(self, message: str, blocks: tuple[int, int] = (-1, -1)) -> None:
        super().__init__(message)
        self.blocks = blocks


class DdaModel:
    """A set of polygonal blocks, their state and the DDA stepper."""

    def __init__(self, polygons: list[np.ndarray], fixed: list[bool] | np.ndarray,
                 density: np.ndarray, young: np.ndarray, poisson: np.ndarray,
                 params: Params, gravity: float = 9.81, bondable: np.ndarray | None = None,
                 names: list[str] | None = None):
        self.p = params
        self.names = list(names) if names else []
        self.nb = len(polygons)
        nvs = [len(v) for v in polygons]
        self.voff = np.zeros(self.nb + 1, np.int64)
        self.voff[1:] = np.cumsum(nvs)
        self.verts = np.ascontiguousarray(np.vstack(polygons).astype(float))
        self.cvx = np.concatenate([convex_vertices(np.asarray(v, float)) for v in polygons])
        self.fixed = np.asarray(fixed, bool).copy()
        self.rho = np.asarray(density, float).copy()
        self.emat = np.ascontiguousarray([elastic_matrix(e, nu, params.plane)
                                          for e, nu in zip(young, poisson, strict=True)])
        self.mov = np.flatnonzero(~self.fixed).astype(np.int64)
        self.midx = np.full(self.nb, -1, np.int64)
        self.midx[self.mov] = np.arange(self.mov.size)
        self.vblock = np.repeat(np.arange(self.nb), nvs)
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
        # Probe loads (Eq. 22-23): global vertex indices of each probe's edge, its position
        # along the edge and tributary length (set_probes), and its pressure.
        self.probe_i0 = np.zeros(0, np.int64)
        self.probe_i1 = np.zeros(0, np.int64)
        self.probe_t = np.zeros(0)
        self.probe_length = np.zeros(0)
        self.pressure = np.zeros(0)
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
        # Bond registry: one row per bond made (joints module docstring).
        self.bond_pending = self.strength
        self.bond_blocks = np.zeros((0, 2), np.int64)
        self.bond_point = np.zeros((0, 2))
        self.bond_length = np.zeros(0)
        self.bond_gap = np.zeros(0)
        self.bond_made_t = np.zeros(0)
        self.bond_failed_t = np.zeros(0)  # -1 while intact
        self.bond_mode = np.zeros(0, np.int8)  # joints.BOND_MODES
        self._stats = np.zeros(len(kernel.STAT_NAMES), np.int64)
        self.last: dict[str, np.ndarray] = {}
        self._fac = _no_factors()
        self._fac_ok = False
        self._init_contacts()

    @property
    def stats(self) -> dict[str, int]:
        """Counters since the start: sub-steps, cuts, open-close iterations, ..."""
        return dict(zip(kernel.STAT_NAMES, self._stats.tolist(), strict=True))

    def set_probes(self, i0: np.ndarray, i1: np.ndarray, t: np.ndarray,
                   length: np.ndarray) -> None:
        """Probe points for Eq. 22-23: edge end vertices (global), position, tributary length."""
        self.probe_i0 = np.ascontiguousarray(i0, np.int64)
        self.probe_i1 = np.ascontiguousarray(i1, np.int64)
        self.probe_t = np.ascontiguousarray(t, float)
        self.probe_length = np.ascontiguousarray(length, float)
        self.pressure = np.zeros(self.probe_t.size)

    # ---------------------------------------------------------------- contacts
    def _detect(self):
        fo, io, key, _pairs = kernel.detect(self.verts, self.voff, self.cvx, self.fixed,
                                            self.rng, self.sin_tol)
        pair, npair = pair_frames(io[:, C_BV].copy(), io[:, C_BE].copy(), fo[:, C_NX].copy(),
                                  fo[:, C_NY].copy(), self.nb)
        return fo, io, key, pair, npair

    def _hist(self) -> tuple:
        return tuple(np.ascontiguousarray(getattr(self, k), dtype=dt)
                     for k, dt in zip(_HIST, _HIST_DTYPES, strict=True))

    def _set_hist(self, hist) -> None:
        for k, v in zip(_HIST, hist, strict=True):
            setattr(self, k, v)

    def _init_contacts(self) -> None:
        """Contacts closed at the start (within the open-close tolerance) are locked, unless
        Params.lock_initial is off (then every contact starts open)."""
        fo, _io, key, pair, npair = self._detect()
        closed = (fo[:, C_D0] <= self.eps) & self.p.lock_initial
        n = int(closed.sum())
        self._set_hist((key[closed], pair[closed], fo[closed][:, [C_PX, C_PY]],
                        npair[closed], np.full(n, LOCK, np.int8), np.zeros(n, np.int8),
                        fo[closed, C_T], np.zeros(n), np.full(n, -1, np.int64), np.zeros(n),
                        np.full(n, -1.0)))

    def make_bonds(self) -> int:
        """Bond every contact closer than bond_distance between blocks that may bond
        (concrete placed between units): locked, its normal spring at rest at the current
        gap, its length the contact length (at least bond_min_length). Returns the number
        of bonds made."""
        p = self.p
        self.bond_pending = False
        fo, io, key, pair, npair = self._detect()
        pts = np.ascontiguousarray(fo[:, [C_PX, C_PY]])
        src, exact, _used = match_history(key, pair, pts, npair, self.hkey, self.hpair,
                                          self.hpt, self.hnp,
                                          self.rng + p.max_disp_ratio * self.size)
        state, sgn, ds0, bond, gap = take_history(
            src, exact, npair, fo[:, C_T].copy(), fo[:, C_L].copy(), self.hstate, self.hsgn,
            self.htref, self.hstretch, self.hnp, self.hbond, self.hgap)
        imp = np.full(src.size, -1.0)
        imp[src >= 0] = self.himp[src[src >= 0]]
        bv, be = io[:, C_BV], io[:, C_BE]
        d0 = fo[:, C_D0]
        idx = np.flatnonzero((d0 < p.bond_distance) & self.bondable[bv, be] & (bond < 0))
        nb0 = self.bond_failed_t.size
        bond[idx] = np.arange(nb0, nb0 + idx.size)
        gap[idx] = np.maximum(d0[idx], 0.0)
        # a sliding contact is locked by the bond with the stretch that carries its force
        sl = idx[state[idx] == SLIDE]
        ks = p.penalty * p.shear_ratio
        ds0[sl] = sgn[sl] * p.friction * np.maximum(-p.penalty * d0[sl], 0.0) / ks
        state[idx] = LOCK
        lohi = np.column_stack([np.minimum(bv, be), np.maximum(bv, be)])
        self.bond_blocks = np.vstack([self.bond_blocks, lohi[idx]])
        self.bond_point = np.vstack([self.bond_point, pts[idx]])
        self.bond_length = np.concatenate([self.bond_length,
                                           np.maximum(fo[idx, C_ELL], p.bond_min_length)])
        self.bond_gap = np.concatenate([self.bond_gap, gap[idx]])
        self.bond_made_t = np.concatenate([self.bond_made_t, np.full(idx.size, self.t)])
        self.bond_failed_t = np.concatenate([self.bond_failed_t, np.full(idx.size, -1.0)])
        self.bond_mode = np.concatenate([self.bond_mode, np.full(idx.size, INTACT, np.int8)])
        keep = state > OPEN
        # shear reference on the edge such that (t - tref) L is the stretch ds0
        tref = fo[:, C_T] - ds0 / fo[:, C_L]
        self._set_hist((key[keep], pair[keep], pts[keep], npair[keep], state[keep],
                        sgn[keep], tref[keep], ds0[keep], bond[keep], gap[keep], imp[keep]))
        return int(idx.size)

    # ---------------------------------------------------------------- driving
    def _params(self) -> tuple[np.ndarray, np.ndarray]:
        p = self.p
        pf = np.zeros(kernel.N_PF)
        pf[kernel.F_KN] = p.penalty
        pf[kernel.F_KS] = p.penalty * p.shear_ratio
        pf[kernel.F_MU] = p.friction
        pf[kernel.F_COH] = p.cohesion
        pf[kernel.F_TEN] = p.tensile
        pf[kernel.F_DT_MAX] = p.dt_max
        pf[kernel.F_DT_MIN] = p.dt_min
        pf[kernel.F_ALLOWED] = p.max_disp_ratio * self.size
        pf[kernel.F_EPS] = self.eps
        pf[kernel.F_RNG] = self.rng
        pf[kernel.F_SIN_TOL] = self.sin_tol
        pf[kernel.F_GROWTH] = p.growth
        pf[kernel.F_VRATIO] = 0.0 if self.settling else p.velocity_ratio
        pf[kernel.F_ZETA] = self.zeta
        pf[kernel.F_MATCH_TOL] = self.rng + p.max_disp_ratio * self.size
        pf[kernel.F_PEN_MAX] = p.max_penetration_ratio * self.rng
        pi = np.zeros(kernel.N_PI, np.int64)
        pi[kernel.I_MAXIT] = p.max_iterations
        pi[kernel.I_IMPACTS] = int(self.impacts)
        pi[kernel.I_REITERATE] = int(p.reiterate_shear)
        pi[kernel.I_SETTLING] = int(self.settling)
        pi[kernel.I_DENSE_LIMIT] = kernel.DENSE_LIMIT
        pi[kernel.I_N_DIRECT] = p.n_direct
        pi[kernel.I_MAXKRYLOV] = kernel.MAX_KRYLOV
        return pf, pi

    def _last_tuple(self):
        if self.last:
            return tuple(self.last[k] for k in _LAST)
        m = 0
        return (np.zeros((m, 8)), np.zeros((m, 5), np.int64), np.zeros(m, np.int8),
                np.zeros(m, np.int8), np.zeros(m), np.zeros(m), np.zeros(m),
                np.zeros(m, np.int64), np.zeros(m))

    def advance(self, duration: float) -> None:
        """Advance exactly by `duration` with as many sub-steps as needed (one kernel call)."""
        if self.bond_pending and not self.settling:
            self.make_bonds()
        pf, pi = self._params()
        tt = np.array([self.t, self.h])
        pressure = (np.ascontiguousarray(self.pressure, float)
                    if self.pressure.size and np.any(self.pressure) else np.zeros(0))
        status, info, h, hist, last, fac, fac_ok = kernel.advance(
            float(duration), self.verts, self.voff, self.cvx, self.fixed, self.rho, self.emat,
            self.mov, self.midx, self.cen, self.rot, self.vel, self.acc, self.stress,
            self._hist(), self.bond_length, self.bond_failed_t, self.bond_mode,
            np.ascontiguousarray(self.vertex_loads, float), self.probe_i0, self.probe_i1,
            self.probe_t, self.probe_length, pressure,
            np.ascontiguousarray(self.body_accel, float), tt, pf, pi, self._stats,
            self._last_tuple(), self._fac, self._fac_ok)
        self._set_hist(hist)
        self.last = dict(zip(_LAST, last, strict=True))
        self._fac, self._fac_ok = fac, fac_ok
        self.t, self.h = float(tt[0]), float(tt[1])
        if status != kernel.OK:
            raise StepFailed(self._failure(info, h), (int(info[1]), int(info[2])))

    def block_name(self, b: int) -> str:
        return self.names[b] if self.names else f"block {b}"

    def _failure(self, info: np.ndarray, h: float) -> str:
        kind = int(info[0])
        a, b = (self.block_name(int(info[k])) for k in (1, 2))
        mm = 1e3 * info[3]
        lim = 1e3 * info[4]
        penalty = (f"the penalty {self.p.penalty:.3g} N/m (dda.penalty_N_per_m) is too soft "
                   f"for the load, or the time step too long")
        if kind == kernel.FAIL_PENETRATION:
            return (f"{a} penetrates {b} by {mm:.2f} mm, more than {lim:.2f} mm "
                    f"(dda.max_penetration_ratio of the contact range), even at the smallest "
                    f"time step {h:.3g} s: {penalty}")
        if kind == kernel.FAIL_PASS_THROUGH:
            return (f"{a} has passed into {b} ({mm:.2f} mm deep, the contact lost): "
                    f"{penalty}")
        return (f"displacement {info[3]:.3g} m in a step of {h:.3g} s exceeds "
                f"{info[4]:.3g} m at the smallest time step")

    def settle(self, duration: float, dt: float) -> None:
        """Static relaxation (Shi's dynamic ratio 0: velocities and accelerations dropped
        after every step) for `duration` at step `dt`; the blocks end at rest on their
        supports. The clock is reset afterwards; the displacements stay in the pose. Bonds
        are made after it, at the first dynamic sub-step."""
        if duration <= 0:
            return
        saved = (self.p.dt_max, self.h, self.t)
        self.p.dt_max, self.h = dt, dt
        self.settling = True
        try:
            self.advance(duration)
        finally:
            self.p.dt_max = saved[0]
            self.settling = False
        self.h, self.t = saved[1], saved[2]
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

    # The state save() carries: arrays, scalars and the last sub-step's contacts. The cached
    # factors are not state: they are dropped at save and restore, so that a restored run
    # solves exactly as the saved one went on to.
    _STATE = ("t", "h", "verts", "cen", "rot", "vel", "acc", "stress", *_HIST, "body_accel",
              "vertex_loads", "pressure", "bond_pending", "bond_blocks", "bond_point",
              "bond_length", "bond_gap", "bond_made_t", "bond_failed_t", "bond_mode",
              "_stats", "last")
    # Arrays with one row per contact (the history) or per bond made: any count.
    _BONDS = ("bond_blocks", "bond_point", "bond_length", "bond_gap", "bond_made_t",
              "bond_failed_t", "bond_mode")

    def save(self) -> dict:
        """The whole state as a dict of arrays and scalars (copies), for rollback; the unit
        packs it as data (services.protocol.state), never as a pickle."""
        self._fac_ok = False
        out = {}
        for k in self._STATE:
            v = getattr(self, k)
            if isinstance(v, np.ndarray):
                v = v.copy()
            elif isinstance(v, dict):
                v = {a: (b.copy() if isinstance(b, np.ndarray) else b) for a, b in v.items()}
            out[k] = v
        return out

    def restore(self, state: dict) -> None:
        """Take over a state from `save()`, checked first (StateError naming the key) against
        this model's layout: the same arrays, dtypes and block/vertex counts, finite values,
        contact keys, block pairs, bond ids and indices inside the model, so that no restored
        value can send the compiled kernels outside their arrays."""
        from services.protocol.state import StateError, check_array, check_float, conform

        if not isinstance(state, dict) or set(state) != set(self._STATE):
            raise StateError(f"[model] expected the keys {sorted(self._STATE)}")
        free = (*_HIST, *self._BONDS)
        fixed = {k: getattr(self, k) for k in self._STATE if k not in (*free, "last")}
        new = conform({k: state[k] for k in fixed}, fixed, "")
        new["h"] = check_float(new["h"], "h", 0.0, self.p.dt_max)
        if new["h"] <= 0.0:
            raise StateError("[h] expected a positive sub-step")
        if np.any(new["_stats"] < 0):
            raise StateError("[_stats] expected counts >= 0")
        nv, nb = self.verts.shape[0], self.nb
        rows = {k: conform(state[k], getattr(self, k), k, free_length=(k,)) for k in free}
        for group in (_HIST, self._BONDS):
            n = rows[group[0]].shape[0]
            for k in group:
                if rows[k].shape[0] != n:
                    raise StateError(f"[{k}] has {rows[k].shape[0]} rows; {group[0]} has {n}")
        nbond = rows["bond_blocks"].shape[0]
        if rows["hkey"].size:
            key = rows["hkey"]
            if key.min() < 0 or key.max() >= nv * nv or np.any(np.diff(key) <= 0):
                raise StateError(f"[hkey] expected increasing contact keys in [0, {nv * nv})")
            if rows["hpair"].min() < 0 or rows["hpair"].max() >= nb * nb:
                raise StateError(f"[hpair] expected block-pair keys in [0, {nb * nb})")
            if (np.any(rows["hstate"] < OPEN) or np.any(rows["hstate"] > LOCK)
                    or np.any(np.abs(rows["hsgn"]) > 1)):
                raise StateError("[hstate] expected contact states 0, 1, 2 and signs -1, 0, 1")
            if rows["hbond"].min() < -1 or rows["hbond"].max() >= nbond:
                raise StateError(f"[hbond] expected bond ids in [-1, {nbond})")
        if nbond:
            if rows["bond_blocks"].min() < 0 or rows["bond_blocks"].max() >= nb:
                raise StateError(f"[bond_blocks] expected block indices in [0, {nb})")
            if (rows["bond_mode"].min() < INTACT
                    or rows["bond_mode"].max() >= len(BOND_MODES)):
                raise StateError(f"[bond_mode] expected modes in [0, {len(BOND_MODES)})")
        last = state["last"]
        if not isinstance(last, dict):
            raise StateError("[last] expected a map")
        if last:
            if set(last) != set(_LAST):
                raise StateError(f"[last] expected the keys {sorted(_LAST)}")
            fo = check_array(last["fo"], "last.fo", np.float64, (None, 8))
            m = fo.shape[0]
            io = check_array(last["io"], "last.io", np.int64, (m, 5))
            one = {"state": np.int8, "sgn": np.int8, "gap": np.float64, "dsi": np.float64,
                   "ds0": np.float64, "bond": np.int64, "bond_gap": np.float64}
            last = {"fo": fo, "io": io, **{k: check_array(last[k], f"last.{k}", dt, (m,))
                                           for k, dt in one.items()}}
            if m and (io[:, [C_VTX, C_EDG]].min() < 0 or io[:, [C_VTX, C_EDG]].max() >= nv
                      or io[:, [C_BV, C_BE]].min() < 0 or io[:, [C_BV, C_BE]].max() >= nb
                      or io[:, C_VV].min() < -1 or io[:, C_VV].max() >= nv
                      or last["bond"].min() < -1 or last["bond"].max() >= nbond
                      or np.any(last["state"] < OPEN) or np.any(last["state"] > LOCK)):
                raise StateError("[last] holds vertex, block, bond indices or states outside "
                                 "the model")
        self._fac_ok = False
        for k, v in (*new.items(), *rows.items(), ("last", last)):
            setattr(self, k, v)
