"""Pressure on buried faces (unit bottoms, closed clearances, the caisson base) from their
clearance's two openings (services/fluid/models/openfoam/sampling.py), checked without
OpenFOAM on the paper scene's own probes. References: hydrostatics (a still pool loads a
submerged block with exactly rho g (d - y) on every face, buoyancy included) and the linear
head loss of steady flow through a uniform clearance (Darcy/Poiseuille: head linear in
distance along the gap)."""

from __future__ import annotations

import numpy as np
import pytest

from services.fluid.models.openfoam.sampling import perimeter_openings, piezometric_fill
from services.scene import load_scene

RHO, G = 1025.0, 9.81
PAPER = "scenarios/paper-caisson.toml"


def _top_only(scene) -> np.ndarray:
    """Only the probes of upward-facing edges are sampled (every unit buried up to its top,
    the caisson with its base buried)."""
    return scene.probes.normals[:, 1] > 0.3


def test_buried_faces_carry_exact_hydrostatics_in_a_still_pool() -> None:
    """Every probe of every loaded block gets rho g (d - y) when only the upward faces are
    sampled, whatever its depth below the openings: the units keep their buoyancy."""
    scene = load_scene(PAPER)
    pr = scene.probes
    sampled = _top_only(scene)
    pair, w = perimeter_openings(pr, sampled, scene.blocks)
    assert np.all(pair[~sampled, 0] >= 0) and np.all(pair[sampled, 0] == -1)
    still = scene.water.still_level
    p_exact = RHO * G * (still - pr.points[:, 1])
    p = np.where(sampled, p_exact, 0.0)
    got = piezometric_fill(p, np.full(pr.count, RHO), pr.points[:, 1], pair, w, G)
    assert np.abs(got - p_exact).max() < 1e-9 * p_exact.max()


def test_openings_are_the_own_blocks_nearest_sampled_probes_along_the_perimeter() -> None:
    """A buried probe's openings belong to its own block, one on each side along the
    perimeter, and the weight is the perimeter distance to the first over the distance
    between them: half-way round gets the mean head of the two."""
    scene = load_scene(PAPER)
    pr = scene.probes
    sampled = _top_only(scene)
    pair, w = perimeter_openings(pr, sampled, scene.blocks)
    buried = np.flatnonzero(pair[:, 0] >= 0)
    assert np.all(pr.block[pair[buried, 0]] == pr.block[buried])
    assert np.all(pr.block[pair[buried, 1]] == pr.block[buried])
    assert np.all((w[buried] >= 0) & (w[buried] <= 1))
    # a unit's bottom mid-point lies half-way between the two corners of its top
    u = scene.block_index("unit1")
    mine = np.flatnonzero((pr.block == u) & (pr.normals[:, 1] < -0.9))
    mid = mine[np.argmin(np.abs(pr.t[mine] - 0.5))]
    assert w[mid] == pytest.approx(0.5, abs=1e-9)
    head = np.zeros(pr.count)
    a, b = pair[mid]
    head[a], head[b] = 3000.0, 1000.0          # piezometric pressure at the two openings
    y = pr.points[:, 1]
    p = head - RHO * G * y
    got = piezometric_fill(p, np.full(pr.count, RHO), y, pair, w, G)
    assert got[mid] + RHO * G * y[mid] == pytest.approx(2000.0, abs=1e-6)


def test_an_enclosed_block_has_no_openings() -> None:
    """A block none of whose probes is sampled gets no opening pair (the sampler falls back
    to the nearest wetted face for it)."""
    scene = load_scene(PAPER)
    pr = scene.probes
    sampled = _top_only(scene) & (pr.block != scene.block_index("unit3"))
    pair, _ = perimeter_openings(pr, sampled, scene.blocks)
    assert np.all(pair[pr.block == scene.block_index("unit3"), 0] == -1)
