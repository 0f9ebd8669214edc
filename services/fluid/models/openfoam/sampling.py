"""From OpenFOAM's patch faces to the scene's probes: which face feeds which probe, and how.

Every loaded block (caisson, armour units) is a wall patch named after the block, lying on
the block's edges. A probe the scene lays on a block edge is
- sampled when the block's patch runs along its edge (faces parallel to the edge, within
  5% of a cell of its line, the probe at most half a cell beyond the last face): the
  pressure is interpolated linearly
  along the patch between the two face centres that bracket the probe (both faces are
  sampled by patchProbes at their centres, so no snapping is involved). Where the free
  surface lies between the two faces (their water fractions straddle one half) p has a kink
  there: the hydrostatic part below the surface, rho g (y_s - y) with y_s where the water
  fraction crosses one half, is taken off both faces, the rest interpolated, and the
  hydrostatic part at the probe added back (exact at rest, the dynamic part stays linear).
  At a patch end with no second face the face's value is moved hydrostatically, with its
  mixture density, to the probe;
- buried when no patch runs along it: faces that rest on the mound or on another unit (the
  caisson base, unit bottoms, closed clearances). The water under a buried face reaches
  the flow only through the clearance's two openings: the nearest sampled probes of the
  same block on either side, walking along the block's perimeter (the caisson base between
  its sampled heels; a unit on the slope, its bottom and closed sides between the corners of
  its wetted top). A buried probe gets the piezometric pressure p + rho g y interpolated
  linearly in perimeter distance between those two openings, less rho g y at the probe:
  exact at rest (buoyancy and uplift), and the linear head loss of a steady seepage through
  the clearance otherwise. Each buried face takes its pressure from its own openings, so a
  unit is never handed the pressure of a face of another block. A block with no sampled
  probe at all (enclosed by its neighbours) takes the pressure of the nearest wetted face
  (any patch, the ground included), moved hydrostatically to the probe's level.
Gauge pressure: OpenFOAM's p is zero at the top boundary; the still air column above a face,
rho_air g (y_top - y), is taken off so still air reads zero.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from services.fluid.models.openfoam.flume import Flume
from services.fluid.models.openfoam.mesh import PolyMesh
from services.scene.model import Scene

RHO_AIR = 1.0  # kg/m3, as in transportProperties


def _segment_distance(q: np.ndarray, seg: np.ndarray) -> np.ndarray:
    """Distance from point q (2,) to each segment of seg (n, 2, 2)."""
    a, b = seg[:, 0], seg[:, 1]
    ab = b - a
    t = np.clip(np.einsum("ij,ij->i", q - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab),
                                                                 1e-300), 0.0, 1.0)
    return np.hypot(*(a + t[:, None] * ab - q).T)


def _unit_normals(seg: np.ndarray) -> np.ndarray:
    d = seg[:, 1] - seg[:, 0]
    n = np.column_stack([d[:, 1], -d[:, 0]])
    return n / np.maximum(np.hypot(*n.T), 1e-300)[:, None]


def perimeter_openings(probes, sampled: np.ndarray, blocks) -> tuple[np.ndarray, np.ndarray]:
    """For every probe that is not sampled, the nearest sampled probes of its own block on
    either side along the block's perimeter (its clearance's two openings) and the weight of
    the second one (perimeter distance): (n, 2) indices (-1 where the block has no sampled
    probe, or for a sampled probe) and (n,) weights. `blocks`: the scene's blocks, whose
    edges the probes' (block, edge, t) refer to."""
    n = probes.count
    pair = np.full((n, 2), -1, dtype=int)
    weight = np.zeros(n)
    for b in np.unique(probes.block):
        mine = np.flatnonzero(probes.block == b)
        v = blocks[int(b)].vertices
        lens = np.hypot(*(np.roll(v, -1, axis=0) - v).T)  # edge k: vertex k to k + 1
        start = np.concatenate([[0.0], np.cumsum(lens)[:-1]])
        perimeter = float(lens.sum())
        arc = start[probes.edge[mine]] + probes.t[mine] * lens[probes.edge[mine]]
        wet = sampled[mine]
        if not wet.any():
            continue
        s_wet, k_wet = arc[wet], mine[wet]
        for j in np.flatnonzero(~wet):
            ahead = (s_wet - arc[j]) % perimeter      # distance forward to each opening
            behind = (arc[j] - s_wet) % perimeter     # and backward
            f, r = int(np.argmin(ahead)), int(np.argmin(behind))
            span = ahead[f] + behind[r]
            pair[mine[j]] = (k_wet[r], k_wet[f])
            weight[mine[j]] = behind[r] / span if span > 0 else 0.0
    return pair, weight


def piezometric_fill(p: np.ndarray, rho: np.ndarray, y: np.ndarray, pair: np.ndarray,
                     weight: np.ndarray, g: float) -> np.ndarray:
    """p at the probes with an opening pair: p + rho g y interpolated between the two
    openings (their mixture densities rho), less rho g y at the probe."""
    out = p.copy()
    m = pair[:, 0] >= 0
    a, b, w = pair[m, 0], pair[m, 1], weight[m]
    rho_q = (1 - w) * rho[a] + w * rho[b]
    head = (1 - w) * (p[a] + rho[a] * g * y[a]) + w * (p[b] + rho[b] * g * y[b])
    out[m] = head - rho_q * g * y[m]
    return out


@dataclass
class PatchFaces:
    """The faces of one patch that feed probes: their centres (sampled by patchProbes)."""

    name: str
    centres: np.ndarray  # (k, 2)


class ProbeSampling:
    """Maps the scene's probes onto sampled patch faces (see the module docstring)."""

    def __init__(self, scene: Scene, flume: Flume, mesh: PolyMesh) -> None:
        pr = scene.probes
        self.scene = scene
        self.y_top = flume.y_top
        n = pr.count
        tol = flume.tolerance
        patches = [p for p in (*flume.walls, "bottom") if p in mesh.patches]
        segs = {p: mesh.face_segments(mesh.patch_faces(p)) for p in patches}
        centres = {p: 0.5 * (segs[p][:, 0] + segs[p][:, 1]) for p in patches}
        used: dict[str, dict[int, int]] = {p: {} for p in patches}  # patch -> face -> slot

        def slot(p: str, f: int) -> tuple[str, int]:
            if f not in used[p]:
                used[p][f] = len(used[p])
            return p, used[p][f]

        # Sampled probes: bracketing faces (i, j) with weight w of j.
        self.sampled = np.zeros(n, dtype=bool)
        refs: list[tuple[tuple[str, int], tuple[str, int], float] | None] = [None] * n
        name_of = {i: b.name for i, b in enumerate(scene.blocks)}
        for k in range(n):
            p = name_of[int(pr.block[k])]
            if p not in segs:
                continue
            q = pr.points[k]
            # only faces along the probe's own edge (a corner probe of a buried side is near
            # the neighbouring side's faces, which do not carry that side's pressure)
            normals = _unit_normals(segs[p])
            along = np.abs(normals @ pr.normals[k]) > 0.9
            offset = np.abs(np.einsum("ij,ij->i", q - centres[p], normals))
            d = np.where(along & (offset <= tol), _segment_distance(q, segs[p]), np.inf)
            f = int(np.argmin(d))
            if d[f] > 0.5 * flume.sizes.near:  # beyond the patch's last face
                continue
            self.sampled[k] = True
            seg = segs[p][f]
            u = seg[1] - seg[0]
            u /= np.linalg.norm(u)
            s = float(np.dot(q - centres[p][f], u))
            end = seg[1] if s > 0 else seg[0]
            near_end = np.minimum(np.hypot(*(segs[p][:, 0] - end).T),
                                  np.hypot(*(segs[p][:, 1] - end).T))
            near_end[f] = np.inf
            g = int(np.argmin(near_end))
            w = 0.0
            if near_end[g] < 1e-6:
                v = segs[p][g][1] - segs[p][g][0]
                v /= np.linalg.norm(v)
                if abs(float(np.dot(u, v))) > 0.95:
                    span = float(np.dot(centres[p][g] - centres[p][f], u))
                    w = float(np.clip(s / span, 0.0, 1.0)) if abs(span) > 1e-12 else 0.0
            refs[k] = (slot(p, f), slot(p, g if w > 0 else f), w)
        # Buried probes: between their clearance's openings, else the nearest wetted face.
        self.between, self.between_w = perimeter_openings(pr, self.sampled, scene.blocks)
        nearest: list[tuple[str, int] | None] = [None] * n
        for k in np.flatnonzero(~self.sampled & (self.between[:, 0] < 0)):
            best = (np.inf, None)
            for p in patches:
                d = _segment_distance(pr.points[k], segs[p])
                f = int(np.argmin(d))
                if d[f] < best[0]:
                    best = (d[f], (p, f))
            if best[1] is None:
                raise ValueError("no wetted patch face to take a buried probe's pressure from")
            nearest[k] = slot(*best[1])
        self.faces = {p: PatchFaces(p, np.array([centres[p][f] for f in sorted(used[p],
                                                  key=used[p].get)]).reshape(-1, 2))
                      for p in patches if used[p]}
        offset, start = {}, 0
        for p, pf in self.faces.items():
            offset[p] = start
            start += len(pf.centres)
        self.n_faces = start

        def flat(ref: tuple[str, int]) -> int:
            return offset[ref[0]] + ref[1]

        self.idx = np.zeros((n, 2), dtype=int)
        self.w = np.zeros(n)
        self.is_nearest = np.zeros(n, dtype=bool)
        for k in range(n):
            if refs[k] is not None:
                a, b, w = refs[k]
                self.idx[k] = (flat(a), flat(b))
                self.w[k] = w
            elif nearest[k] is not None:
                self.idx[k] = (flat(nearest[k]), flat(nearest[k]))
                self.is_nearest[k] = True
        self.face_y = np.concatenate([pf.centres[:, 1] for pf in self.faces.values()]
                                     ) if self.faces else np.zeros(0)

    def pressure(self, p_faces: np.ndarray, alpha_faces: np.ndarray) -> np.ndarray:
        """Gauge pressure at every probe from p and alpha.water at the sampled faces (in the
        order of self.faces)."""
        sc = self.scene
        rho_w, g = sc.water.density, sc.water.gravity
        gauge = p_faces - RHO_AIR * g * (self.y_top - self.face_y)
        a = np.clip(alpha_faces, 0.0, 1.0)
        i, j = self.idx[:, 0], self.idx[:, 1]
        w = self.w
        y_i, y_j = self.face_y[i], self.face_y[j]
        a_i, a_j = a[i], a[j]
        y_q = sc.probes.points[:, 1]
        # the free surface between two faces whose water fractions straddle one half, with
        # the water below it
        kink = ((a_i - 0.5) * (a_j - 0.5) < 0) & (np.abs(y_i - y_j) > 1e-9) & (w > 0)
        wet_low = np.where(a_i > a_j, y_i < y_j, y_j < y_i)
        kink &= wet_low
        y_s = np.where(kink, y_i + (0.5 - a_i) / np.where(kink, a_j - a_i, 1.0) * (y_j - y_i),
                       -np.inf)

        def hydro(y: np.ndarray) -> np.ndarray:
            return rho_w * g * np.clip(y_s - y, 0.0, None)

        out = ((1 - w) * (gauge[i] - hydro(y_i)) + w * (gauge[j] - hydro(y_j)) + hydro(y_q))
        lone = w == 0  # a patch end: the face moved hydrostatically with its mixture density
        rho_i = a_i * rho_w + (1 - a_i) * RHO_AIR
        out = np.where(lone, gauge[i] + rho_i * g * (y_i - y_q), out)
        rho_q = (1 - w) * rho_i + w * (a_j * rho_w + (1 - a_j) * RHO_AIR)  # rho_i where lone
        return piezometric_fill(out, rho_q, y_q, self.between, self.between_w, g)
