"""Mesh a flume (flume.py) for OpenFOAM: Cartesian cut cells in 2D, written as a one-cell-thick
polyMesh.

Rows and columns: near-size (fluid.resolution) squares over the structure zone (the mound,
the caisson and the armour units, a few far cells beyond), columns growing by at most 12% a
cell to the far size towards both ends; the same rows run the whole length of the flume:
near-size over the structure's height band, growing to twice that at the bed and to the jet
size (2 near) above, so the free surface crosses no hanging node anywhere (with coarser rows
in the far fields, the still surface sat on hanging nodes where the zone met them and bred
spurious currents there). A row of faces lies on the still water level (cells are wet or dry
at rest, so every probe reads the exact hydrostatic pressure in still water), a column of
faces on the overtopping section, and grid lines are moved onto the outline's vertex
coordinates, so axis-parallel block sides (the caisson, the cubes, the berm) are met by cell
faces. Each box is cut by the fluid regions (body-fitted: the sloped sides of the mound, the
accropod and tetrapod sections), cut cells with a reflex corner are split at it (OpenFOAM
wants convex cells) and cut cells smaller than MERGE_FRACTION of their box join the
neighbour they share the longest edge with (when the union stays convex), so no cell is a
sliver. Where cut cells joined, cells meet with hanging nodes (polygonal faces, which
OpenFOAM takes as they are).

Why not gmsh (tried first, the pip wheel): its frontal-Delaunay quads are neither orthogonal
nor aligned with gravity near the free surface, where interFoam's buoyancy and pressure terms
then fall out of balance: spurious air currents grew to 40 m/s in the paper run (limiting the
time step), and the small low-crest case blew up within 0.2 s. On orthogonal rows the same
still water stays at rest to 1e-9 m/s.

The 2D mesh is extruded one cell (1 m, the breakwater's unit length) straight into
constant/polyMesh: front and back `empty`, the blocks and the ground `wall`, one cellZone per
region (porous, seaward, shoreward), the overtopping section a faceZone oriented so shoreward
flux counts positive. checkMesh runs on the result; a failed check stops the case with its
log.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import shapely
import shapely.prepared
from shapely.geometry import Polygon

from services.fluid.models.openfoam.environment import run_tool
from services.fluid.models.openfoam.flume import GRID_M, Flume

WALL_TYPES = {"bottom": "wall", "inlet": "wall", "outlet": "wall"}
EMPTY = "frontAndBack"
SECTION = "overtopping"


class MeshError(RuntimeError):
    """The mesher or a mesh check failed."""


# Cut-cell mesher ------------------------------------------------------------------------
MERGE_FRACTION = 0.3  # cut cells smaller than this fraction of their box join a neighbour
# (at 0.15 a quarter-box triangle on the low-crest mound slope grew a spurious velocity as 1/dt
# and the time step collapsed within 0.2 s; at 0.3 the case runs through its overtopping)
GROWTH = 1.12  # size ratio of neighbouring rows and columns outside the uniform parts


@dataclass
class Mesh2D:
    """A 2D polygonal mesh: nodes and CCW cells (node cycles, hanging nodes included), with
    the region of each cell."""

    nodes: np.ndarray  # (n, 2)
    cells: list[np.ndarray]
    region: list[str]


def graded(a: float, b: float, h0: float, h1: float, ratio: float = GROWTH) -> np.ndarray:
    """Nodes from a to b (either direction): first interval h0, growing by `ratio` up to h1,
    all scaled a little so the last node is b."""
    length = abs(b - a)
    if length <= 1e-12:
        return np.array([a])
    sizes, s, total = [], h0, 0.0
    while total < length - 1e-9 * length:
        sizes.append(s)
        total += s
        s = min(s * ratio, h1)
    steps = np.array(sizes) * (length / total)
    x = a + math.copysign(1.0, b - a) * np.concatenate([[0.0], np.cumsum(steps)])
    x[-1] = b
    return x


def uniform(lo: float, hi: float, h: float, anchor: float) -> np.ndarray:
    """Nodes anchor + k h that lie in [lo, hi]."""
    k0 = math.ceil((lo - anchor) / h - 1e-9)
    k1 = math.floor((hi - anchor) / h + 1e-9)
    return anchor + h * np.arange(k0, k1 + 1)


def _axis(lo: float, hi: float, fine_lo: float, fine_hi: float, h: float, anchor: float,
          h_lo: float, h_hi: float) -> np.ndarray:
    """Uniform h through `anchor` on [fine_lo, fine_hi], graded to h_lo / h_hi towards the
    ends lo / hi."""
    mid = uniform(max(lo, fine_lo), min(hi, fine_hi), h, anchor)
    if len(mid) == 0:
        mid = np.array([min(max(anchor, lo), hi)])
    left = graded(mid[0], lo, h * GROWTH, h_lo)[::-1]
    right = graded(mid[-1], hi, h * GROWTH, h_hi)
    x = np.concatenate([left[:-1], mid, right[1:]])
    x = np.round(x / GRID_M) * GRID_M  # on the grid the flume's outlines are snapped to
    keep = np.r_[True, np.diff(x) > 0.5 * GRID_M]
    return x[keep]


def _snap_lines(x: np.ndarray, values: np.ndarray, keep: list[float]) -> np.ndarray:
    """Move grid lines onto the outline's vertex coordinates (within half the local
    spacing), so blocks with axis-parallel sides are met by cell faces rather than cut; lines
    in `keep` (the still level, the overtopping section, the ends) stay where they are."""
    x = x.copy()
    fixed = np.zeros(len(x), dtype=bool)
    fixed[[0, -1]] = True
    for k in keep:
        fixed[np.abs(x - k) < 2 * GRID_M] = True
    for v in values:
        i = int(np.argmin(np.abs(x - v)))
        if abs(x[i] - v) < 2 * GRID_M:
            fixed[i] = True
            continue
        h = min(x[i] - x[i - 1] if i > 0 else np.inf, x[i + 1] - x[i] if i + 1 < len(x)
                else np.inf)
        if fixed[i] or abs(x[i] - v) > 0.5 * h + GRID_M:
            continue
        x[i] = v
        fixed[i] = True
    return np.sort(x)


def _outline_coords(flume: Flume, axis: int, lo: float, hi: float) -> np.ndarray:
    """Vertex coordinates of the fluid outline and of the blocks (so a patch ends where its
    block does, also across a closed clearance), outline first."""
    pts = []
    for reg in flume.regions.values():
        for ring in (reg.exterior, *reg.interiors):
            c = np.asarray(ring.coords)[:, axis]
            pts.extend(c[(c > lo) & (c < hi)].tolist())
    outline = np.unique(np.round(np.array(pts) / GRID_M) * GRID_M)
    return np.concatenate([outline, _apart(_exposed_corners(flume, axis, lo, hi), outline,
                                           0.1 * flume.sizes.near)])


def _apart(values: np.ndarray, others: np.ndarray, gap: float) -> np.ndarray:
    """The values farther than `gap` from every one of `others`."""
    if not len(others):
        return values
    d = np.min(np.abs(values[:, None] - others[None, :]), axis=1) if len(values) else values
    return values[d > gap]


def _exposed_corners(flume: Flume, axis: int, lo: float, hi: float) -> np.ndarray:
    """Coordinates of block corners that lie on the fluid outline without being its vertices
    (where a straight outline runs over a closed clearance from one block to the next)."""
    rings = [r for reg in flume.regions.values() for r in (reg.exterior, *reg.interiors)]
    out = []
    for name in flume.walls:
        for v in np.asarray(flume.solids[name].exterior.coords)[:-1]:
            if lo < v[axis] < hi and min(r.distance(shapely.Point(v)) for r in rings) < (
                    2 * flume.tolerance):
                out.append(float(v[axis]))
    return np.unique(np.round(np.array(out) / GRID_M) * GRID_M)


def _columns(flume: Flume) -> tuple[np.ndarray, int, int]:
    """Column nodes; the structure zone is columns i0..i1."""
    s = flume.sizes
    x_a, x_b = flume.structured if flume.structured is not None else (flume.x_in, flume.x_in)
    anchor = flume.section[0] if flume.section is not None else x_a
    if x_b <= x_a:
        x = graded(flume.x_in, flume.x_out, s.far, s.far)
        return x, 0, 0
    x = _axis(flume.x_in, flume.x_out, x_a, x_b, s.near, anchor, s.far, s.far)
    fine = np.flatnonzero(np.abs(np.diff(x) - s.near) < 4 * GRID_M + 1e-6 * s.near)
    i0, i1 = int(fine[0]), int(fine[-1]) + 1
    x_lo, x_hi = x[i0], x[i1]
    x = _snap_lines(x, _outline_coords(flume, 0, x_lo, x_hi), [anchor, x_lo, x_hi])
    return x, i0, i1


def _rows(flume: Flume) -> np.ndarray:
    """Row nodes of the whole flume (see the module docstring)."""
    s, swl, top, bot = flume.sizes, flume.still_level, flume.y_top, flume.y_bottom
    if swl is None or not (bot < swl < top):
        swl = 0.5 * (bot + top)
    lo, hi = flume.fine_rows if flume.fine_rows[1] > flume.fine_rows[0] else (swl, swl)
    y = _axis(bot, top, lo, hi, s.near, swl, 2 * s.near, s.jet)
    if flume.structured is None:
        return _snap_lines(y, np.zeros(0), [swl])
    x_a, x_b = flume.structured
    inside = [
        float(v) for reg in flume.regions.values()
        for ring in (reg.exterior, *reg.interiors)
        for xv, v in np.asarray(ring.coords) if x_a < xv < x_b and bot < v < top]
    values = np.unique(np.round(np.array(inside) / GRID_M) * GRID_M)
    extra = _exposed_corners(flume, 1, bot, top)
    values = np.concatenate([values, _apart(extra, values, 0.1 * s.near)])
    return _snap_lines(y, values, [swl])


def estimated_cells(flume: Flume) -> int:
    """Cells the cut-cell mesh of this flume will have, without meshing it: its rows times
    its columns times the fluid's share of the flume's box (cheap, where meshing a scene of
    millions of cells takes hours and gigabytes)."""
    x, _, _ = _columns(flume)
    y = _rows(flume)
    share = flume.fluid.area / ((flume.x_out - flume.x_in) * (flume.y_top - flume.y_bottom))
    return round((len(x) - 1) * (len(y) - 1) * share)


def cut_cell_mesh(flume: Flume) -> Mesh2D:
    """Boxes of the row and column lines cut by the fluid regions; small cut cells merged."""
    x, _, _ = _columns(flume)
    y_all = _rows(flume)
    polys: list[Polygon] = []
    region: list[str] = []
    full: list[bool] = []
    box_area: list[float] = []
    for name, reg in flume.regions.items():
        bx0, by0, bx1, by1 = reg.bounds
        prepared = shapely.prepared.prep(reg)
        for i in range(len(x) - 1):
            if x[i + 1] <= bx0 or x[i] >= bx1:
                continue
            y = y_all
            j = np.flatnonzero((y[1:] > by0) & (y[:-1] < by1))
            if not len(j):
                continue
            boxes = shapely.box(x[i], y[j], x[i + 1], y[j + 1])
            inside = np.array([prepared.contains(b) for b in boxes])
            for b, k, ins in zip(boxes, j, inside, strict=True):
                area = (x[i + 1] - x[i]) * (y[k + 1] - y[k])
                if ins:
                    polys.append(b)
                    region.append(name)
                    full.append(True)
                    box_area.append(area)
                    continue
                cut = b.intersection(reg).buffer(0)  # buffer(0): no zero-width spikes
                for piece in _convex_pieces(_polygons(cut), b):
                    if piece.area > 1e-6 * area:
                        polys.append(piece)
                        region.append(name)
                        full.append(False)
                        box_area.append(area)
    polys = _merge_small(polys, region, full, box_area)
    return _drop_straight_nodes(_index(polys, region, flume.sizes.near), flume)


def _polygons(geom) -> list[Polygon]:
    if geom.is_empty:
        return []
    if isinstance(geom, Polygon):
        return [geom]
    return [g for g in getattr(geom, "geoms", []) if isinstance(g, Polygon)]


def _reflex(ring: np.ndarray) -> list[np.ndarray]:
    """Reflex vertices of a CCW ring."""
    prev, nxt = np.roll(ring, 1, axis=0), np.roll(ring, -1, axis=0)
    a, b = ring - prev, nxt - ring
    cross = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    scale = np.hypot(*a.T) * np.hypot(*b.T) + 1e-300
    return [ring[k] for k in np.flatnonzero(cross < -1e-9 * scale)]


def _convex_pieces(pieces: list[Polygon], box: Polygon, depth: int = 0) -> list[Polygon]:
    """Split non-convex cut cells (a block corner inside the box) by the horizontal, else
    vertical, line through a reflex vertex: OpenFOAM wants convex cells."""
    out = []
    x0, y0, x1, y1 = box.bounds
    for p in pieces:
        p = Polygon(p.exterior)
        ring = np.asarray(p.exterior.coords)[:-1]
        if signed_area_np(ring) < 0:
            ring = ring[::-1]
        reflex = _reflex(ring)
        if not reflex or depth > 3:
            out.append(p)
            continue
        vx, vy = reflex[0]
        split, best = None, 0.0
        for cutter in (shapely.box(x0 - 1, vy, x1 + 1, y1 + 1),
                       shapely.box(vx, y0 - 1, x1 + 1, y1 + 1)):
            parts = _polygons(p.intersection(cutter).buffer(0))
            parts += _polygons(p.difference(cutter).buffer(0))
            smallest = min((q.area for q in parts), default=0.0)
            if len(parts) >= 2 and smallest > best:  # the split whose smallest piece is largest
                split, best = parts, smallest
        if split is None:
            out.append(p)
        else:
            out.extend(_convex_pieces(split, box, depth + 1))
    return out


def _is_convex(p: Polygon) -> bool:
    return p.area >= (1 - 1e-9) * p.convex_hull.area


def _merge_small(polys: list[Polygon], region: list[str], full: list[bool],
                 box_area: list[float]) -> list[Polygon]:
    """Join every cut cell smaller than MERGE_FRACTION of its box to the neighbour (same
    region) it shares the longest edge with."""
    alive = [True] * len(polys)
    for _ in range(4):
        small = [k for k in range(len(polys)) if alive[k] and not full[k]
                 and polys[k].area < MERGE_FRACTION * box_area[k]]
        if not small:
            break
        tree = shapely.STRtree(polys)
        merged_any = False
        for k in small:
            if not alive[k] or polys[k].area >= MERGE_FRACTION * box_area[k]:
                continue
            best, best_len = None, 1e-9 * math.sqrt(box_area[k])
            for m in tree.query(polys[k]):
                m = int(m)
                if m == k or not alive[m] or region[m] != region[k]:
                    continue
                shared = polys[k].boundary.intersection(polys[m].boundary).length
                if shared <= 1e-9 * math.sqrt(box_area[k]):
                    continue
                if not _is_convex(polys[k].union(polys[m])):
                    continue  # OpenFOAM wants convex cells: a small cell is the lesser harm
                if shared > best_len:
                    best, best_len = m, shared
            if best is None:
                continue
            union = polys[k].union(polys[best]).buffer(0)
            if not isinstance(union, Polygon):
                continue
            polys[best] = Polygon(union.exterior)
            full[best] = False
            box_area[best] = max(box_area[best], box_area[k])
            alive[k] = False
            merged_any = True
        if not merged_any:
            break
    kept = [p for p, a in zip(polys, alive, strict=True) if a]
    region[:] = [r for r, a in zip(region, alive, strict=True) if a]
    return kept


def _index(polys: list[Polygon], region: list[str], h_box: float) -> Mesh2D:
    """Shared node indices (hanging nodes inserted into the edges they lie on)."""
    rings = []
    for p in polys:
        c = np.asarray(p.exterior.coords)[:-1]
        if signed_area_np(c) < 0:
            c = c[::-1]
        rings.append(c)
    # nodes closer than 3% of a near cell are one node (no sliver faces)
    tol = max(0.03 * h_box, 10 * GRID_M)
    reps: dict[tuple[int, int], list[int]] = {}
    coords: list[np.ndarray] = []
    ring_ids: list[list[int]] = []
    for c in rings:
        ids = []
        for pt in c:
            bx, by = int(pt[0] // tol), int(pt[1] // tol)
            hit = None
            for kx in (bx - 1, bx, bx + 1):
                for ky in (by - 1, by, by + 1):
                    for n in reps.get((kx, ky), ()):
                        if abs(coords[n][0] - pt[0]) <= tol and abs(coords[n][1] - pt[1]) <= tol:
                            hit = n
                            break
                    if hit is not None:
                        break
                if hit is not None:
                    break
            if hit is None:
                hit = len(coords)
                coords.append(pt)
                reps.setdefault((bx, by), []).append(hit)
            ids.append(hit)
        ring_ids.append(_clean_cycle(ids))
    nodes = np.array(coords)
    # bucket the nodes to find the ones lying inside an edge (a neighbour's hanging node)
    h = max(float(np.median(np.concatenate([np.hypot(*np.diff(np.vstack([c, c[:1]]),
                                                              axis=0).T) for c in rings]))),
            1e-6)
    buckets: dict[tuple[int, int], list[int]] = {}
    for n, (px, py) in enumerate(nodes):
        buckets.setdefault((int(px // h), int(py // h)), []).append(n)
    cells, kept_region = [], []
    for ids, reg in zip(ring_ids, region, strict=True):
        if len(ids) < 3 or signed_area_np(nodes[ids]) <= 1e-6 * h_box**2:
            continue  # collapsed by the node merging
        out: list[int] = []
        for a, b in zip(ids, ids[1:] + ids[:1], strict=True):
            out.append(a)
            pa, pb = nodes[a], nodes[b]
            d = pb - pa
            length2 = float(d @ d)
            if length2 == 0:
                continue
            lo = np.minimum(pa, pb)
            hi = np.maximum(pa, pb)
            found = []
            for bx in range(int(lo[0] // h) - 1, int(hi[0] // h) + 2):
                for by in range(int(lo[1] // h) - 1, int(hi[1] // h) + 2):
                    for n in buckets.get((bx, by), ()):
                        if n in (a, b):
                            continue
                        q = nodes[n] - pa
                        t = float(q @ d) / length2
                        if 1e-9 < t < 1 - 1e-9:
                            off = abs(q[0] * d[1] - q[1] * d[0]) / math.sqrt(length2)
                            if off < 0.5 * tol:
                                found.append((t, n))
            out.extend(n for _, n in sorted(found))
        cells.append(np.array(_clean_cycle(out), dtype=int))
        kept_region.append(reg)
    return Mesh2D(nodes, cells, kept_region)


def _drop_straight_nodes(m: Mesh2D, flume: Flume) -> Mesh2D:
    """Remove nodes that lie straight between their neighbours in every cell they belong to
    (left by merges or by columns ending next to a wall): two faces between the same cells,
    or two boundary faces of one patch, become one (short faces beside long ones are skew)."""
    users: dict[int, list[int]] = {}
    for c, v in enumerate(m.cells):
        for n in v:
            users.setdefault(int(n), []).append(c)
    drop = set()
    for n, cs in users.items():
        if len(cs) > 2:
            continue
        straight = True
        ends = []
        for c in cs:
            v = m.cells[c]
            i = int(np.flatnonzero(v == n)[0])
            a, b = m.nodes[v[i - 1]], m.nodes[v[(i + 1) % len(v)]]
            d1, d2 = m.nodes[n] - a, b - m.nodes[n]
            cross = d1[0] * d2[1] - d1[1] * d2[0]
            if abs(cross) > 1e-9 * np.hypot(*d1) * np.hypot(*d2) or float(d1 @ d2) <= 0:
                straight = False
                break
            ends.append((int(v[i - 1]), int(v[(i + 1) % len(v)])))
        if not straight:
            continue
        if len(cs) == 2:
            (a0, b0), (a1, b1) = ends
            if {a0, b0} != {a1, b1}:
                continue  # the neighbours differ: a hanging node of a third cell's edge
        else:
            a, b = ends[0]
            if flume.patch_of(m.nodes[a], m.nodes[n]) != flume.patch_of(m.nodes[n], m.nodes[b]):
                continue  # where two patches meet
        drop.add(n)
    cells = [np.array([n for n in v if int(n) not in drop], dtype=int) for v in m.cells]
    used = np.unique(np.concatenate(cells))
    remap = -np.ones(len(m.nodes), dtype=int)
    remap[used] = np.arange(len(used))
    return Mesh2D(m.nodes[used], [remap[v] for v in cells], m.region)


def _clean_cycle(ids: list[int]) -> list[int]:
    """A node cycle without repeated nodes in a row or zero-width spikes (a, b, a)."""
    out = list(ids)
    changed = True
    while changed and len(out) > 2:
        changed = False
        n = len(out)
        for i in range(n):
            if out[i] == out[(i + 1) % n] or out[(i - 1) % n] == out[(i + 1) % n]:
                del out[i]
                changed = True
                break
    return out


def signed_area_np(c: np.ndarray) -> float:
    x, y = c[:, 0], c[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))

def write_polymesh(case: Path, m: Mesh2D, flume: Flume) -> dict[str, int]:
    """constant/polyMesh of the 2D mesh extruded one cell (1 m) in z: points, faces (internal
    faces in upper-triangular order, then one block per patch), owner, neighbour, boundary
    (front and back `empty`, blocks and ground `wall`), cellZones per region and the
    overtopping faceZone oriented shoreward. Returns the patch face counts."""
    n = len(m.nodes)
    edge_cells: dict[tuple[int, int], list[tuple[int, int, int]]] = {}
    for c, v in enumerate(m.cells):
        for a, b in zip(v, np.roll(v, -1), strict=True):
            key = (min(a, b), max(a, b))
            edge_cells.setdefault(key, []).append((c, int(a), int(b)))
    internal, boundary_of = [], {}
    for key, owners in edge_cells.items():
        if len(owners) == 2:
            (c0, a0, b0), (c1, _, _) = sorted(owners)
            internal.append((c0, c1, a0, b0))  # a0 -> b0 is CCW for c0: normal out of c0
        elif len(owners) == 1:
            boundary_of[key] = owners[0]
        else:
            raise MeshError(f"edge {key} is shared by {len(owners)} cells")
    internal.sort()
    patch_faces: dict[str, list[tuple[int, int, int]]] = {}
    for key, own in boundary_of.items():
        patch = flume.patch_of(m.nodes[key[0]], m.nodes[key[1]])
        patch_faces.setdefault(patch, []).append(own)
    section_edges = set()
    if flume.section is not None:
        x_s, y0, _ = flume.section
        tol = 1e-7 * max(flume.x_out - flume.x_in, 1.0)
        for _c0, _c1, a, b in internal:
            pa, pb = m.nodes[a], m.nodes[b]
            if (abs(pa[0] - x_s) < tol and abs(pb[0] - x_s) < tol
                    and min(pa[1], pb[1]) >= y0 - tol):
                section_edges.add((min(a, b), max(a, b)))
    faces, owner, neighbour = [], [], []
    face_of_edge = {}
    for c0, c1, a, b in internal:
        face_of_edge[(min(a, b), max(a, b))] = len(faces)
        faces.append((a, b, b + n, a + n))
        owner.append(c0)
        neighbour.append(c1)
    patches: dict[str, tuple[int, int]] = {}
    for patch in sorted(patch_faces):
        start = len(faces)
        for c, a, b in sorted(patch_faces[patch]):
            faces.append((a, b, b + n, a + n))
            owner.append(c)
        patches[patch] = (start, len(faces) - start)
    start = len(faces)
    for c, v in enumerate(m.cells):
        faces.append(tuple(int(x) for x in v[::-1]))  # z = 0, normal -z
        owner.append(c)
        faces.append(tuple(int(x) + n for x in v))  # z = 1, normal +z
        owner.append(c)
    patches[EMPTY] = (start, len(faces) - start)
    d = case / "constant" / "polyMesh"
    d.mkdir(parents=True, exist_ok=True)

    def header(cls: str, obj: str, note: str = "") -> str:
        extra = f'    note "{note}";\n' if note else ""
        return ("FoamFile\n{\n    version 2.0;\n    format ascii;\n"
                f'    class {cls};\n{extra}    location "constant/polyMesh";\n'
                f"    object {obj};\n}}\n\n")

    pts = np.vstack([np.column_stack([m.nodes, np.zeros(n)]),
                     np.column_stack([m.nodes, np.ones(n)])])
    (d / "points").write_text(header("vectorField", "points") + f"{len(pts)}\n(\n"
                              + "\n".join(f"({x:.10g} {y:.10g} {z:.10g})" for x, y, z in pts)
                              + "\n)\n")
    (d / "faces").write_text(header("faceList", "faces") + f"{len(faces)}\n(\n"
                             + "\n".join(f"{len(f)}({' '.join(map(str, f))})" for f in faces)
                             + "\n)\n")
    note = f"nPoints:{len(pts)} nCells:{len(m.cells)} nFaces:{len(faces)} " \
           f"nInternalFaces:{len(internal)}"
    (d / "owner").write_text(header("labelList", "owner", note) + f"{len(owner)}\n(\n"
                             + "\n".join(map(str, owner)) + "\n)\n")
    (d / "neighbour").write_text(header("labelList", "neighbour", note)
                                 + f"{len(neighbour)}\n(\n"
                                 + "\n".join(map(str, neighbour)) + "\n)\n")
    types = {EMPTY: "empty", **WALL_TYPES, **{w: "wall" for w in flume.walls},
             "atmosphere": "patch"}
    write_boundary(case, patches, types)
    names = sorted(set(m.region), key=list(flume.regions).index)
    zones = [(name, [c for c, r in enumerate(m.region) if r == name]) for name in names]
    (d / "cellZones").write_text(
        header("regIOobject", "cellZones") + f"{len(zones)}\n(\n"
        + "".join(f"{name}\n{{\n    type cellZone;\n    cellLabels List<label> "
                  f"{len(ids)}({' '.join(map(str, ids))});\n}}\n" for name, ids in zones)
        + ")\n")
    zf = d / "faceZones"
    if flume.section is not None and section_edges:
        x_sec = flume.section[0]
        ids, flips = [], []
        for key in sorted(section_edges):
            f = face_of_edge.get(key)
            if f is None:
                raise MeshError("an overtopping-section edge is not an internal face")
            ids.append(f)
            c = m.cells[owner[f]]
            flips.append(bool(m.nodes[c, 0].mean() > x_sec))  # owner shoreward: flip
        zf.write_text(header("regIOobject", "faceZones") + f"1\n(\n{SECTION}\n{{\n"
                      f"    type faceZone;\n    faceLabels List<label> {len(ids)}"
                      f"({' '.join(map(str, ids))});\n    flipMap List<bool> {len(ids)}"
                      f"({' '.join('1' if f else '0' for f in flips)});\n}}\n)\n")
    else:
        zf.unlink(missing_ok=True)
    return {k: v[1] for k, v in patches.items()}


# polyMesh ------------------------------------------------------------------------------
def _foam_list(text: str) -> str:
    """The body of the first top-level list of an ascii OpenFOAM file."""
    body = text[text.index("}", text.index("FoamFile")) + 1:]
    m = re.search(r"\n\s*(\d+)\s*\n\s*\(", body)
    if m is None:
        raise MeshError("cannot read an OpenFOAM list")
    start = m.end()
    end = body.rindex(")")
    return body[start:end]


@dataclass
class PolyMesh:
    """The parts of constant/polyMesh the model needs (2D: the z = 0 side)."""

    points: np.ndarray  # (n, 3)
    faces: list[np.ndarray]
    owner: np.ndarray
    n_cells: int
    patches: dict[str, tuple[int, int]]  # name -> (startFace, nFaces)
    cell_zones: dict[str, np.ndarray]

    def patch_faces(self, name: str) -> np.ndarray:
        start, n = self.patches[name]
        return np.arange(start, start + n)

    def face_centres(self, ids: np.ndarray) -> np.ndarray:
        return np.array([self.points[self.faces[i]].mean(axis=0) for i in ids]).reshape(-1, 3)

    def face_segments(self, ids: np.ndarray) -> np.ndarray:
        """(n, 2, 2): the 2D segment each lateral face spans."""
        out = np.empty((len(ids), 2, 2))
        for k, i in enumerate(ids):
            p = self.points[self.faces[i]]
            front = p[p[:, 2] < 0.5][:, :2]
            out[k] = front[:2] if len(front) >= 2 else p[:2, :2]
        return out

    def cell_polygons(self) -> list[np.ndarray]:
        """Each cell's 2D polygon: its face on the z = 0 side."""
        polys: list[np.ndarray | None] = [None] * self.n_cells
        for i in self.patch_faces(EMPTY):
            p = self.points[self.faces[i]]
            if p[:, 2].max() < 0.5:
                polys[self.owner[i]] = p[:, :2]
        missing = [c for c, p in enumerate(polys) if p is None]
        if missing:
            raise MeshError(f"{len(missing)} cells have no z = 0 face")
        return polys  # type: ignore[return-value]

    def cell_centres(self) -> np.ndarray:
        from services.scene.geometry import centroid

        return np.array([centroid(p) for p in self.cell_polygons()])


def read_polymesh(case: Path) -> PolyMesh:
    d = case / "constant" / "polyMesh"
    pts = np.array(re.findall(r"\(([^()]+)\)", _foam_list((d / "points").read_text())),
                   dtype=object)
    points = np.array([list(map(float, s.split())) for s in pts])
    faces = [np.array(list(map(int, s.split())), dtype=int)
             for s in re.findall(r"\d+\(([^()]+)\)", _foam_list((d / "faces").read_text()))]
    owner = np.array(_foam_list((d / "owner").read_text()).split(), dtype=int)
    n_cells = int(owner.max()) + 1
    nb = _foam_list((d / "neighbour").read_text()).split()
    if nb:
        n_cells = max(n_cells, int(max(map(int, nb))) + 1)
    patches = {}
    for name, body in re.findall(r"\n\s*(\w+)\s*\n\s*\{([^}]*)\}", (d / "boundary").read_text()):
        if name == "FoamFile":
            continue
        n = int(re.search(r"nFaces\s+(\d+)", body).group(1))
        s = int(re.search(r"startFace\s+(\d+)", body).group(1))
        patches[name] = (s, n)
    zones = {}
    zf = d / "cellZones"
    if zf.exists():
        text = zf.read_text()
        for name, n, body in re.findall(r"\n(\w+)\s*\{\s*type\s+cellZone;\s*cellLabels\s+"
                                        r"List<label>\s*(\d+)\s*\(([^)]*)\)", text):
            zones[name] = np.array(body.split(), dtype=int)
            if len(zones[name]) != int(n):
                raise MeshError(f"cellZone {name}: read {len(zones[name])} of {n} labels")
    return PolyMesh(points, faces, owner, n_cells, patches, zones)


def write_boundary(case: Path, patches: dict[str, tuple[int, int]],
                   types: dict[str, str]) -> None:
    """constant/polyMesh/boundary with the given patch types (empty patches dropped)."""
    lines = ["FoamFile", "{", "    version 2.0;", "    format ascii;",
             "    class polyBoundaryMesh;", '    location "constant/polyMesh";',
             "    object boundary;", "}", ""]
    kept = [(n, s) for n, s in patches.items() if s[1] > 0]
    lines.append(f"{len(kept)}")
    lines.append("(")
    for name, (start, n) in kept:
        t = types.get(name, "patch")
        extra = "    inGroups List<word> 1(wall);\n" if t == "wall" else ""
        lines.append(f"{name}\n{{\n    type {t};\n{extra}    nFaces {n};\n"
                     f"    startFace {start};\n}}")
    lines.append(")")
    (case / "constant" / "polyMesh" / "boundary").write_text("\n".join(lines) + "\n")


def fraction_below(cells: list[np.ndarray], surface) -> np.ndarray:
    """Area fraction of each cell polygon below y = surface(x), the surface taken linear
    across each cell (its chord between the cell's extreme abscissae)."""
    from services.scene.geometry import signed_area

    lo = np.array([c[:, 1].min() for c in cells])
    hi = np.array([c[:, 1].max() for c in cells])
    x0 = np.array([c[:, 0].min() for c in cells])
    x1 = np.array([c[:, 0].max() for c in cells])
    s0, s1 = np.asarray(surface(x0), float), np.asarray(surface(x1), float)
    out = np.where(hi <= np.minimum(s0, s1), 1.0, 0.0)
    cut = (hi > np.minimum(s0, s1)) & (lo < np.maximum(s0, s1))
    for k in np.flatnonzero(cut):
        c = cells[k]
        span = x1[k] - x0[k]
        level = s0[k] + (s1[k] - s0[k]) * (c[:, 0] - x0[k]) / (span if span > 0 else 1.0)
        f = level - c[:, 1]  # >= 0 below the surface
        kept = []
        for i in range(len(c)):
            j = (i + 1) % len(c)
            if f[i] >= 0:
                kept.append(c[i])
            if (f[i] >= 0) != (f[j] >= 0):
                r = f[i] / (f[i] - f[j])
                kept.append(c[i] + r * (c[j] - c[i]))
        if len(kept) >= 3:
            out[k] = abs(signed_area(np.array(kept))) / abs(signed_area(c))
    return np.clip(out, 0.0, 1.0)


@dataclass
class MeshReport:
    cells: int
    hexahedra: int
    prisms: int
    check_ok: bool
    max_skewness: float | None
    max_aspect_ratio: float | None
    max_non_orthogonality: float | None


def _check_value(log: str, pattern: str) -> float | None:
    m = re.search(pattern, log)
    return float(m.group(1)) if m else None


def mesh_flume(case: Path, flume: Flume) -> tuple[PolyMesh, MeshReport]:
    """Cut-cell 2D mesh -> constant/polyMesh -> checkMesh."""
    m2 = cut_cell_mesh(flume)
    write_polymesh(case, m2, flume)
    mesh = read_polymesh(case)
    run_tool(["checkMesh", "-constant"], case, "checkMesh")
    log = (case / "log.checkMesh").read_text()
    ok = "Mesh OK." in log
    n_quad = sum(1 for c in m2.cells if len(c) == 4)
    report = MeshReport(
        mesh.n_cells, n_quad, mesh.n_cells - n_quad, ok,
        _check_value(log, r"Max skewness = ([\d.eE+-]+)"),
        _check_value(log, r"Max aspect ratio = ([\d.eE+-]+)"),
        _check_value(log, r"Mesh non-orthogonality Max: ([\d.eE+-]+)"))
    if not ok:
        failed = [ln.strip() for ln in log.splitlines() if ln.strip().startswith("***")]
        raise MeshError("checkMesh failed on the flume mesh (log.checkMesh): "
                        + "; ".join(failed[:5]))
    return mesh, report
