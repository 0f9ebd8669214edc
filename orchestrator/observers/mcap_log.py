"""MCAP logger: every exchanged signal of every window, as JSON with JSON-Schema channels, in
a zstd-compressed, indexed MCAP file. The blocks are also written as Foxglove SceneUpdate line
loops (x -> x, y -> z, so Foxglove's 3D panel shows the section upright).

The file is finished by `finish()`, which the runner calls however the run ends; a window is
written only once it is accepted, so the file holds exactly the completed windows.

By default the encoding and writing run in a child process (`mcap_writer`), fed with packed
window records through a pipe: the orchestrator's cost per window is a pickle and, now and
then, a pipe write; JSON encoding and zstd run at idle priority on another core. Frames are
handed over in batches (64 KiB or 0.25 s) without waiting for the writer (up to 64 MiB queued);
`finish()` hands over the rest and waits. The child ignores Ctrl-C and, should the
orchestrator be killed outright (SIGKILL) without calling `finish()`, finishes the file on its
own at end of input, holding the windows it had been handed.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import IO

import numpy as np
from mcap.writer import CompressionType, Writer

from orchestrator.observers.base import RunInfo, RunStatus
from orchestrator.observers.schemas import CHANNELS
from orchestrator.record import WindowRecord

_dumps = json.JSONEncoder(separators=(",", ":"), check_circular=False, allow_nan=False).encode


def ns(t: float) -> int:
    return round(t * 1e9)


def placed(vertices: np.ndarray, centroid: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """Block vertices moved by a pose (dx, dy, rotation about the initial centroid)."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    d = vertices - centroid
    return np.column_stack([c * d[:, 0] - s * d[:, 1], s * d[:, 0] + c * d[:, 1]]) + (
        centroid + pose[:2]
    )


_COLORS = {"seabed": (0.45, 0.4, 0.3), "beach": (0.8, 0.7, 0.5), "mound": (0.5, 0.45, 0.4),
           "caisson": (0.7, 0.7, 0.75), "armour": (0.9, 0.6, 0.2)}
_IDENTITY = {"position": {"x": 0.0, "y": 0.0, "z": 0.0},
             "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}


def _entity(t: float, eid: str, pts: np.ndarray, color: tuple[float, float, float],
            loop: bool = True, thickness: float = 0.1) -> dict:
    tn = ns(t)
    r, g, b = color
    line = {"type": 1 if loop else 0, "pose": _IDENTITY, "thickness": thickness,
            "scale_invariant": False,
            "points": [{"x": x, "y": 0.0, "z": y} for x, y in pts.tolist()],
            "color": {"r": r, "g": g, "b": b, "a": 1.0}, "colors": [], "indices": []}
    return {"timestamp": {"sec": tn // 10**9, "nsec": tn % 10**9}, "frame_id": "world",
            "id": eid, "lifetime": {"sec": 0, "nsec": 0}, "frame_locked": False,
            "metadata": [], "arrows": [], "cubes": [], "spheres": [], "cylinders": [],
            "lines": [line], "triangles": [], "texts": [], "models": []}


def scene_message(info: RunInfo) -> dict:
    sc = info.scene
    pr = sc.probes
    w = sc.wall
    return {
        "name": sc.name, "scenario_toml": info.scenario_text, "n_windows": info.n_windows,
        "window_s": info.window_s, "scheme": info.scheme, "mode": info.mode,
        "units": info.units, "still_level": sc.water.still_level,
        "blocks": [{"name": b.name, "kind": b.kind, "fixed": b.fixed, "mass": b.mass,
                    "centroid": b.centroid.tolist(), "vertices": b.vertices.tolist()}
                   for b in sc.blocks],
        "probes": {"points": pr.points.tolist(), "normals": pr.normals.tolist(),
                   "block": pr.block.tolist(), "edge": pr.edge.tolist(),
                   "length": pr.length.tolist()},
        "gauges": {"names": list(sc.gauges.names), "x": sc.gauges.x.tolist()},
        "wall": None if w is None else {"block": w.block, "x": w.x, "y_base": w.y_base,
                                        "y_top": w.y_top, "width": w.width},
        "bed": sc.bed.tolist(),
    }


class McapEncoder:
    """Turns run info and window records into JSON messages in an MCAP writer."""

    def __init__(self, f: IO[bytes], blocks_every: int = 1) -> None:
        self.blocks_every = max(1, blocks_every)
        self._w = Writer(f, compression=CompressionType.ZSTD)
        self._w.start(profile="", library="breakwater-cosim")
        self._chan: dict[str, int] = {}
        self._seq = 0
        self._last_t = 0.0
        ids: dict[str, int] = {}
        for topic, (name, schema) in CHANNELS.items():
            if name not in ids:
                ids[name] = self._w.register_schema(name=name, encoding="jsonschema",
                                                    data=json.dumps(schema).encode())
            self._chan[topic] = self._w.register_channel(topic=topic, message_encoding="json",
                                                         schema_id=ids[name])

    def _emit(self, topic: str, t: float, payload: dict | str) -> None:
        tn = ns(t)
        text = payload if isinstance(payload, str) else _dumps(payload)
        self._w.add_message(self._chan[topic], log_time=tn, publish_time=tn,
                            data=text.encode(), sequence=self._seq)
        self._seq += 1

    def scene(self, msg: dict) -> None:
        """The /scene message (see scene_message) and the fixed geometry for Foxglove."""
        self._emit("/scene", 0.0, msg)
        self._blocks = [(i, np.asarray(b["vertices"], float), np.asarray(b["centroid"], float),
                         _COLORS.get(b["kind"], (0.5, 0.5, 0.5)), b["name"])
                        for i, b in enumerate(msg["blocks"]) if not b["fixed"]]
        fixed = [_entity(0.0, b["name"], np.asarray(b["vertices"], float),
                         _COLORS.get(b["kind"], (0.5, 0.5, 0.5)))
                 for b in msg["blocks"] if b["fixed"]]
        xs = [p[0] for p in msg["bed"]]
        lvl = msg["still_level"]
        fixed.append(_entity(0.0, "still-water", np.array([[min(xs), lvl], [max(xs), lvl]]),
                             (0.2, 0.4, 0.9), loop=False, thickness=0.05))
        self._emit("/scene/geometry", 0.0, {"deletions": [], "entities": fixed})

    def _blocks_json(self, t: float, pose: np.ndarray) -> str:
        """The movable blocks' SceneUpdate as JSON text, from per-block templates (the same
        text _entity + json would give, several times faster: only the points change)."""
        tn = ns(t)
        stamp = _dumps({"sec": tn // 10**9, "nsec": tn % 10**9})
        if not hasattr(self, "_templates"):
            self._templates = []
            for _i, v, _cen, color, name in self._blocks:
                ent = _entity(0.0, name, v, color)
                ent["lines"][0]["points"] = "@POINTS@"
                ent["timestamp"] = "@STAMP@"
                head, rest = _dumps(ent).split('"@STAMP@"')
                mid, tail = rest.split('"@POINTS@"')
                self._templates.append((head, mid, tail))
        parts = []
        for (i, v, cen, _color, _name), (head, mid, tail) in zip(
                self._blocks, self._templates, strict=True):
            pts = placed(v, cen, pose[i]).tolist()
            pj = ",".join([f'{{"x":{x!r},"y":0.0,"z":{y!r}}}' for x, y in pts])
            parts.append(f"{head}{stamp}{mid}[{pj}]{tail}")
        return '{"deletions":[],"entities":[' + ",".join(parts) + "]}"

    def window(self, rec: WindowRecord) -> None:
        t = rec.t_end
        k = rec.index
        self._emit("/fluid/pressure", t, {"window": k, "t": t,
                                          "pressure": rec.pressure.tolist()})
        self._emit("/fluid/eta", t, {"window": k, "t": t, "eta": rec.eta.tolist(),
                                     "velocity": rec.velocity.tolist()})
        self._emit("/dda/pose", t, {"window": k, "t": t, "pose": rec.pose.tolist()})
        c = rec.contacts
        if c is not None:
            msg = {
                "window": k, "t": t, "points": np.asarray(c["points"]).tolist(),
                "blocks": np.asarray(c["blocks"]).astype(int).tolist(),
                "normal_force": np.asarray(c["normal_force"]).tolist(),
                "shear_force": np.asarray(c["shear_force"]).tolist(),
                "state": np.asarray(c["state"]).astype(int).tolist()}
            if "bond" in c:
                msg["bond"] = np.asarray(c["bond"]).astype(int).tolist()
                msg["bonds"] = {
                    "blocks": np.asarray(c["bond_blocks"]).astype(int).tolist(),
                    "length": np.asarray(c["bond_length"]).tolist(),
                    "made_t": np.asarray(c["bond_made_t"]).tolist(),
                    "failed_t": np.asarray(c["bond_failed_t"]).tolist(),
                    "mode": np.asarray(c["bond_mode"]).astype(int).tolist()}
            self._emit("/dda/contacts", t, msg)
        if k % self.blocks_every == 0:
            self._emit("/dda/blocks", t, self._blocks_json(t, rec.pose))
        w = rec.wall
        self._emit("/coupling/window", t, {
            "window": k, "t": t, "t_start": rec.t, "dt": rec.dt,
            "iterations": rec.iterations, "residual_pose": rec.residual_pose,
            "residual_pressure": rec.residual_pressure, "converged": rec.converged,
            "pressure_from_window": rec.pressure_from,
            "wall_s": {"fluid": w.get("fluid", 0.0), "dda": w.get("dda", 0.0),
                       "save_restore": w.get("save_restore", 0.0),
                       "orchestrator": w.get("orchestrator", 0.0)}})
        self._last_t = t

    def finish(self, status: dict) -> None:
        self._emit("/run/status", self._last_t, status)
        self._w.finish()


def status_message(status: RunStatus) -> dict:
    return {"status": status.status, "windows": status.windows, "message": status.message,
            "unit": status.unit, "signal": status.signal, "window": status.window,
            "wall_s": status.wall_s}


class McapLogger:
    """Observer writing run.mcap, in a child process unless `background` is False;
    `blocks_every` thins the Foxglove block stream."""

    def __init__(self, path: str | Path, blocks_every: int = 1, background: bool = True) -> None:
        self.path = Path(path)
        self.blocks_every = max(1, blocks_every)
        self.background = background
        self._enc: McapEncoder | None = None
        self._f: IO[bytes] | None = None
        self._child = None
        if background:  # start the writer now: it imports while the units set up
            from orchestrator.observers.mcap_writer import WriterProcess

            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._child = WriterProcess(self.path, self.blocks_every)

    def start(self, info: RunInfo) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        msg = scene_message(info)
        if self._child is not None:
            self._child.wait_ready()
            self._child.send(("scene", msg))
            return
        self._f = open(self.path, "wb")
        self._enc = McapEncoder(self._f, self.blocks_every)
        self._enc.scene(msg)

    def window(self, rec: WindowRecord) -> None:
        if self._child is not None:
            from orchestrator.observers.mcap_writer import pack_record

            self._child.send(("window", pack_record(rec)))
        elif self._enc is not None:
            self._enc.window(rec)

    def abort(self) -> None:
        """The run never started: stop the writer and remove its file."""
        if self._child is not None:
            child, self._child = self._child, None
            child.abort()
            self.path.unlink(missing_ok=True)

    def finish(self, status: RunStatus) -> None:
        if self._child is not None:
            child, self._child = self._child, None
            child.finish(status_message(status))
            return
        if self._enc is None:
            return
        try:
            self._enc.finish(status_message(status))
        finally:
            assert self._f is not None
            self._f.close()
            self._enc = None
