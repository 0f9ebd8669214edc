"""Exact polygon measures (shoelace) and small geometric helpers, numpy in and out."""

from __future__ import annotations

import numpy as np


def signed_area(vertices: np.ndarray) -> float:
    """Signed area of a simple polygon (positive when counter-clockwise), shoelace formula."""
    x, y = vertices[:, 0], vertices[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def centroid(vertices: np.ndarray) -> np.ndarray:
    """Area centroid of a simple polygon (convex or concave), exact."""
    x, y = vertices[:, 0], vertices[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cross = x * yn - xn * y
    a = 0.5 * cross.sum()
    cx = ((x + xn) * cross).sum() / (6.0 * a)
    cy = ((y + yn) * cross).sum() / (6.0 * a)
    return np.array([cx, cy])


def ccw(vertices: np.ndarray) -> np.ndarray:
    """The same polygon, counter-clockwise, without a repeated closing vertex."""
    v = np.asarray(vertices, dtype=float)
    if len(v) > 1 and np.allclose(v[0], v[-1]):
        v = v[:-1]
    if signed_area(v) < 0:
        v = v[::-1]
    return np.ascontiguousarray(v)


def rotate(vertices: np.ndarray, angle: float, about: np.ndarray) -> np.ndarray:
    """Rotate points by `angle` (rad, CCW) about the point `about`."""
    c, s = np.cos(angle), np.sin(angle)
    r = np.array([[c, -s], [s, c]])
    return (vertices - about) @ r.T + about


def outward_normals(vertices: np.ndarray) -> np.ndarray:
    """Outward unit normal of each edge k (vertex k to k+1) of a CCW polygon."""
    d = np.roll(vertices, -1, axis=0) - vertices
    n = np.column_stack([d[:, 1], -d[:, 0]])
    return n / np.linalg.norm(n, axis=1, keepdims=True)


def drop_redundant(vertices: np.ndarray, tol: float = 1e-9) -> np.ndarray:
    """Remove repeated and collinear vertices (keeps the polygon's shape exactly)."""
    v = vertices
    changed = True
    while changed and len(v) > 3:
        changed = False
        prev, nxt = np.roll(v, 1, axis=0), np.roll(v, -1, axis=0)
        a, b = v - prev, nxt - v
        cross = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
        scale = np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1) + 1e-300
        bad = (np.abs(cross) <= tol * scale) & (np.einsum("ij,ij->i", a, b) >= 0)
        bad |= np.linalg.norm(a, axis=1) <= tol
        if bad.any():
            v = v[~bad] if (~bad).sum() >= 3 else v
            changed = bool(bad.any()) and (~bad).sum() >= 3
    return v
