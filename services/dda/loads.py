"""External loads of the DDA blocks: fluid pressure (paper Eq. 22-23) and gravity.

Eq. 22: a probe i on a wetted edge carries the nodal force f_i = p_i d/2 from each adjacent
segment; with the scene's tributary lengths (Probes.length, half of each adjacent
probe-to-probe segment) that is f_i = p_i * length_i, acting along -n (pressure pushes
into the block). Eq. 23: f_i is shared between the edge's two vertices by distance,
F_1 += f_i d_2 / (d_1 + d_2), F_2 += f_i d_1 / (d_1 + d_2), with d_1 = t L and d_2 = (1 - t) L
the distances from the probe to vertices 1 and 2. This split is linear in the position,
so the vertex forces carry the total force and the moment about any point exactly.
Forces are per metre of breakwater length (N/m).
"""

from __future__ import annotations

from collections.abc import Sequence

import numba as nb
import numpy as np

from services.scene.model import Probes


def _edge_frames(vertices: Sequence[np.ndarray], probes: Probes):
    """Current vertex positions of each probe's edge ends and the edge's outward normal."""
    p0 = np.empty((probes.count, 2))
    p1 = np.empty((probes.count, 2))
    for b in np.unique(probes.block):
        sel = probes.block == b
        v = np.asarray(vertices[b], float)
        k = probes.edge[sel]
        p0[sel] = v[k]
        p1[sel] = v[(k + 1) % len(v)]
    d = p1 - p0
    n = np.column_stack([d[:, 1], -d[:, 0]])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    return p0, p1, n


def nodal_forces(vertices: Sequence[np.ndarray], probes: Probes, pressure: np.ndarray):
    """Eq. 22 on the current geometry: probe points (n, 2) and nodal forces f_i (-n) (n, 2)."""
    p0, p1, n = _edge_frames(vertices, probes)
    t = probes.t[:, None]
    points = p0 + t * (p1 - p0)
    f = -(np.asarray(pressure, float) * probes.length)[:, None] * n
    return points, f


def probe_vertex_forces(vertices: Sequence[np.ndarray], probes: Probes,
                        pressure: np.ndarray) -> list[np.ndarray]:
    """Eq. 23: vertex forces (n_v, 2) of every block from the probe pressures (N/m)."""
    out = [np.zeros((len(v), 2)) for v in vertices]
    if probes.count == 0:
        return out
    _, f = nodal_forces(vertices, probes, pressure)
    t = probes.t[:, None]
    for b in np.unique(probes.block):
        sel = probes.block == b
        nv = len(vertices[b])
        k = probes.edge[sel]
        np.add.at(out[b], k, (1.0 - t[sel]) * f[sel])
        np.add.at(out[b], (k + 1) % nv, t[sel] * f[sel])
    return out


class ProbeLoad:
    """Eq. 22-23 precomputed for the solver's flat vertex array (global vertex indices)."""

    def __init__(self, probes: Probes, voff: np.ndarray):
        self.probes = probes
        nv_b = np.diff(voff)
        b = probes.block
        self.i0 = voff[b] + probes.edge
        self.i1 = voff[b] + (probes.edge + 1) % nv_b[b]
        self.t = probes.t.copy()
        self.length = probes.length.copy()
        self.n_vertices = int(voff[-1])

    def vertex_forces(self, verts: np.ndarray, pressure: np.ndarray) -> np.ndarray:
        """(n_vertices_total, 2) vertex forces on the current geometry."""
        return _vertex_forces(verts, self.i0, self.i1, self.t, self.length,
                              np.ascontiguousarray(pressure, dtype=float), self.n_vertices)


@nb.njit(cache=True)
def _vertex_forces(verts, i0, i1, t, length, pressure, n_vertices):
    out = np.zeros((n_vertices, 2))
    for k in range(t.shape[0]):
        a, b = i0[k], i1[k]
        dx = verts[b, 0] - verts[a, 0]
        dy = verts[b, 1] - verts[a, 1]
        ln = np.sqrt(dx * dx + dy * dy)
        f = pressure[k] * length[k]
        fx = -f * dy / ln
        fy = f * dx / ln
        out[a, 0] += (1.0 - t[k]) * fx
        out[a, 1] += (1.0 - t[k]) * fy
        out[b, 0] += t[k] * fx
        out[b, 1] += t[k] * fy
    return out


def hydrostatic_pressure(points: np.ndarray, still_level: float, density: float,
                         gravity: float) -> np.ndarray:
    """p = rho g (still_level - y), zero above the still water level (gauge pressure)."""
    return density * gravity * np.maximum(still_level - points[:, 1], 0.0)
