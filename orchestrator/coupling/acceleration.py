"""Convergence acceleration of the per-window fixed point x = H(x), H = DDA(fluid(x)), on the
interface pose x. Each accelerator takes the current iterate x_k and H(x_k) and proposes
x_{k+1}; `reset()` starts a new window.

- constant under-relaxation: x_{k+1} = x_k + w r_k, r_k = H(x_k) - x_k
- Aitken's dynamic relaxation (Irons & Tuck 1969; Kuettler & Wall 2008, Eq. 44):
  w_k = -w_{k-1} r_{k-1}.(r_k - r_{k-1}) / |r_k - r_{k-1}|^2, here per block
- IQN-ILS, interface quasi-Newton with an inverse Jacobian from least squares
  (Degroote, Bathe & Vierendeels 2009): with V = [dr_i], W = [dH_i] the differences of
  successive iterates (this window's and a few past windows'), c = argmin |V c + r_k|,
  x_{k+1} = H(x_k) + W c.
"""

from __future__ import annotations

from collections import deque

import numpy as np


class ConstantRelaxation:
    name = "none"

    def __init__(self, omega: float) -> None:
        self.omega0 = omega

    def reset(self) -> None:
        pass

    def update(self, x: np.ndarray, hx: np.ndarray) -> np.ndarray:
        return x + self.omega0 * (hx - x)


class Aitken:
    """Aitken relaxation with one factor per group of `group` components (one block's
    dx, dy, rotation): blocks the fluid does not feel back (armour units behind the wall)
    get w = 1 after one iteration instead of sharing the caisson's small factor."""

    name = "aitken"

    def __init__(self, omega: float, group: int = 3, omega_max: float = 10.0) -> None:
        self.omega0 = omega
        self.group = group
        self.omega_max = omega_max
        self.reset()

    def reset(self) -> None:
        self.omega: np.ndarray | None = None
        self.r_prev: np.ndarray | None = None

    def update(self, x: np.ndarray, hx: np.ndarray) -> np.ndarray:
        r = hx - x
        g = self.group if r.size % self.group == 0 else 1
        rg = r.reshape(-1, g)
        if self.omega is None:
            self.omega = np.full(rg.shape[0], self.omega0)
        elif self.r_prev is not None:
            dr = rg - self.r_prev
            den = np.einsum("ij,ij->i", dr, dr)
            num = np.einsum("ij,ij->i", self.r_prev, dr)
            ok = den > 0.0
            w = np.where(ok, -self.omega * num / np.where(ok, den, 1.0), self.omega)
            # bound the magnitude so one noisy pair of residuals cannot blow it up
            self.omega = np.clip(w, -self.omega_max, self.omega_max)
        self.r_prev = rg
        return x + (self.omega[:, None] * rg).ravel()


class IqnIls:
    """IQN-ILS; with `reuse` > 0 the secant pairs of that many past windows are kept too (as
    preCICE's time-windows-reused). Default 0: with the DDA's contacts opening and closing
    from window to window, old pairs misled it (light-caisson case: 2 windows reused took
    up to 35 iterations and then failed to converge, against 7-14 without)."""

    name = "iqn-ils"

    def __init__(self, omega: float, reuse: int = 0, eps: float = 1e-10) -> None:
        self.omega0 = omega
        self.eps = eps
        self.history: deque[tuple[list[np.ndarray], list[np.ndarray]]] = deque(maxlen=reuse)
        self.rs: list[np.ndarray] = []
        self.hs: list[np.ndarray] = []

    def reset(self) -> None:
        if len(self.rs) >= 2 and self.history.maxlen:
            dr = [self.rs[i + 1] - self.rs[i] for i in range(len(self.rs) - 1)]
            dh = [self.hs[i + 1] - self.hs[i] for i in range(len(self.hs) - 1)]
            self.history.append((dr, dh))
        self.rs = []
        self.hs = []

    def update(self, x: np.ndarray, hx: np.ndarray) -> np.ndarray:
        r = hx - x
        self.rs.append(r)
        self.hs.append(hx)
        # columns newest first: this window's differences, then the stored windows'
        cols_r = [self.rs[i + 1] - self.rs[i] for i in range(len(self.rs) - 1)][::-1]
        cols_h = [self.hs[i + 1] - self.hs[i] for i in range(len(self.hs) - 1)][::-1]
        for dr, dh in reversed(self.history):
            cols_r += dr[::-1]
            cols_h += dh[::-1]
        cols_r, cols_h = cols_r[: r.size], cols_h[: r.size]
        if not cols_r:
            return x + self.omega0 * r
        V = np.column_stack(cols_r)
        W = np.column_stack(cols_h)
        # drop (nearly) linearly dependent columns, the oldest first (QR filtering)
        while V.shape[1] > 0:
            q, rr = np.linalg.qr(V)
            d = np.abs(np.diag(rr))
            bad = np.flatnonzero(d < self.eps * max(float(d.max()), 1e-300))
            if bad.size == 0:
                break
            V = np.delete(V, bad[-1], axis=1)
            W = np.delete(W, bad[-1], axis=1)
        if V.shape[1] == 0:
            return x + self.omega0 * r
        c = np.linalg.solve(rr, -(q.T @ r))
        return hx + W @ c


def make_accelerator(name: str, omega: float):
    if name == "aitken":
        return Aitken(omega)
    if name == "iqn-ils":
        return IqnIls(omega)
    return ConstantRelaxation(omega)
