"""Fully nonlinear 2D potential flow over a flat bed in conformal variables (finite depth).

The fluid region is the image of the strip -h_c < zeta < 0 of w = xi + i zeta under an analytic
map z(w) = x + i y, periodic in xi with period L; the free surface is zeta = 0 and the flat bed
zeta = -h_c, so x = X(xi, t), y = Y(xi, t) on the surface. With the operator T of Fourier
symbol i coth(k h_c) (zero on the mean), X = xi - T[Y] and the bed lies at y = <Y> - h_c, so
h_c = h + <Y> for a bed at y = -h. The surface potential Phi and stream function Psi obey
Psi_xi = -G[Phi] with G of symbol k tanh(k h_c). Kinematic and dynamic conditions, exact
(Ovsjannikov 1974; Dyachenko, Kuznetsov, Spector & Zakharov 1996; for finite depth Li, Hyman &
Choi 2004, Stud. Appl. Math. 113, 303-324):

    Y_t   = Y_xi T[f] - X_xi f,                    f = Psi_xi / J,  J = X_xi^2 + Y_xi^2,
    Phi_t = Phi_xi T[f] + (Psi_xi^2 - Phi_xi^2) / (2 J) - g (Y - y_still),

and h_c follows <Y> (d h_c/dt = -<f>). No expansion in amplitude is made: the only errors are
the spectral truncation, the time step and the period (exponentially small for a solitary
wave far from its images). Nondimensional: g = 1, lengths in units of the conformal depth.

The steady solitary wave is the travelling solution of the same equations: in the frame of
the wave the complex potential is -c w, and Bernoulli on the surface gives the Babenko-type
equation (B - Y) J = c^2 / 2 (cf. Dutykh & Clamond 2014, Wave Motion 51, 86-99), solved here
by Newton's method on a cosine series with the amplitude a/h imposed, h the depth at the
trough. A period of many wave lengths makes the periodic wave a solitary wave to many digits.

Reflection at a vertical wall is the head-on collision of two equal waves, symmetric about
xi = 0 (x = 0), which then is a wall: the problem of Cooker, Weidman & Bale (1997, JFM 342,
141-158). The wall pressure comes from Bernoulli in the fluid,
p / rho = g (y_still - y) - Re(Pi_t|_w - Pi_w G) - |Pi_w / z_w|^2 / 2 with G = z_t / z_w, each
analytic function summed from its Fourier modes along xi = 0; the force is checked against
the rate of change of the momentum of the half domain.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

G = 1.0  # gravity in the nondimensional units of this module


def _wavenumbers(n: int, period: float) -> np.ndarray:
    return 2.0 * np.pi * np.arange(n // 2 + 1) / period


def _coth(x: np.ndarray) -> np.ndarray:
    out = np.zeros_like(x)
    nz = x != 0
    out[nz] = 1.0 / np.tanh(x[nz])
    return out


# ----------------------------------------------------------------------------------------------
# Steady solitary wave
# ----------------------------------------------------------------------------------------------


@dataclass
class SteadyWave:
    """A travelling wave of period `period` (in xi) on conformal depth 1, crest at xi = 0.

    `coef` are the cosine coefficients A_1..A_M of Y (A_0 = 0, so the bed is at y = -1);
    `c` is the speed of the frame in which the flow is steady, scaled by the conformal map
    (the volume flux in that frame is c * 1). Physical quantities (trough depth, Froude number
    c_lab / sqrt(g h), mass, energy) are properties below, made dimensionless by the depth h
    at the trough, which is the still-water depth of the solitary wave.
    """

    period: float
    n: int  # grid of xi from -L/2 (trough, index 0) to L/2; crest at index n // 2
    coef: np.ndarray
    c: float
    bernoulli: float
    xi: np.ndarray = field(repr=False)
    y: np.ndarray = field(repr=False)
    x_xi: np.ndarray = field(repr=False)
    y_xi: np.ndarray = field(repr=False)
    residual: float = 0.0

    @property
    def trough_y(self) -> float:
        return float(self.y[0])

    @property
    def depth(self) -> float:
        """Still-water depth h: trough level above the bed (bed at y = -1)."""
        return 1.0 + self.trough_y

    @property
    def amplitude(self) -> float:
        """a/h."""
        return (float(self.y[self.n // 2]) - self.trough_y) / self.depth

    @property
    def trough_speed(self) -> float:
        """Speed of the fluid at the trough in the steady frame = the wave's speed in the lab."""
        return self.c / float(self.x_xi[0])

    @property
    def froude(self) -> float:
        """F = c / sqrt(g h)."""
        return self.trough_speed / math.sqrt(G * self.depth)

    @property
    def flux_mismatch(self) -> float:
        """Relative difference of the flux at the trough and c * h_c: zero for a solitary wave."""
        return self.trough_speed * self.depth / self.c - 1.0

    @property
    def surface_x(self) -> np.ndarray:
        """X(xi) - xi on the grid (odd about the crest)."""
        return _x_minus_xi(self.coef, self.xi, self.period)

    @property
    def lab_potential(self) -> np.ndarray:
        """Surface potential in the lab frame (fluid at rest at the trough), on the grid."""
        u = self.trough_speed
        return (u - self.c) * self.xi + u * self.surface_x

    def integrals(self) -> dict[str, float]:
        """Mass, impulse, kinetic and potential energy of one wave over one period, made
        dimensionless with rho = 1, g and the depth h: M/h^2, I/(h^2 sqrt(g h)),
        KE/(g h^3), PE/(g h^3); crest-to-trough quantities of the solitary wave."""
        h = self.depth
        dxi = self.period / self.n
        eta = self.y - self.trough_y
        mass = float(np.sum(eta * self.x_xi) * dxi)
        # Lab-frame surface stream function: Psi = u_t Y (+ const); KE = -1/2 int Phi Psi_xi.
        u = self.trough_speed
        phi = self.lab_potential
        ke = float(-0.5 * np.sum(phi * u * self.y_xi) * dxi)
        pe = float(0.5 * G * np.sum(eta**2 * self.x_xi) * dxi)
        # Impulse: the lab-frame flux under a steady wave is c eta, so I = c M.
        impulse = u * mass
        return {"mass": mass / h**2, "impulse": impulse / (h**2 * math.sqrt(G * h)),
                "kinetic": ke / (G * h**3), "potential": pe / (G * h**3)}


def _x_minus_xi(coef: np.ndarray, xi: np.ndarray, period: float) -> np.ndarray:
    m = np.arange(1, coef.size + 1)
    k = 2.0 * np.pi * m / period
    return np.sin(np.outer(xi, k)) @ (coef * _coth(k))


def _steady_matrices(n: int, period: float):
    m = np.arange(1, n // 2 + 1)
    k = 2.0 * np.pi * m / period
    xi = np.arange(n // 2 + 1) * period / n  # crest (0) to trough (period/2)
    arg = np.outer(xi, k)
    cos, sin = np.cos(arg), np.sin(arg)
    return k, cos, cos * (k * _coth(k)), -sin * k


def solve_solitary(amplitude: float, period: float = 80.0, n: int = 2048,
                   guess: SteadyWave | None = None, tol: float = 1e-12,
                   max_iter: int = 40) -> SteadyWave:
    """The steady wave of height `amplitude` = a/h (h the trough depth) by Newton's method.

    Unknowns: the cosine coefficients of Y, c^2 and the Bernoulli constant B; equations: the
    Babenko-type condition (B - Y) J = c^2/2 at the collocation points from crest to trough,
    and (Y(0) - Y(L/2)) = a/h (1 + Y(L/2)). Start from `guess` (continuation in a/h) or from a
    KdV sech^2 profile."""
    if not 0.0 < amplitude < 0.8:
        raise ValueError(f"amplitude a/h = {amplitude}: expected 0 < a/h < 0.8")
    k, cmat, cc, ds = _steady_matrices(n, period)
    mm = k.size
    if guess is not None and guess.n == n and guess.period == period:
        coef = guess.coef.copy()
        c2, b = guess.c**2, guess.bernoulli
    else:
        kap = math.sqrt(0.75 * amplitude) * (1 - 0.625 * amplitude)
        # Profile in xi: the conformal map squeezes the crest by X_xi ~ 1 + a, roughly.
        xs = np.arange(n) * period / n - period / 2
        prof = amplitude / np.cosh(kap * (1 + amplitude) * xs) ** 2
        prof -= prof.mean()
        spec = np.fft.rfft(np.roll(prof, n // 2)) / n * 2.0
        coef = spec.real[1:mm + 1].copy()
        coef[-1] *= 0.5
        c2 = 1.0 + amplitude
        b = 0.5 * c2
    x = np.concatenate([coef, [c2, b]])
    it = 0
    res_norm = math.inf
    for it in range(max_iter):
        coef, c2, b = x[:mm], x[mm], x[mm + 1]
        y = cmat @ coef
        xx = 1.0 + cc @ coef
        yx = ds @ coef
        jac_j = xx**2 + yx**2
        r = (b - y) * jac_j - 0.5 * c2
        ht = 1.0 + y[-1]
        r_amp = (y[0] - y[-1]) - amplitude * ht
        res = np.concatenate([r, [r_amp]])
        res_norm = float(np.max(np.abs(res)))
        if res_norm < tol:
            break
        jm = np.empty((mm + 2, mm + 2))
        jm[:-1, :mm] = (-cmat * jac_j[:, None]
                        + (b - y)[:, None] * (2 * xx[:, None] * cc + 2 * yx[:, None] * ds))
        jm[:-1, mm] = -0.5
        jm[:-1, mm + 1] = jac_j
        jm[-1, :mm] = cmat[0] - cmat[-1] - amplitude * cmat[-1]
        jm[-1, mm:] = 0.0
        dx = np.linalg.solve(jm, -res)
        # Damp the first steps from a rough guess.
        step = 1.0 if it > 2 or guess is not None else 0.5
        x = x + step * dx
        if float(np.max(np.abs(dx))) < 1e-15:
            break
    else:
        raise RuntimeError(f"steady solitary wave a/h={amplitude}: Newton did not converge "
                           f"(residual {res_norm:.2e})")
    coef, c2, b = x[:mm], x[mm], x[mm + 1]
    xi_full = (np.arange(n) - n // 2) * period / n  # trough at index 0, crest at n // 2
    arg = np.outer(xi_full, k)
    y = np.cos(arg) @ coef
    xx = 1.0 + np.cos(arg) @ (coef * k * _coth(k))
    yx = -np.sin(arg) @ (coef * k)
    return SteadyWave(period, n, coef, math.sqrt(c2), b, xi_full, y, xx, yx, res_norm)


# ----------------------------------------------------------------------------------------------
# Unsteady flow: symmetric head-on collision = reflection at a vertical wall at x = 0
# ----------------------------------------------------------------------------------------------


@dataclass
class WallRecord:
    """Time series at the wall, dimensionless with g and the still depth h."""

    amplitude: float
    froude: float
    t: np.ndarray  # time after the crests' meeting (run-up record), in sqrt(h/g)
    runup: np.ndarray  # (eta at the wall) / h
    t_force: np.ndarray  # times of the force record
    force: np.ndarray  # excess wall force (F - rho g h^2 / 2) / (rho g h^2), from the pressure
    force_momentum: np.ndarray  # the same from the half domain's momentum balance
    surface_pressure: np.ndarray  # |p| at the wall's top (should be 0) / (rho g h)
    mass_drift: float
    energy_drift: float
    n: int
    dt: float

    @property
    def max_runup(self) -> float:
        return _peak(self.t, self.runup)

    @property
    def max_force(self) -> float:
        return _peak(self.t_force, self.force)

    def force_maxima(self) -> list[tuple[float, float]]:
        """Local maxima (t, F) of the excess force above 5% of its peak."""
        f = self.force
        idx = [i for i in range(1, f.size - 1) if f[i] >= f[i - 1] and f[i] > f[i + 1]
               and f[i] > 0.05 * f.max()]
        return [(float(self.t_force[i]), float(f[i])) for i in idx]


def _rows_dot(m: np.ndarray, v: np.ndarray) -> np.ndarray:
    """m @ v for a real matrix and a complex vector, without BLAS (whose threads spin and
    cost 10x more than the product on a loaded machine)."""
    return np.sum(m * v.real, axis=1) + 1j * np.sum(m * v.imag, axis=1)


def _peak(t: np.ndarray, v: np.ndarray) -> float:
    """Maximum of a sampled series, refined by a parabola through the top three samples."""
    i = int(np.argmax(v))
    if 0 < i < v.size - 1:
        y0, y1, y2 = v[i - 1], v[i], v[i + 1]
        den = y0 - 2 * y1 + y2
        if den < 0:
            off = 0.5 * (y0 - y2) / den
            return float(y1 - 0.25 * (y0 - y2) * off)
    return float(v[i])


class Collision:
    """Two equal solitary waves moving towards xi = 0 from xi = -+L/4 on a period L."""

    def __init__(self, wave: SteadyWave, filter_order: int = 36):
        n = 2 * wave.n
        self.n = n
        self.period = 2.0 * wave.period
        self.xi = (np.arange(n) - n // 2) * self.period / n  # -L/2 .. L/2 - dxi, wall at n/2
        self.k = _wavenumbers(n, self.period)
        kk = self.k / self.k[-1]
        self.filt = np.exp(-36.0 * kk**filter_order)
        self.h = 1.0  # bed at y = -1
        self.wave = wave
        # Surface of period L/2 with a crest at xi = +-L/4 and troughs at 0 and +-L/2.
        quarter = wave.period / 2
        # Right-moving wave with its crest at xi = -L/4 on the left half; its potential rises
        # by a constant over the crest, and the left-moving wave is its mirror image, so the
        # two halves meet at xi = 0 without a jump and the sum is periodic.
        y_s, phi_r = self._steady_on(self.xi + quarter)
        self.y_still = wave.trough_y
        left = self.xi <= 0
        mirror = (n - np.arange(n)) % n  # index of -xi
        self.y0 = y_s
        self.phi0 = np.where(left, phi_r, phi_r[mirror])

    def _steady_on(self, xi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        w = self.wave
        m = np.arange(1, w.coef.size + 1)
        k = 2.0 * np.pi * m / w.period
        # xi + L/4 spans [-L/2, L/2] = one steady period centred on the crest on the left half
        # (the right half is replaced by the mirror image, so its values do not matter).
        xw = xi
        arg = np.outer(xw, k)
        y = np.cos(arg) @ w.coef
        xm = np.sin(arg) @ (w.coef * _coth(k))
        u = w.trough_speed
        phi = (u - w.c) * xw + u * xm
        return y, phi

    # -- spectral helpers ------------------------------------------------------------------
    def _ops(self, hc: float):
        k = self.k
        coth = _coth(k * hc)
        tanh = np.tanh(k * hc)
        nyq = np.ones_like(k)
        nyq[-1] = 0.0
        return coth * nyq, tanh * nyq

    def rhs(self, y: np.ndarray, phi: np.ndarray):
        """(Y_t, Phi_t) and the pieces the wall diagnostics reuse."""
        n, k = self.n, self.k
        hc = self.h + float(y.mean())
        coth, tanh = self._ops(hc)
        yh = np.fft.rfft(y)
        ph = np.fft.rfft(phi)
        x_xi = 1.0 + np.fft.irfft(k * coth * yh, n)
        y_xi = np.fft.irfft(1j * k * yh, n)
        jac = x_xi**2 + y_xi**2
        phi_xi = np.fft.irfft(1j * k * ph, n)
        psi_xi = np.fft.irfft(-k * tanh * ph, n)
        f = psi_xi / jac
        fh = np.fft.rfft(f)
        tf = np.fft.irfft(1j * coth * fh, n)
        y_t = y_xi * tf - x_xi * f
        phi_t = phi_xi * tf + (psi_xi**2 - phi_xi**2) / (2.0 * jac) - G * (y - self.y_still)
        return y_t, phi_t, {"hc": hc, "yh": yh, "ph": ph, "fh": fh, "f_mean": float(f.mean()),
                            "coth": coth, "tanh": tanh, "x_xi": x_xi, "y_xi": y_xi,
                            "psi_xi": psi_xi, "phi_xi": phi_xi}

    def _step(self, y, phi, dt):
        k1y, k1p, _ = self.rhs(y, phi)
        k2y, k2p, _ = self.rhs(y + 0.5 * dt * k1y, phi + 0.5 * dt * k1p)
        k3y, k3p, _ = self.rhs(y + 0.5 * dt * k2y, phi + 0.5 * dt * k2p)
        k4y, k4p, _ = self.rhs(y + dt * k3y, phi + dt * k3p)
        y = y + dt / 6.0 * (k1y + 2 * k2y + 2 * k3y + k4y)
        phi = phi + dt / 6.0 * (k1p + 2 * k2p + 2 * k3p + k4p)
        y = np.fft.irfft(np.fft.rfft(y) * self.filt, self.n)
        phi = np.fft.irfft(np.fft.rfft(phi) * self.filt, self.n)
        return y, phi

    def invariants(self, y, phi) -> tuple[float, float]:
        """Mass above the still level and total energy (kinetic + potential) per period."""
        _, _, d = self.rhs(y, phi)
        dxi = self.period / self.n
        eta = y - self.y_still
        mass = float(np.sum(eta * d["x_xi"]) * dxi)
        ke = float(-0.5 * np.sum(phi * d["psi_xi"]) * dxi)
        pe = float(0.5 * G * np.sum(eta**2 * d["x_xi"]) * dxi)
        return mass, ke + pe

    def wall_state(self, y, phi, nq: int = 48) -> dict[str, float]:
        """Run-up, pressure force on the wall (x = 0) and on the far trough (x = +-L/2), and the
        horizontal momentum of the half domain 0 < x < L/2."""
        n, k = self.n, self.k
        _y_t, phi_t, d = self.rhs(y, phi)
        hc, coth, tanh = d["hc"], d["coth"], d["tanh"]
        dhc = -d["f_mean"]
        yh, ph, fh = d["yh"], d["ph"], d["fh"]
        pth = np.fft.rfft(phi_t)
        # Gauss-Legendre in zeta on [-hc, 0].
        s, wq = np.polynomial.legendre.leggauss(nq)
        zeta = 0.5 * hc * (s - 1.0)
        wq = 0.5 * hc * wq
        zeta = np.concatenate([zeta, [0.0]])
        # rfft coefficients -> two-sided sums: F(xi0, zeta) = sum_k c_k e^{ik xi0} E_k(zeta)
        # with E_k = e^{-k(zeta+hc)}/cosh(k hc) for k of both signs; the negative k carry the
        # conjugate coefficient. Real part on top = the given real function.
        kpos = k[1:]
        ep = np.exp(-np.outer(zeta + hc, kpos)) / np.cosh(kpos * hc)  # k > 0
        em = np.exp(np.outer(zeta + hc, kpos)) / np.cosh(kpos * hc)  # k < 0
        ep[:, -1] = em[:, -1] = 0.0  # Nyquist mode dropped
        out = {}
        scale = 1.0 / n
        dxi = self.period / n
        for name, pos in (("wall", n // 2), ("far", 0)):
            xi0 = pos * dxi  # the FFT's phase origin is grid index 0
            ph_k = np.exp(1j * kpos * xi0)

            def analytic(c, deriv=False, ph_k=ph_k):
                cp = c[1:] * ph_k * scale
                cm = np.conj(c[1:]) * np.conj(ph_k) * scale
                if deriv:
                    cp, cm = 1j * kpos * cp, -1j * kpos * cm
                val = _rows_dot(ep, cp) + _rows_dot(em, cm)
                if not deriv:
                    val = val + c[0].real * scale
                return val

            # z - w - const: real part on top = X - xi = -T[Y]
            xr = 1j * coth * yh * (-1.0)
            zw = 1.0 + analytic(xr, deriv=True)
            z_im = zeta + float(y.mean()) + analytic(xr).imag
            y_zeta = zw.real
            pw = analytic(ph, deriv=True)
            pi = analytic(ph)
            # Pi_t at fixed w: modes phi_t_k - k (1 + tanh(k hc)) hc' phi_k (k > 0); for k < 0
            # the factor is -|k| (1 - tanh(|k| hc)) with the conjugate coefficients.
            cp = (pth[1:] - kpos * (1 + tanh[1:]) * dhc * ph[1:]) * ph_k * scale
            cm = (np.conj(pth[1:]) + kpos * (1 - tanh[1:]) * dhc * np.conj(ph[1:])) \
                * np.conj(ph_k) * scale
            pit = _rows_dot(ep, cp) + _rows_dot(em, cm) + pth[0].real * scale
            # G = z_t / z_w: real part on top T[f], imaginary constant hc'.
            gr = 1j * coth * fh
            gw = analytic(gr) + 1j * dhc
            phit_z = (pit - pw * gw).real
            speed2 = np.abs(pw / zw) ** 2
            p = G * (self.y_still - z_im) - phit_z - 0.5 * speed2
            force = float(np.sum(p[:-1] * y_zeta[:-1] * wq))
            out[name] = {"force": force, "p_top": float(p[-1]), "eta": float(z_im[-1]),
                         "phi_int": float(np.sum(pi.real[:-1] * y_zeta[:-1] * wq))}
        # Momentum of 0 < x < L/2: int phi dy around its boundary (counter-clockwise).
        right = slice(n // 2, n)
        surf = float(np.sum((phi * d["y_xi"])[right]) * dxi)
        # edges of the half period: trapezoid end corrections vanish (y_xi = 0 at both ends)
        momentum = out["far"]["phi_int"] - surf - out["wall"]["phi_int"]
        return {"eta_wall": out["wall"]["eta"], "force_wall": out["wall"]["force"],
                "force_far": out["far"]["force"], "p_top": out["wall"]["p_top"],
                "momentum": momentum}

    def run(self, dt: float = 0.01, window: float | None = None,
            force_every: int = 2) -> WallRecord:
        """Integrate with RK4 and record the wall around the crest's arrival.

        The crests start L/4 from the wall and meet it at t_meet ~ L/(4c); the record spans
        t_meet -+ `window` (default four e-folding lengths of the wave over its speed). The
        run-up is recorded every step, the force (and the momentum) every `force_every`
        steps."""
        w = self.wave
        h = w.depth
        c = w.trough_speed
        t_meet = self.period / 4 / c
        if window is None:
            kappa = math.sqrt(3.0 * w.amplitude) * (1.0 - 0.3 * w.amplitude) / h
            window = 4.0 / (kappa * c)
        t_end = t_meet + window
        record_from = max(0.0, t_meet - window)
        y, phi = self.y0.copy(), self.phi0.copy()
        m0, e0 = self.invariants(y, phi)
        wall = self.n // 2
        tr, eta, ts, fw, ff, mom, ptop = [], [], [], [], [], [], []
        nsteps = round(t_end / dt)
        for i in range(nsteps + 1):
            t = i * dt
            if t >= record_from:
                tr.append(t)
                eta.append(float(y[wall]))
                if i % force_every == 0:
                    s = self.wall_state(y, phi)
                    ts.append(t)
                    fw.append(s["force_wall"])
                    ff.append(s["force_far"])
                    mom.append(s["momentum"])
                    ptop.append(abs(s["p_top"]))
            if i < nsteps:
                y, phi = self._step(y, phi, dt)
                if not (np.all(np.isfinite(y)) and np.abs(y).max() < 10.0 * h):
                    raise RuntimeError(
                        f"wall reflection a/h = {w.amplitude:.3f}: the solution lost smoothness "
                        f"at t - t_meet = {(t + dt - t_meet) / math.sqrt(h / G):.2f} sqrt(h/g) "
                        f"on {self.n} points; refine the grid (this solver stops near a/h = 0.5)")
        m1, e1 = self.invariants(y, phi)
        tr, ts = np.asarray(tr), np.asarray(ts)
        fw, ff = np.asarray(fw), np.asarray(ff)
        dpdt = np.gradient(np.asarray(mom), ts, edge_order=2)
        hyd = 0.5 * G * h**2
        scale_t = math.sqrt(h / G)
        return WallRecord(
            amplitude=w.amplitude, froude=w.froude,
            t=(tr - t_meet) / scale_t, runup=(np.asarray(eta) - self.y_still) / h,
            t_force=(ts - t_meet) / scale_t,
            force=(fw - hyd) / (G * h**2),
            force_momentum=(ff + dpdt - hyd) / (G * h**2),
            surface_pressure=np.asarray(ptop) / (G * h),
            mass_drift=abs(m1 - m0) / abs(m0), energy_drift=abs(e1 - e0) / abs(e0),
            n=self.n, dt=dt)
