"""Replay: drive a fresh DDA unit from the pressure stream recorded in a run log, so a new
armour shape, cohesion or friction can be judged without running the fluid again.

Valid for one-way runs, where the recorded pressure did not depend on the structure's motion.
The recorded fluid is played back by `PlaybackFluid`, a unit that returns, for window k, the
pressure that drove the DDA in the recording (window k's own in serial and implicit coupling,
window k-1's in Jacobi), so the replay goes through the same runner, guards and logger."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from orchestrator.cli import UserError
from orchestrator.readback import RunData
from services.protocol.unit import ETA, POSE, PRESSURE, VELOCITY, Port, Ports
from services.scene.model import Scene


class PlaybackFluid:
    """A fluid unit that plays a recording back window by window."""

    model_name = "playback"

    def __init__(self, run: RunData) -> None:
        self.run = run
        self.src = [int(w.get("pressure_from_window", w["window"])) for w in run.windows]
        self.k = 0

    def setup(self, scene: Scene) -> Ports:
        n, g = self.run.pressure.shape[1], self.run.eta.shape[1]
        return Ports(
            inputs=(Port(POSE, (scene.n_blocks, 3), "m,m,rad"),),
            outputs=(Port(PRESSURE, (n,), "Pa"), Port(ETA, (g,), "m"),
                     Port(VELOCITY, (g, 2), "m/s")),
            info={"model": "playback", "source": str(self.run.path)},
        )

    def step(self, t: float, dt: float, inputs: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        k = self.k
        self.k += 1
        return {PRESSURE: self.run.pressure[self.src[k]], ETA: self.run.eta[k],
                VELOCITY: self.run.velocity[k]}

    def save(self) -> bytes:
        return int(self.k).to_bytes(8, "little")

    def restore(self, state: bytes) -> None:
        self.k = int.from_bytes(state, "little")

    def close(self) -> None:
        pass


def check_probe_layout(run: RunData, scene: Scene, tol: float = 1e-9) -> None:
    """Refuse a scene whose probes are not the recording's (count, block, position)."""
    rec = run.scene["probes"]
    pts = np.asarray(rec["points"], float).reshape(-1, 2)
    blk = np.asarray(rec["block"], int)
    pr = scene.probes
    if pts.shape[0] != pr.count:
        raise UserError(
            f"the probe layout differs from the recording: {pts.shape[0]} probes recorded, "
            f"{pr.count} in the new scene; the recorded pressures cannot be applied "
            "(keep the loaded blocks' geometry and probes.spacing_m, or rerun the fluid)")
    bad = np.flatnonzero((np.abs(pts - pr.points).max(axis=1) > tol) | (blk != pr.block))
    if bad.size:
        i = int(bad[0])
        name = scene.blocks[int(pr.block[i])].name
        raise UserError(
            f"the probe layout differs from the recording at {bad.size} of {pr.count} probes "
            f"(first: probe {i} on {name}, recorded at ({pts[i, 0]:.3f}, {pts[i, 1]:.3f}) m, "
            f"now at ({pr.points[i, 0]:.3f}, {pr.points[i, 1]:.3f}) m); the recorded "
            "pressures cannot be applied (rerun the fluid)")
    if len(run.scene["blocks"]) != scene.n_blocks:
        raise UserError(
            f"the recording has {len(run.scene['blocks'])} blocks, the new scene "
            f"{scene.n_blocks}; poses cannot be compared")


def replay_overrides(run: RunData) -> list[str]:
    """Coupling settings of a replay: serial one-way over the recorded windows."""
    dt = run.scene["window_s"]
    return ['coupling.scheme="serial"', 'coupling.mode="one-way"',
            f"coupling.duration_s={run.n_windows * dt!r}"]
