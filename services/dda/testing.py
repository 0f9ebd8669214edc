"""Small builders for validation cases: DDA models and Scenes from plain polygons."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from services.dda import kernel
from services.dda.assembly import contact_rhs, contact_vectors
from services.dda.blocks import block_system
from services.dda.contact import C_BE, C_BV, C_D0, C_EDG, C_L, C_NX, C_NY, C_PX, C_PY, C_T
from services.dda.geometry import all_moments
from services.dda.solver import DdaModel, Params
from services.scene.builder import build_probes
from services.scene.geometry import ccw, centroid, signed_area
from services.scene.model import Block, Gauges, Joint, Material, Scene, Water, Wave
from services.scene.schema import Scenario

CONCRETE = Material("concrete", 2400.0, 50e9, 0.30)


def box(x0: float, y0: float, x1: float, y1: float) -> np.ndarray:
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], float)


def rotated(v: np.ndarray, angle: float, about=(0.0, 0.0)) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    o = np.asarray(about, float)
    return (np.asarray(v, float) - o) @ np.array([[c, -s], [s, c]]).T + o


def model(polygons: Sequence[np.ndarray], fixed: Sequence[bool], *, density: float = 2400.0,
          young: float = 50e9, poisson: float = 0.3, gravity: float = 9.81,
          **params) -> DdaModel:
    """A DdaModel of the given CCW polygons, one material, Params overridden by keyword."""
    n = len(polygons)
    return DdaModel([ccw(np.asarray(v, float)) for v in polygons], list(fixed),
                    np.full(n, density), np.full(n, young), np.full(n, poisson),
                    Params(**params), gravity=gravity)


def scene(polygons: Sequence[np.ndarray], fixed: Sequence[bool], *, kinds=None,
          friction: float = 0.6, cohesion: float = 0.0, tensile: float = 0.0,
          probe_spacing: float = 0.5, dda: dict | None = None, gravity: float = 9.81,
          still_level: float = 0.0) -> Scene:
    """A Scene of plain polygons (one concrete material); movable blocks carry probes."""
    kinds = kinds or ["seabed" if f else "armour" for f in fixed]
    blocks = []
    for i, (v, f, k) in enumerate(zip(polygons, fixed, kinds, strict=True)):
        v = ccw(np.asarray(v, float))
        blocks.append(Block(f"b{i}", k, v, bool(f), CONCRETE, signed_area(v), centroid(v)))
    sc = Scenario.model_validate({
        "meta": {"name": "test"}, "wave": {"height_m": 1.0, "depth_m": max(still_level, 2.0)},
        "domain": {"length_m": 100.0},
        "contact": {"friction_coefficient": friction, "cohesion_Pa": cohesion,
                    "tensile_strength_Pa": tensile},
        "dda": dda or {},
    })
    return Scene(
        name="test", scenario=sc, water=Water(1025.0, 1e-3, gravity, still_level),
        wave=Wave("solitary", "boussinesq", 1.0, 2.0, 0.0), domain=(0.0, 100.0),
        blocks=tuple(blocks), joint=Joint(math.atan(friction), cohesion, tensile),
        probes=build_probes(blocks, probe_spacing), gauges=Gauges((), np.zeros(0)),
        bed=np.array([[0.0, 0.0], [100.0, 0.0]]), porous=None, wall=None,
    )


def linear_system(m: DdaModel, h: float, sliding_every: int = 0):
    """Eq. 20 (Shi's Newmark form of Eq. 18 plus the contact springs) on the model's current
    geometry at step h, every contact within range closed and locked, every
    `sliding_every`-th one sliding instead (0: none): the arguments of kernel._solve,
    (kd, gn, gs, ann, ass, asn, bv, be, midx, rhs)."""
    fo, io, _key, _pairs = kernel.detect(m.verts, m.voff, m.cvx, m.fixed, m.rng, m.sin_tol)
    mom = all_moments(m.verts, m.voff)
    edge = m.verts[io[:, C_EDG]]
    bv, be = io[:, C_BV].copy(), io[:, C_BE].copy()
    gn, gs = contact_vectors(fo[:, C_T].copy(), fo[:, C_L].copy(), fo[:, C_NX].copy(),
                             fo[:, C_NY].copy(), fo[:, C_PX].copy(), fo[:, C_PY].copy(), bv,
                             be, np.ascontiguousarray(mom[:, 1:3]), edge[:, 0].copy(),
                             edge[:, 1].copy())
    kd, rhs = block_system(m.verts, m.voff, mom, m.rho, m.emat, m.stress, m.vel, m.acc,
                           m.vertex_loads, m.body_accel, m.mov, 2 / h**2, 2 / h, 0.0)
    n = bv.size
    kn, ks = m.p.penalty, m.p.penalty * m.p.shear_ratio
    slide = np.zeros(n, bool)
    if sliding_every:
        slide[::sliding_every] = True
    ann = np.full(n, kn)
    ass = np.where(slide, 0.0, ks)
    asn = np.where(slide, -m.p.friction * kn, 0.0)
    d0 = fo[:, C_D0].copy()
    contact_rhs(gn, gs, kn * d0, asn * d0, bv, be, m.midx, rhs)
    return kd, gn, gs, ann, ass, asn, bv, be, m.midx, rhs
