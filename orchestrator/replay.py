"""Replay: drive a fresh DDA unit from the pressure stream recorded in a run log, so a new
armour shape, cohesion or friction can be judged without running the fluid again.

Valid for one-way runs, where the recorded pressure did not depend on the structure's motion.
The recorded fluid is played back by `PlaybackFluid`, a unit that returns, for window k, the
pressure that drove the DDA in the recording (window k's own in serial and implicit coupling,
window k-1's in Jacobi), so the replay goes through the same runner, guards and logger.
Blocks whose probes changed (a new armour shape) are replayable when the recording shows them
in still water throughout (probe_map): they get still water in the replay too."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from orchestrator.cli import UserError
from orchestrator.readback import RunData
from services.protocol.unit import ETA, POSE, PRESSURE, VELOCITY, Port, Ports
from services.scene.model import Scene


@dataclass
class ProbeMap:
    """Recorded pressures -> the new scene's probes: matched probes take the recorded value,
    the others (blocks whose shape changed) the still-water pressure."""

    still: np.ndarray  # (n_new,) still-water gauge pressure at the new probes
    new_idx: np.ndarray  # new probes that take a recorded value ...
    old_idx: np.ndarray  # ... from these recorded probes
    changed: tuple[str, ...] = ()  # blocks whose probes are new

    def apply(self, p_recorded: np.ndarray) -> np.ndarray:
        out = self.still.copy()
        out[self.new_idx] = p_recorded[self.old_idx]
        return out


def _still_water(points: np.ndarray, rho_g: float, level: float) -> np.ndarray:
    return rho_g * np.clip(level - points[:, 1], 0.0, None)


def probe_map(run: RunData, scene: Scene, tol: float = 1e-9) -> ProbeMap:
    """Match the new scene's probes to the recording's, block by block (by name).

    A block whose probes are not the recorded ones (a new armour shape, another size, other
    probe spacing) can only be replayed if the recording shows still water on every probe it
    loses, in every window: then the new probes get still water too. Otherwise the recorded
    pressures do not describe the new scene and the replay is refused."""
    import tomllib

    rec = run.scene["probes"]
    pts = np.asarray(rec["points"], float).reshape(-1, 2)
    blk = np.asarray(rec["block"], int)
    old_names = [b["name"] for b in run.scene["blocks"]]
    pr = scene.probes
    new_names = [b.name for b in scene.blocks]
    new_idx: list[np.ndarray] = []
    old_idx: list[np.ndarray] = []
    changed: list[str] = []
    matched_old = np.zeros(pts.shape[0], dtype=bool)
    for bi, name in enumerate(new_names):
        mine = np.flatnonzero(pr.block == bi)
        if mine.size == 0:
            continue
        theirs = (np.flatnonzero(blk == old_names.index(name)) if name in old_names
                  else np.zeros(0, int))
        if theirs.size == mine.size and np.abs(pts[theirs] - pr.points[mine]).max() <= tol:
            new_idx.append(mine)
            old_idx.append(theirs)
            matched_old[theirs] = True
        else:
            changed.append(name)
    still = _still_water(pr.points, scene.water.density * scene.water.gravity,
                         scene.water.still_level)
    pm = ProbeMap(still, np.concatenate(new_idx or [np.zeros(0, int)]),
                  np.concatenate(old_idx or [np.zeros(0, int)]), tuple(changed))
    lost = np.flatnonzero(~matched_old)
    if lost.size == 0:
        return pm
    water = tomllib.loads(run.scene["scenario_toml"]).get("water", {})
    rho_g = water.get("density_kg_m3", 1025.0) * water.get("gravity_m_s2", 9.81)
    level = float(run.scene["still_level"])
    ref = _still_water(pts[lost], rho_g, level)
    dev = np.abs(run.pressure[:, lost] - ref[None, :]) if run.n_windows else np.zeros((0, 0))
    same_water = (abs(level - scene.water.still_level) <= tol and
                  abs(rho_g - scene.water.density * scene.water.gravity) <= 1e-12 * rho_g)
    scale = rho_g * max(level, 1.0)
    if (dev.size and dev.max() > 1e-9 * scale) or not same_water:
        lost_blocks = sorted({old_names[b] for b in blk[lost]})
        if not same_water:
            why = "the still water level or density changed as well"
        else:
            w, j = np.unravel_index(int(np.argmax(dev)), dev.shape)
            why = (f"the recorded pressure there is not still water (up to "
                   f"{dev.max() / 1e3:.3g} kPa from it, at t = {run.t[w]:.3g} s on "
                   f"{old_names[blk[lost[j]]]})")
        raise UserError(
            f"the probe layout differs from the recording on {', '.join(lost_blocks)} and "
            f"{why}: the recorded pressures cannot be applied to the new scene (keep the "
            "geometry and probes.spacing_m of the loaded blocks, or rerun the fluid)")
    return pm


class PlaybackFluid:
    """A fluid unit that plays a recording back window by window."""

    model_name = "playback"

    def __init__(self, run: RunData, mapping: ProbeMap | None = None) -> None:
        self.run = run
        self.map = mapping
        self.src = [int(w.get("pressure_from_window", w["window"])) for w in run.windows]
        self.k = 0

    def setup(self, scene: Scene) -> Ports:
        n, g = scene.probes.count, self.run.eta.shape[1]
        return Ports(
            inputs=(Port(POSE, (scene.n_blocks, 3), "m,m,rad"),),
            outputs=(Port(PRESSURE, (n,), "Pa"), Port(ETA, (g,), "m"),
                     Port(VELOCITY, (g, 2), "m/s")),
            info={"model": "playback", "source": str(self.run.path)},
        )

    def step(self, t: float, dt: float, inputs: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        k = self.k
        self.k += 1
        p = self.run.pressure[self.src[k]]
        if self.map is not None:
            p = self.map.apply(p)
        return {PRESSURE: p, ETA: self.run.eta[k], VELOCITY: self.run.velocity[k]}

    def save(self) -> bytes:
        return int(self.k).to_bytes(8, "little")

    def restore(self, state: bytes) -> None:
        self.k = int.from_bytes(state, "little")

    def close(self) -> None:
        pass


def pose_difference(new: RunData, old: RunData) -> float:
    """Largest |pose difference| over the windows and the blocks both runs have (by name)."""
    n = min(new.n_windows, old.n_windows)
    names_old = [b["name"] for b in old.scene["blocks"]]
    pairs = [(i, names_old.index(b["name"])) for i, b in enumerate(new.scene["blocks"])
             if b["name"] in names_old]
    if not n or not pairs:
        return 0.0
    a = np.array([i for i, _ in pairs])
    b = np.array([j for _, j in pairs])
    return float(np.abs(new.pose[:n, a] - old.pose[:n, b]).max())


def replay_overrides(run: RunData) -> list[str]:
    """Coupling settings of a replay: serial one-way over the recorded windows."""
    dt = run.scene["window_s"]
    return ['coupling.scheme="serial"', 'coupling.mode="one-way"',
            f"coupling.duration_s={run.n_windows * dt!r}"]
