"""2D sections of the shoreward armour units (paper Fig. 15): cube, accropod, tetrapod.

Each function returns a CCW polygon (n, 2) for a unit of height H, resting with its lowest
point at y = 0 and centred on x = 0 in its bounding box. Accropod and tetrapod are concave.

Sources of the proportions (a 2D DDA section is a side view, drawn from the standard unit):
- Tetrapod (Danel 1953, Neyrpic; Rock Manual, CIRIA 2007, Table 5.x: volume about 0.28 H^3):
  four truncated-cone legs at the tetrahedral angle (cos = -1/3) from a central hub. Seen
  along one of the three standing legs, the upright leg points up, two legs point outwards at
  atan((1/3) / (sqrt(8)/3 * sin 120 deg)) = 22.2 deg below horizontal, and the leg towards the
  viewer is foreshortened to a stub 1/3 of the leg length long; all three lower tips lie on one
  level, so the section stands on three feet. Leg length from the hub L = 3H/4; leg diameter
  about 0.36 H at the hub and 0.22 H at the tip (approximate proportions of the standard
  unit; the section's area is 0.52 H^2).
- Accropod (Sogreah, Accropod I; volume about 0.34 H^3): a shank of length about H with a pair
  of horns at each end, the two pairs at right angles in 3D. The 2D section draws both pairs
  in the plane (the usual 2D idealisation of an interlocking unit): a shank 0.36 H thick
  joining two horn bars of height H that taper to 0.2 H at their tips, an H on its side,
  concave, standing on two horn tips. (A true side view, with one pair seen end-on as a short
  nose, stands on a single horn tip and falls over; that section cannot be stacked.)
"""

from __future__ import annotations

import math

import numpy as np
import shapely
from shapely.geometry import Polygon, box

from services.scene.geometry import ccw, drop_redundant


def _leg(direction: float, length: float, w_root: float, w_tip: float) -> Polygon:
    """A trapezoidal leg from the origin along angle `direction` (rad)."""
    d = np.array([math.cos(direction), math.sin(direction)])
    n = np.array([-d[1], d[0]])
    pts = [n * w_root / 2, -n * w_root / 2, d * length - n * w_tip / 2, d * length + n * w_tip / 2]
    return Polygon(pts)


def _to_array(poly: Polygon) -> np.ndarray:
    v = np.asarray(poly.exterior.coords)[:-1]
    v = ccw(v)
    v = drop_redundant(v, 1e-9)
    lo = v.min(axis=0)
    hi = v.max(axis=0)
    v = v - np.array([(lo[0] + hi[0]) / 2, lo[1]])
    return ccw(v)


def cube(height: float) -> np.ndarray:
    """Square section of side H."""
    h = height
    return np.array([[-h / 2, 0.0], [h / 2, 0.0], [h / 2, h], [-h / 2, h]])


def tetrapod(height: float) -> np.ndarray:
    """Side view of a standing tetrapod: upright leg, two outward legs, a foreshortened stub."""
    leg = 0.75 * height
    w_root, w_tip = 0.36 * height, 0.22 * height
    # A standing leg's unit vector seen across the viewing axis: (sqrt(8)/3 sin 120, -1/3).
    across, drop = math.sqrt(8.0) / 3.0 * math.sin(math.radians(120.0)), 1.0 / 3.0
    down = math.atan2(drop, across)
    seen = leg * math.hypot(across, drop)  # projected length of an outward leg
    parts = [
        _leg(math.pi / 2, leg, w_root, w_tip),
        _leg(-down, seen, w_root, w_tip),
        _leg(math.pi + down, seen, w_root, w_tip),
        _leg(-math.pi / 2, leg / 3.0, w_root, w_tip),
    ]
    shape = shapely.union_all(parts)
    # Cut the lower tips flat on one level (they all lie at -L/3 from the hub).
    lo = -leg / 3.0
    shape = shape.intersection(box(-10 * height, lo, 10 * height, 10 * height))
    shape = shapely.set_precision(shape, 1e-9 * height)
    if not isinstance(shape, Polygon):
        shape = max(shape.geoms, key=lambda g: g.area)
    return _to_array(shape)


def accropod(height: float) -> np.ndarray:
    """Side view across the shank with both horn pairs drawn in the plane: an H on its side."""
    h = height
    shank_len, shank_thk = 1.0 * h, 0.36 * h
    bar_w = 0.30 * h  # a horn pair seen side-on: a bar of height H tapering to its tips
    yc = h / 2
    parts = [box(-shank_len / 2, yc - shank_thk / 2, shank_len / 2, yc + shank_thk / 2)]
    for x0 in (-shank_len / 2, shank_len / 2):
        parts.append(Polygon([
            (x0 - bar_w / 2, yc), (x0 - bar_w * 0.35, 0.0), (x0 + bar_w * 0.35, 0.0),
            (x0 + bar_w / 2, yc), (x0 + bar_w * 0.35, h), (x0 - bar_w * 0.35, h),
        ]))
    shape = shapely.set_precision(shapely.union_all(parts), 1e-9 * h)
    return _to_array(shape)


SHAPES = {"cube": cube, "accropod": accropod, "tetrapod": tetrapod}


def unit_section(shape: str, height: float) -> np.ndarray:
    """The 2D section of an armour unit of the given shape and height H."""
    return SHAPES[shape](height)
