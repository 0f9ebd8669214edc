"""MCAP encoding of a run: every exchanged signal of every window as JSON with JSON-Schema
channels, in a zstd-compressed, indexed MCAP file with chunk and data-section CRCs (readback
checks them), and the blocks as Foxglove SceneUpdate line loops (x -> x, y -> z, so
Foxglove's 3D panel shows the section upright). The message builders here are the one
definition of each message: the encoder writes them, the run collector
(observers/collect.py) keeps them in memory.

LogFile is the file under the encoder: written as PATH.partial and renamed to PATH when
finished, with space for the end of the log held in reserve, so a full disk still leaves a
finished log of every accepted window (LogFull is raised at the next window).
"""

from __future__ import annotations

import errno
import json
import math
import os
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

import numpy as np
from mcap.writer import CompressionType, Writer

from orchestrator.observers.base import RunInfo, RunStatus
from orchestrator.observers.schemas import CHANNELS
from orchestrator.record import WindowRecord

_dumps = json.JSONEncoder(separators=(",", ":"), check_circular=False, allow_nan=False).encode
RESERVE_MAX = 16 * 1024 * 1024  # space held back for the end of the log, at most
RESERVE_MIN = 2 * 1024 * 1024  # ... and at least (a chunk is 1 MiB before compression)
_FULL = (errno.ENOSPC, errno.EDQUOT, errno.EFBIG)


class LogFull(OSError):
    """The disk holding the log is full: the log was finished with the accepted windows."""


def partial_path(path: Path) -> Path:
    """Where the log is written until it is finished."""
    return path.with_name(path.name + ".partial")


def finite(obj: Any) -> Any:
    """`obj` with every non-finite float replaced by None (JSON has no NaN or Inf)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: finite(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [finite(v) for v in obj]
    return obj


class LogFile:
    """The log's file, written unbuffered at PATH.partial, with a reserve of disk space.

    At open a reserve file (PATH.reserve: an eighth of the free space, at least RESERVE_MIN or
    half the free space, at most RESERVE_MAX) is allocated. A write that fails for a full disk
    is undone (the file is cut back to where that write began, so it stays a valid prefix), the
    reserve is deleted and the write retried; `on_full` is called once. `close()` renames the
    finished log to PATH."""

    def __init__(self, path: Path, on_full: Callable[[], None] | None = None) -> None:
        self.path = Path(path)
        self.partial = partial_path(self.path)
        self.reserve = self.path.with_name(self.path.name + ".reserve")
        self.on_full = on_full
        self.full = False
        self._fd = os.open(self.partial, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        self._pos = 0
        self._reserve_space()

    def _reserve_space(self) -> None:
        try:
            free = shutil.disk_usage(self.partial.parent).free
            size = int(min(RESERVE_MAX, max(free // 8, min(free // 2, RESERVE_MIN))))
            if size <= 0:
                return
            fd = os.open(self.reserve, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
            try:
                os.posix_fallocate(fd, 0, size)
            finally:
                os.close(fd)
        except (OSError, AttributeError):
            self.reserve.unlink(missing_ok=True)  # no reserve: a full disk cuts the log

    def _release(self) -> bool:
        if not self.reserve.exists():
            return False
        self.reserve.unlink()
        return True

    def write(self, data: bytes | memoryview) -> int:
        view = memoryview(data)
        start = self._pos
        while True:
            try:
                done = 0
                while done < len(view):
                    done += os.write(self._fd, view[done:])
                self._pos = start + len(view)
                return len(view)
            except OSError as exc:
                if exc.errno not in _FULL:
                    raise
                os.ftruncate(self._fd, start)  # a valid prefix again
                os.lseek(self._fd, start, os.SEEK_SET)
                first = not self.full
                self.full = True
                if first and self.on_full is not None:
                    self.on_full()
                if not self._release():
                    raise LogFull(exc.errno, f"disk full writing {self.path}") from None

    def tell(self) -> int:
        return self._pos

    def flush(self) -> None:
        pass

    def close(self, keep_partial: bool = False) -> None:
        """Finish: fsync, drop the reserve, rename PATH.partial to PATH (unless the log could
        not be finished: then PATH.partial stays for `cosim inspect --recover`)."""
        if self._fd < 0:
            return
        try:
            try:
                os.fsync(self._fd)
            except OSError:
                pass
        finally:
            os.close(self._fd)
            self._fd = -1
            self.reserve.unlink(missing_ok=True)
        if not keep_partial:
            os.replace(self.partial, self.path)

    def discard(self) -> None:
        """The run never started: remove what this object wrote."""
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1
        self.reserve.unlink(missing_ok=True)
        self.partial.unlink(missing_ok=True)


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
        self._w = Writer(f, compression=CompressionType.ZSTD, enable_data_crcs=True)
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
        msg = finite(msg)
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
        if rec.contacts is not None:
            self._emit("/dda/contacts", t, contacts_message(k, t, rec.contacts))
        if rec.overtopping is not None:
            q, v = (float(x) for x in rec.overtopping)
            self._emit("/fluid/overtopping", t, {"window": k, "t": t, "discharge_m3_s_per_m": q,
                                                 "volume_m3_per_m": v})
        if k % self.blocks_every == 0:
            self._emit("/dda/blocks", t, self._blocks_json(t, rec.pose))
        self._emit("/coupling/window", t, finite(window_message(rec)))
        self._last_t = t

    def finish(self, status: dict) -> None:
        self._emit("/run/status", self._last_t, finite(status))
        self._w.finish()


def contacts_message(k: int, t: float, c: dict[str, np.ndarray]) -> dict:
    """The /dda/contacts message of window k: every contact point, and the bonds if any."""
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
    return msg


def window_message(rec: WindowRecord) -> dict:
    """The /coupling/window message of a window (non-finite floats as they are)."""
    w = rec.wall
    return {
        "window": rec.index, "t": rec.t_end, "t_start": rec.t, "dt": rec.dt,
        "iterations": rec.iterations, "residual_pose": rec.residual_pose,
        "residual_pressure": rec.residual_pressure, "converged": rec.converged,
        "pressure_from_window": rec.pressure_from,
        "wall_s": {"fluid": w.get("fluid", 0.0), "dda": w.get("dda", 0.0),
                   "save_restore": w.get("save_restore", 0.0),
                   "orchestrator": w.get("orchestrator", 0.0)}}


def status_message(status: RunStatus) -> dict:
    return {"status": status.status, "windows": status.windows, "message": status.message,
            "unit": status.unit, "signal": status.signal, "window": status.window,
            "wall_s": status.wall_s}
