"""DdaUnit: the DDA solid behind the Unit contract (DESIGN.md; paper section 2.2).

Input `pressure` (n_probes,) Pa at the scene's probe points, turned into vertex forces by
Eq. 22-23 on the current geometry at every sub-step; output `pose` (n_blocks, 3): centroid
displacement dx, dy from the start and accumulated rotation, for all scene blocks (fixed
blocks stay zero). No transport code here: the unit runs in-process, in an FMU or behind
a socket alike.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from services.dda.loads import ProbeLoad, hydrostatic_pressure
from services.dda.solver import DdaModel, Params, StepFailed
from services.protocol.state import StateError, check_array, pack_state, unpack_state
from services.protocol.unit import POSE, PRESSURE, Port, Ports, UnitError
from services.scene.model import Scene
from services.scene.settings_dda import penalty_warning

GROUND_KINDS = ("seabed", "beach", "mound")


def params_from_scene(scene: Scene) -> Params:
    """Solver parameters from scene.scenario.dda and the joint (Mohr-Coulomb, tension, bonds)."""
    s = scene.scenario.dda
    c = scene.scenario.contact
    j = scene.joint
    return Params(
        penalty=s.penalty_N_per_m, shear_ratio=s.shear_penalty_ratio,
        friction=float(np.tan(j.friction_angle)), cohesion=j.cohesion, tensile=j.tensile_strength,
        dt_max=s.time_step_s, dt_min=s.min_time_step_s, max_disp_ratio=s.max_displacement_ratio,
        max_iterations=s.open_close_max_iterations, range_ratio=s.contact_range_ratio,
        tol_ratio=s.open_close_tolerance_ratio, angle_tol_deg=s.angle_tolerance_deg,
        growth=s.step_growth, velocity_ratio=s.velocity_ratio, plane=s.plane,
        max_penetration_ratio=s.max_penetration_ratio,
        restitution=s.contact_restitution, bond_distance=c.bond_distance_m,
        bond_min_length=c.bond_point_length_m,
    )


def bondable_pairs(scene: Scene) -> np.ndarray:
    """(n_blocks, n_blocks) which block pairs a bond may join (contact.bonded_joints):
    'armour' every armour unit with another unit or the ground (seabed, beach, mound),
    'all' every pair, or the listed 'blockA/blockB' pairs."""
    blocks = scene.blocks
    n = len(blocks)
    mode = scene.scenario.contact.bonded_joints
    if mode == "all":
        out = np.ones((n, n), bool)
    elif mode == "armour":
        arm = np.array([b.kind == "armour" for b in blocks])
        ground = np.array([b.kind in GROUND_KINDS for b in blocks])
        out = arm[:, None] & (arm | ground)[None, :]
        out |= out.T
    else:
        index = {b.name: i for i, b in enumerate(blocks)}
        out = np.zeros((n, n), bool)
        for pair in mode:
            a, b = (index[x] for x in pair.split("/"))
            out[a, b] = out[b, a] = True
    np.fill_diagonal(out, False)
    return out


def model_from_scene(scene: Scene) -> DdaModel:
    """A DdaModel of all scene blocks (fixed ones carry no unknowns)."""
    b = scene.blocks
    return DdaModel(
        [blk.vertices for blk in b], [blk.fixed for blk in b],
        np.array([blk.material.density for blk in b]),
        np.array([blk.material.young_modulus for blk in b]),
        np.array([blk.material.poisson_ratio for blk in b]),
        params_from_scene(scene), gravity=scene.water.gravity, bondable=bondable_pairs(scene),
        names=[blk.name for blk in b],
    )


class DdaUnit:
    """Discontinuous Deformation Analysis of the scene's blocks (Unit contract)."""

    def __init__(self) -> None:
        self.scene: Scene | None = None
        self.model: DdaModel | None = None
        self.load: ProbeLoad | None = None
        self.pressure = np.zeros(0)

    def setup(self, scene: Scene) -> Ports:
        self.scene = scene
        self.model = model_from_scene(scene)
        self.load = ProbeLoad(scene.probes, self.model.voff)
        self.model.set_probes(self.load.i0, self.load.i1, self.load.t, self.load.length)
        self.pressure = np.zeros(scene.probes.count)
        self._settle(scene)
        return Ports(
            inputs=(Port(PRESSURE, (scene.probes.count,), "Pa",
                         "gauge pressure at the probe points (Eq. 22-23)"),),
            outputs=(Port(POSE, (scene.n_blocks, 3), "m, m, rad",
                          "centroid displacement and rotation of every block"),),
            info=self._info(scene),
        )

    def _settle(self, scene: Scene) -> None:
        """Rest before the wave: a static relaxation (dda.settle_s) under gravity and the
        still water's hydrostatic pressure on the probes, before the first coupling window,
        so the run starts with every block at rest on its contact springs (the settlement
        stays in the pose; the clock does not move)."""
        s = scene.scenario.dda
        m = self._need()
        if s.settle_s <= 0:
            return
        w = scene.water
        m.pressure = hydrostatic_pressure(self.probe_points(), w.still_level, w.density,
                                          w.gravity)
        try:
            m.settle(s.settle_s, s.settle_step_s)
        except StepFailed as exc:
            raise UnitError("dda", f"settling (dda.settle_s): {self._explain(exc)}") from None
        m.pressure = np.zeros(scene.probes.count)

    def _explain(self, exc: StepFailed) -> str:
        """The failure, with the penalty advice when a contact gave way."""
        warn = self._info(self.scene)["warnings"] if self.scene else ""
        if exc.blocks[0] >= 0 and warn:
            return f"{exc}; {warn}"
        return str(exc)

    @staticmethod
    def _info(scene: Scene) -> dict[str, str]:
        info = {"model": "dda", "method": "Shi (1992) DDA, open-close, penalty contacts",
                "warnings": penalty_warning(scene.scenario.dda.penalty_N_per_m, scene.blocks,
                                            scene.water.gravity) or ""}
        return info

    def _need(self) -> DdaModel:
        if self.model is None:
            raise UnitError("dda", "setup() must be called first")
        return self.model

    def step(self, t: float, dt: float, inputs: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        m = self._need()
        assert self.load is not None
        if PRESSURE in inputs:
            p = np.asarray(inputs[PRESSURE], float).reshape(-1)
            if p.size != self.load.t.size:
                raise UnitError("dda", f"pressure has {p.size} values; expected {self.load.t.size}")
            if not np.all(np.isfinite(p)):
                raise UnitError("dda", f"pressure has {np.count_nonzero(~np.isfinite(p))} "
                                "non-finite values")
            self.pressure = p.copy()
        m.pressure = self.pressure
        m.t = float(t)
        try:
            m.advance(float(dt))
        except StepFailed as exc:
            raise UnitError("dda", self._explain(exc)) from None
        return {POSE: m.pose()}

    def contact_state(self) -> dict[str, np.ndarray]:
        return self._need().contact_state()

    def vertices(self) -> list[np.ndarray]:
        return self._need().vertices()

    def probe_points(self) -> np.ndarray:
        """Current positions of the probe points (they move with their blocks)."""
        m = self._need()
        assert self.load is not None
        v0, v1 = m.verts[self.load.i0], m.verts[self.load.i1]
        return v0 + self.load.t[:, None] * (v1 - v0)

    def save(self) -> bytes:
        """The unit's whole state as data (services.protocol.state: msgpack of arrays and
        scalars, never a pickle), for rollback in-process, in an FMU or over the wire: the
        blocks, the contact history (state, slip, shear stretch, bond per block pair and
        contact point) and the bonds made with their failures."""
        return pack_state("dda", {"model": self._need().save(), "pressure": self.pressure})

    def restore(self, state: bytes) -> None:
        """Take over a state from `save()`; bytes that are not one of this unit's states
        (another scene, another unit, damaged or crafted) raise UnitError and change nothing."""
        m = self._need()
        try:
            d = unpack_state(state, "dda")
            if set(d) != {"model", "pressure"}:
                raise StateError("expected the keys model, pressure")
            pressure = check_array(d["pressure"], "pressure", np.float64, self.pressure.shape)
            m.restore(d["model"])
        except StateError as exc:
            raise UnitError("dda", f"restore: {exc}") from None
        self.pressure = pressure

    def close(self) -> None:
        self.model = None
        self.load = None
