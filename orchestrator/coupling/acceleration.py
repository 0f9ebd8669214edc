"""Convergence acceleration of the per-window fixed point x = H(x), H = DDA(fluid(x)), on the
interface pose x. Each accelerator takes the current iterate x_k and H(x_k) and proposes
x_{k+1}; `reset()` starts a new window.

- constant under-relaxation: x_{k+1} = x_k + w r_k, r_k = H(x_k) - x_k
- Aitken's dynamic relaxation (Irons & Tuck 1969; Kuettler & Wall 2008, Eq. 44):
  w_k = -w_{k-1} r_{k-1}.(r_k - r_{k-1}) / |r_k - r_{k-1}|^2
- IQN-ILS, interface quasi-Newton with an inverse Jacobian from least squares
  (Degroote, Bathe & Vierendeels 2009): with V = [dr_i], W = [dH_i] the differences to the
  latest iterate, c = argmin |V c + r_k|, x_{k+1} = H(x_k) + W c.
"""

from __future__ import annotations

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
    name = "aitken"

    def __init__(self, omega: float, omega_max: float = 10.0) -> None:
        self.omega0 = omega
        self.omega_max = omega_max
        self.reset()

    def reset(self) -> None:
        self.omega = self.omega0
        self.r_prev: np.ndarray | None = None

    def update(self, x: np.ndarray, hx: np.ndarray) -> np.ndarray:
        r = hx - x
        if self.r_prev is not None:
            dr = r - self.r_prev
            den = float(dr @ dr)
            if den > 0.0:
                w = -self.omega * float(self.r_prev @ dr) / den
                # bound the magnitude so one noisy pair of residuals cannot blow it up
                self.omega = float(np.clip(w, -self.omega_max, self.omega_max))
        self.r_prev = r
        return x + self.omega * r


class IqnIls:
    name = "iqn-ils"

    def __init__(self, omega: float, eps: float = 1e-12) -> None:
        self.omega0 = omega
        self.eps = eps
        self.reset()

    def reset(self) -> None:
        self.rs: list[np.ndarray] = []
        self.hs: list[np.ndarray] = []

    def update(self, x: np.ndarray, hx: np.ndarray) -> np.ndarray:
        r = hx - x
        self.rs.append(r)
        self.hs.append(hx)
        if len(self.rs) == 1:
            return x + self.omega0 * r
        # columns newest first, at most as many as unknowns
        prev = list(zip(self.rs[:-1], self.hs[:-1], strict=True))[::-1][: r.size]
        V = np.column_stack([r - ri for ri, _ in prev])
        W = np.column_stack([hx - hi for _, hi in prev])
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
