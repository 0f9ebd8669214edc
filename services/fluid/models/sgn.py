"""One-dimensional Serre-Green-Naghdi (SGN) model: fully nonlinear, weakly dispersive.

Equations (Seabra-Santos et al. 1987; Lannes & Bonneton 2009), depth h = zeta - b, flux q = h u:

    h_t + q_x = 0
    q_t + (h u^2 + g h^2 / 2)_x + g h b_x = h a_nh                      (momentum)
    (h + hT) a_nh = hT[g zeta_x] - hQ(u)                                 (elliptic, per stage)
    hT w = h b_x^2 w - (h^3/3 w_x)_x + 1/2 (h^2 b_x w)_x - 1/2 h^2 b_x w_x
    hQ(u) = (2/3 h^3 u_x^2 + 1/2 h^2 u^2 b_xx)_x + b_x (h^2 u_x^2 + h u^2 b_xx)

a_nh is the non-hydrostatic part of the Lagrangian acceleration a = u_t + u u_x = -g zeta_x +
a_nh. The pressure is p = rho g (zeta - z) + rho [G1 (h^2 - s^2)/2 + G2 (h - s)], s = z - b,
G1 = -a_x + 2 u_x^2, G2 = b_x a + u^2 b_xx (the same closure gives the momentum equation above).

Numerics: finite volume, MUSCL + hydrostatic reconstruction (Audusse et al. 2004) with an HLL
flux: well balanced (lake at rest exact) and positive (wet/dry fronts for run-up); the
dispersive acceleration from a tridiagonal solve in every SSP-RK2 stage (sgn_kernels.py).
The bed slope and curvature in the dispersive operator come from the bed smoothed over
fluid.bed_smoothing_depths (SGN assumes a smooth bed; kinks must not give a grid-dependent
b_xx). Dispersion is off in dry or very shallow cells (h < 1e-3 d) and where the wave breaks:
onset where the front is steep, |zeta_t| > gamma sqrt(g h) (Kazolea et al. 2014), or where the
crest flow is fast, |u| / sqrt(g h) > kappa / (1 + kappa) (the kinematic form of Tonelli &
Petti's 2009 crest height kappa d: a standing crest at a wall, u = 0, is not breaking), end
below half of both; the dispersive term fades out/in over fluid.breaking_ramp_s on the
flagged cells and two cells around them. The wall pressure handed on (wall_pressure) has the
SGN profile at a wall and integrates to the model's own wall force (wall_force: the momentum
flux the scheme puts through the wall face, hydrostatic plus the dispersive operator's discrete
flux), so breaking near the wall is in it as the model has it.

Boundaries: seaward, by fluid.inlet: "extend" (default) starts the grid seaward of x = 0 so
that the whole initial wave is inside at t = 0 (the paper puts the crest on the inlet and
feeds the rest through it; for a permanent wave this is the same surface at x >= 0, without
the start-up error of feeding a steep wave through a boundary), with an absorbing end;
"generate" feeds the incident wave (wave.theory, the same wave every model starts from)
through the incoming Riemann invariant and a relaxation zone of fluid.inlet_zone_depths
(reflected waves leave through the outgoing invariant and are damped in the zone);
"absorb" (still-water target) or "wall". Shoreward: the caisson's seaward face
(scene.wall.x) as a reflecting wall (ghost cells mirrored); with two-way coupling it moves
with the caisson's pose: its velocity enters the mirrored ghost velocity and its
acceleration the elliptic boundary condition a = a_wall, so the wall pressure carries the
added-mass reaction of the water (rho h^2 / sqrt(3) for a wall on a flat bed). Without a wall
the domain ends at the scene's end (wall or absorbing, fluid.outlet).

Porous layer: the model bed under the layer is the layer's bottom (top of the core) and the
water column includes the layer; in the fraction f of the column inside the layer the law of
services/scene/porous.py acts on the depth-averaged velocity u, taken as the layer's
superficial (filter) velocity: (1 + f (m - 1)) u_t = (...) - f (A u + B u|u|) / rho (van
Gent 1995 by default: m = (1 + C_A) / n). Drag is integrated implicitly (exact
backward-Euler quadratic). Simplification: the layer's storage porosity is not modelled
(the column in the layer holds water as open water does).
"""

from __future__ import annotations

import math

import numpy as np

from services.fluid.models import sgn_kernels as K
from services.fluid.models.solitary import wave_of
from services.scene.model import Scene

LIMITERS = {"minmod": 0, "vanalbada": 1, "mc": 2}


class SGNModel:
    """SGN solver on x in [0, wall.x] (or [0, domain end]); see the module docstring."""

    name = "sgn"

    def __init__(self, scene: Scene, two_way: bool = False) -> None:
        fs = scene.scenario.fluid
        self.scene = scene
        self.two_way = two_way
        self.g = scene.water.gravity
        self.rho = scene.water.density
        self.still = scene.water.still_level
        d = scene.wave.depth
        w = scene.wave
        # the scene's incident wave (wave.theory), the same in every model: in the domain at
        # t = 0 and, with inlet = "generate", fed through the inlet
        self.init_wave = self.inlet_wave = wave_of(scene)
        x1 = scene.wall.x if scene.wall is not None else scene.domain[1]
        x0 = 0.0
        zone = fs.inlet_zone_depths * d if fs.inlet != "wall" else 0.0
        if fs.inlet == "extend":
            # the whole wave in the domain at t = 0 (eta < 1e-4 H beyond, at most 40 d),
            # then the absorbing zone
            ext = min(self.init_wave.extent, 40.0 * d)
            x0 = min(0.0, w.crest_x - ext - zone)
        self.x0, self.x1 = float(x0), float(x1)
        n = max(8, round((self.x1 - self.x0) / fs.cell_size_m))
        self.n = n
        self.dx = (self.x1 - self.x0) / n
        self.xc = self.x0 + (np.arange(n) + 0.5) * self.dx
        self.cfl = fs.cfl
        self.limiter = LIMITERS[fs.limiter]
        self.dispersive = bool(fs.dispersion)
        self.use_breaking = bool(fs.breaking) and self.dispersive
        self.gamma = fs.breaking_gamma
        self.kappa = fs.breaking_kappa
        self.heps = 1e-8 * d
        self.hdisp = 1e-3 * d
        # Bed: the solid ground, with the porous layer's bottom under the layer.
        b = scene.bed_level(self.xc)
        self.porous = False
        self.inflow: tuple[float, float] | None = None  # fixed inlet state (h, u), tests
        self.ptop = np.zeros(n)
        self.pbot = np.zeros(n)
        self.pmask = np.zeros(n, dtype=bool)
        self.ca_n = 0.0
        self.alpha = self.beta = 0.0
        if scene.porous is not None:
            p = scene.porous
            lo, hi = p.top[0, 0], p.top[-1, 0]
            inside = (self.xc >= lo) & (self.xc <= hi)
            top = np.interp(self.xc, p.top[:, 0], p.top[:, 1])
            bot = np.interp(self.xc, p.bottom[:, 0], p.bottom[:, 1])
            inside &= top > bot + 1e-9
            b = np.where(inside, np.minimum(b, bot), b)
            self.set_porous(inside, top, bot, p.law.linear, p.law.quadratic, p.law.inertia)
        self.b = b
        self.wall = scene.wall is not None
        # Boundary kinds: 0 wall, 1 characteristic.
        self.lk = 0 if fs.inlet == "wall" else 1
        self.generate = fs.inlet == "generate"
        if self.wall:
            self.rk = 0
        else:
            self.rk = 0 if fs.outlet == "wall" else 1
        self.be = np.empty(n + 2 * K.NG)
        self.be[K.NG:K.NG + n] = b
        if self.lk == 0:
            self.be[1], self.be[0] = b[0], b[1]
        else:
            self.be[0] = self.be[1] = b[0]
        if self.rk == 0:
            self.be[n + 2], self.be[n + 3] = b[n - 1], b[n - 2]
        else:
            self.be[n + 2] = self.be[n + 3] = b[n - 1]
        self.bd = self._smoothed(self.be, fs.bed_smoothing_depths * d)
        # Relaxation zone at the inlet (generating-absorbing): x < x0 + zone_len.
        self.zone_len = zone
        self.zone_n = int(np.searchsorted(self.xc, self.x0 + zone)) if zone > 0 else 0
        if self.zone_n:
            xi = (self.xc[: self.zone_n] - self.x0) / self.zone_len
            c0 = math.sqrt(self.g * d)
            self.zone_sigma = fs.inlet_zone_rate * c0 / self.zone_len * (1.0 - xi) ** 2
        # State.
        self.t = 0.0
        eta = self.init_wave.eta(self.xc)
        h = np.maximum(self.still + eta - b, 0.0)
        # the wave's own depth-integrated flux (c eta for a steady wave): same mass and
        # momentum as the other models start from
        q = np.where(h > self.heps, self.init_wave.flux(self.xc), 0.0)
        self.h = h
        self.q = np.where(b < self.still, q, 0.0)
        self.breaking = np.zeros(n, dtype=np.bool_)
        self.omega = np.ones(n)  # dispersion weight: 1 dispersive, 0 breaking
        self.ramp = fs.breaking_ramp_s if fs.breaking_ramp_s is not None else (
            0.5 * math.sqrt(d / self.g))
        self.wall_dx = 0.0  # wall displacement at the end of the last window
        self.wall_u = 0.0  # wall velocity at the end of the last window
        self.wall_a = 0.0  # wall acceleration over the last window
        self.steps = 0

    def set_porous(self, mask: np.ndarray, top: np.ndarray, bottom: np.ndarray, a: float,
                   b: float, inertia: float) -> None:
        """Porous region per cell: mask, layer top/bottom y, and the layer's law for the
        superficial velocity (services/scene/porous.py): -dp/dx = A u + B u|u| + rho m u_t
        with a = A (kg m^-3 s^-1), b = B (kg m^-4), inertia = m."""
        self.porous = True
        self.pmask = np.asarray(mask, dtype=bool)
        self.ptop = np.where(self.pmask, top, 0.0)
        self.pbot = np.where(self.pmask, bottom, 0.0)
        self.ca_n = inertia - 1.0  # the kernels' extra inertia of the column in the layer
        self.alpha = a / self.rho
        self.beta = b / self.rho

    def _smoothed(self, be: np.ndarray, sigma: float) -> np.ndarray:
        """Gaussian-smoothed bed (width sigma, m) for the dispersive operator: the SGN terms
        in b_x and b_xx assume a smooth bed, so kinks (toe of a slope, berm edge) must not
        put a grid-dependent delta into b_xx. Edges padded by mirroring (walls) or constant."""
        if sigma <= 0:
            return be.copy()
        r = math.ceil(3 * sigma / self.dx)
        k = np.exp(-0.5 * (np.arange(-r, r + 1) * self.dx / sigma) ** 2)
        k /= k.sum()
        core = be[K.NG:-K.NG]
        left = core[:r][::-1] if self.lk == 0 else np.full(r, core[0])
        right = core[-r:][::-1] if self.rk == 0 else np.full(r, core[-1])
        if len(left) < r or len(right) < r:
            return be.copy()
        sm = np.convolve(np.concatenate([left, core, right]), k, mode="valid")
        out = be.copy()
        out[K.NG:-K.NG] = sm
        if self.lk == 0:
            out[1], out[0] = sm[0], sm[1]
        else:
            out[0] = out[1] = sm[0]
        if self.rk == 0:
            out[-2], out[-1] = sm[-1], sm[-2]
        else:
            out[-2] = out[-1] = sm[-1]
        return out

    # ---- boundary data -------------------------------------------------------------------
    def _left(self, t: float) -> tuple[float, float]:
        d0 = self.still - self.b[0]
        if self.inflow is not None:
            return self.inflow
        if not self.generate:
            return d0, 0.0
        eta = float(self.inlet_wave.eta(self.x0, t))
        u = float(self.inlet_wave.u_mean(self.x0, t))
        return d0 + eta, u

    def _right(self) -> tuple[float, float]:
        return max(self.still - self.b[-1], 0.0), 0.0

    # ---- time stepping ---------------------------------------------------------------------
    def advance(self, t: float, dt: float, wall_dx: float | None = None) -> None:
        """Advance from t to t + dt with CFL sub-steps; wall_dx: wall displacement at t + dt."""
        u0, acc = 0.0, 0.0
        if self.wall and self.two_way and wall_dx is not None:
            u_end = (float(wall_dx) - self.wall_dx) / dt
            acc = (u_end - self.wall_u) / dt
            u0 = self.wall_u
        tau = 0.0
        g = self.g
        rh, ru = self._right()
        while tau < dt * (1.0 - 1e-12):
            s = K.max_speed(self.h, self.q, g, self.heps)
            dts = self.cfl * self.dx / max(s, 1e-12)
            rem = dt - tau
            nsub = max(1, math.ceil(rem / dts - 1e-9))
            h_step = rem / nsub
            lh0, lu0 = self._left(t + tau)
            lh1, lu1 = self._left(t + tau + h_step)
            rw0 = u0 + acc * tau
            rw1 = u0 + acc * (tau + h_step)
            K.rk2_step(self.h, self.q, self.be, self.bd, self.dx, h_step, g, self.heps, self.hdisp,
                       self.limiter, self.dispersive, self.omega, self.lk, lh0, lu0, lh1,
                       lu1, 0.0, 0.0, self.rk, rh, ru, rh, ru, rw0, rw1, acc, self._porf(),
                       self.ca_n, self.alpha, self.beta)
            if self.zone_n:
                self._relax(t + tau + h_step, h_step)
            if self.use_breaking:
                self._update_breaking(h_step)
            tau += h_step
            self.steps += 1
        if self.wall and self.two_way and wall_dx is not None:
            self.wall_u = u0 + acc * dt
            self.wall_a = acc
            self.wall_dx = float(wall_dx)
        self.t = t + dt
        if not np.all(np.isfinite(self.h)):
            raise FloatingPointError(f"SGN state not finite at t = {self.t:.4f} s")

    def _relax(self, t: float, dt: float) -> None:
        """Relax h, q towards the target wave in the inlet zone: dU/dt = -sigma(x)(U - U_t),
        integrated exactly over the sub-step (independent of dt; Jacobsen et al. 2012 use a
        per-step weight instead). The target is the incident wave ("generate") or still water
        ("absorb"), so reflected waves entering the zone are damped."""
        k = self.zone_n
        x = self.xc[:k]
        depth = np.maximum(self.still - self.b[:k], 0.0)
        if self.generate and self.inflow is None:
            eta = self.inlet_wave.eta(x, t)
            u = self.inlet_wave.u_mean(x, t)
        else:
            eta = np.zeros(k)
            u = np.zeros(k)
        ht = np.maximum(depth + eta, 0.0)
        w = np.exp(-self.zone_sigma * dt)
        self.h[:k] = ht + (self.h[:k] - ht) * w
        self.q[:k] = ht * u + (self.q[:k] - ht * u) * w

    def _porf(self) -> np.ndarray:
        """Fraction of the water column inside the porous layer, per cell."""
        f = np.zeros(self.n)
        if not self.porous:
            return f
        m = self.pmask & (self.h > self.heps)
        zeta = self.h[m] + self.b[m]
        f[m] = (np.minimum(zeta, self.ptop[m]) - self.pbot[m]) / self.h[m]
        return np.clip(f, 0.0, 1.0)

    def _update_breaking(self, dt: float) -> None:
        """Breaking onset where the front is steep, |zeta_t| = |q_x| > gamma sqrt(g h)
        (Kazolea et al. 2014), or where the flow at the crest is fast, Fr = |u| / sqrt(g h) >
        kappa / (1 + kappa): the kinematic form of Tonelli & Petti's (2009) crest height
        eta > kappa d (for a progressive long wave u = c eta / h and c^2 = g h at the crest, so
        Fr = eta / h). A standing crest (a wave reflected by a wall) has u = 0 there and does
        not trigger it, where the crest height itself did (from a/h = 0.36 on, at the wall's
        run-up). Termination below gamma / 2 and the Froude number of kappa / 2."""
        q = self.q
        qx = np.zeros(self.n)
        qx[1:-1] = (q[2:] - q[:-2]) / (2 * self.dx)
        c = np.sqrt(self.g * np.maximum(self.h, 0.0))
        froude = np.abs(self.u) / np.maximum(c, 1e-300)
        kappa = self.kappa
        on = (np.abs(qx) > self.gamma * c) | (froude > kappa / (1.0 + kappa))
        off = (np.abs(qx) < 0.5 * self.gamma * c) & (froude < 0.5 * kappa / (1.0 + 0.5 * kappa))
        self.breaking = (self.breaking | on) & ~off & (self.h > self.hdisp)
        # dispersion weight: 0 on breaking cells and 2 cells around, relaxed in time
        b = self.breaking
        spread = b.copy()
        spread[1:] |= b[:-1]
        spread[:-1] |= b[1:]
        spread[2:] |= b[:-2]
        spread[:-2] |= b[2:]
        target = np.where(spread, 0.0, 1.0)
        w = math.exp(-dt / self.ramp) if self.ramp > 0 else 0.0
        self.omega = target + (self.omega - target) * w
        self.omega[self.omega < 1e-3] = 0.0

    # ---- diagnostics -----------------------------------------------------------------------
    @property
    def zeta(self) -> np.ndarray:
        return self.h + self.b

    @property
    def u(self) -> np.ndarray:
        return np.where(self.h > self.heps, self.q / np.maximum(self.h, self.heps), 0.0)

    def mass(self) -> float:
        return float(self.h.sum() * self.dx)

    def eta_at(self, x: np.ndarray) -> np.ndarray:
        return np.interp(x, self.xc, self.zeta) - self.still

    def velocity_at(self, x: np.ndarray) -> np.ndarray:
        """(u, w): depth-averaged horizontal and vertical velocity (w = u b_x - h u_x / 2)."""
        u = self.u
        ux = np.gradient(u, self.dx)
        bx = np.gradient(self.b, self.dx)
        w = u * bx - 0.5 * self.h * ux
        return np.column_stack([np.interp(x, self.xc, u), np.interp(x, self.xc, w)])

    def shoreline(self, h_min: float | None = None) -> float:
        """Highest wet surface level minus still water (run-up), m."""
        hm = h_min if h_min is not None else 1e-4 * self.scene.wave.depth
        wet = self.h > hm
        return float(self.zeta[wet].max() - self.still) if wet.any() else 0.0

    def _budget(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(dq/dt, a_nh, fw) of the current state: one evaluation of the model's right-hand
        side (one elliptic solve); fw the hydrostatic and non-hydrostatic momentum fluxes
        through the wall face (sgn_kernels.rhs)."""
        n = self.n
        dh, dq, anh, fw = np.empty(n), np.empty(n), np.empty(n), np.empty(2)
        lh, lu = self._left(self.t)
        rh, ru = self._right()
        K.rhs(self.h, self.q, self.be, self.bd, self.dx, self.g, self.heps, self.hdisp,
              self.limiter, self.dispersive, self.omega, self.lk, lh, lu, 0.0, self.rk, rh, ru,
              self.wall_u, self.wall_a, self._porf(), self.ca_n, dh, dq, anh, fw)
        return dq, anh, fw

    def nonhydrostatic(self) -> np.ndarray:
        """a_nh of the current state (one elliptic solve)."""
        return self._budget()[1]

    def wall_force(self) -> float:
        """Horizontal force of the water on the wall per metre (N/m): the momentum flux the
        scheme itself puts through the wall face, hydrostatic (the HLL flux against the
        mirrored ghost) plus non-hydrostatic (the dispersive operator's discrete flux there,
        h a_nh = -(Psi_{i+1/2} - Psi_{i-1/2}) / dx - bed terms, times the last cell's
        dispersion weight; 0 where it breaks). It is the force in the model's own momentum
        balance: on the flat wall scene it equals rho g h_0^2 / 2 - d/dt (rho sum q dx) of the
        whole water body (momentum_balance_force) within 0.01% (tests/test_fluid_sgn_wall.py;
        the rest is the seaward end not being quite at rest)."""
        if not self.wall:
            return 0.0
        _dq, _anh, fw = self._budget()
        return self.rho * float(fw[0] + fw[1])

    def momentum_balance_force(self) -> float:
        """Newton's law for the whole water body, F = rho g h_0^2 / 2 - d/dt (rho sum q dx),
        with the model's own tendency dq/dt (N/m): the wall force where the bed is flat,
        nothing is porous and the water at the seaward end is at rest (a check of
        wall_force on the wall scene)."""
        dq, _anh, _fw = self._budget()
        return self.rho * (0.5 * self.g * self.h[0] ** 2 - float(np.sum(dq)) * self.dx)

    def wall_surface(self) -> tuple[float, float]:
        """(zeta, bed) at the wall face, from the even mirror symmetry (4th-order fit)."""
        z, b = self.zeta, self.b
        return (9 * z[-1] - z[-2]) / 8.0, (9 * b[-1] - b[-2]) / 8.0

    def wall_pressure(self, y: np.ndarray) -> np.ndarray:
        """Gauge pressure on the wall, p = rho g (zeta_w - y) + rho G1 (h_w^2 - s^2) / 2 (the
        SGN profile at a wall: u = u_wall, b_x = 0), with G1 such that its integral is the
        model's wall force (wall_force): what the DDA receives is what the model balances."""
        y = np.asarray(y, dtype=float)
        zw, bw = self.wall_surface()
        hw = max(zw - bw, 0.0)
        g1 = 0.0
        if hw > self.hdisp:
            g1 = 3.0 * (self.wall_force() / self.rho - 0.5 * self.g * hw**2) / hw**3
        s = np.clip(y - bw, 0.0, None)
        p = self.rho * (self.g * (zw - y) + g1 * (hw**2 - s**2) / 2.0)
        return np.where(y < zw, p, 0.0)

    def wall_eta(self) -> float:
        return self.wall_surface()[0] - self.still

    # ---- state -----------------------------------------------------------------------------
    def get_state(self) -> dict:
        return {"h": self.h.copy(), "q": self.q.copy(), "breaking": self.breaking.copy(),
                "omega": self.omega.copy(),
                "t": self.t, "wall_dx": self.wall_dx, "wall_u": self.wall_u,
                "wall_a": self.wall_a, "steps": self.steps}

    def set_state(self, s: dict) -> None:
        """A state from get_state(), checked first against this grid (StateError naming the
        key: the same arrays, dtypes and cell count, finite values, depths >= 0)."""
        from services.protocol.state import StateError, conform

        s = conform(s, self.get_state())
        if np.any(s["h"] < 0):
            raise StateError("[h] holds negative water depths")
        if s["steps"] < 0:
            raise StateError("[steps] expected a count >= 0")
        self.h, self.q, self.breaking, self.omega = s["h"], s["q"], s["breaking"], s["omega"]
        self.t, self.wall_dx, self.wall_u = s["t"], s["wall_dx"], s["wall_u"]
        self.wall_a, self.steps = s["wall_a"], s["steps"]
