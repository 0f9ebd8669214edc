"""Read a run.mcap back into arrays: the scene, the per-window signals and the run status.
Used by inspect, replay, report and the summary.

The log is read front to back with every checksum checked: each chunk's CRC (the messages),
the data section's CRC and the summary section's CRC (the index at the end). What comes out
is either exactly what the run wrote or an error:
- a log whose end is missing (the writer was killed, the disk filled) is read up to its last
  complete chunk, with a warning saying how many windows it holds;
- a damaged log (a checksum that does not match, a record that does not parse) is one clear
  error naming the damage and how many windows lie before it; `cosim inspect RUN --recover
  OUT` writes a finished copy of those windows (`recover`);
- a file that is not MCAP, or MCAP that is not a cosim run log, is one clear error.
"""

from __future__ import annotations

import json
import sys
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from orchestrator.cli import UserError

WINDOW_TOPICS = ("/fluid/pressure", "/fluid/eta", "/dda/pose", "/coupling/window")
MAGIC = b"\x89MCAP0\r\n"


@dataclass
class RunData:
    path: Path
    scene: dict[str, Any]
    t: np.ndarray  # (n_w,) window end times, s
    pressure: np.ndarray  # (n_w, n_probes)
    eta: np.ndarray  # (n_w, n_gauges)
    velocity: np.ndarray  # (n_w, n_gauges, 2)
    pose: np.ndarray  # (n_w, n_blocks, 3)
    windows: list[dict[str, Any]]  # /coupling/window messages
    contacts: list[dict[str, Any]]
    status: dict[str, Any] | None
    overtopping: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))  # (n_w, 2) q, V
    counts: dict[str, int] = field(default_factory=dict)  # topic -> messages
    span_ns: tuple[int, int] = (0, 0)
    channels: dict[str, str] = field(default_factory=dict)  # topic -> schema name
    problem: str = ""  # why the log is incomplete ("" for a finished, intact log)

    @property
    def n_windows(self) -> int:
        return int(self.t.size)


@dataclass
class Raw:
    """The records of a log up to its end or its first damage."""

    schemas: dict[int, Any] = field(default_factory=dict)
    channels: dict[int, Any] = field(default_factory=dict)
    messages: list[Any] = field(default_factory=list)
    finished: bool = False  # footer and closing magic read, every checksum matched
    truncated: str = ""  # the file ends before its footer
    damaged: str = ""  # a checksum or a record is wrong
    summary_damaged: str = ""  # only the index after the data is wrong


class _Exact:
    """A file whose reads return exactly what was asked or raise EndOfFile (mcap's own stream
    accepts a short read, which turns a cut file into a misleading decoding error)."""

    def __init__(self, f) -> None:
        self.f = f

    def read(self, n: int) -> bytes:
        from mcap.exceptions import EndOfFile

        data = self.f.read(n)
        if len(data) < n:
            raise EndOfFile()
        return data


def _ends_like_mcap(p: Path) -> bool:
    size = p.stat().st_size
    if size < 2 * len(MAGIC) + 29:
        return False
    with open(p, "rb") as f:
        f.seek(size - len(MAGIC))
        return f.read() == MAGIC


def _summary_crc_ok(p: Path, footer) -> bool:
    """The footer's CRC over the summary section and the footer's own first fields."""
    if not footer.summary_crc or not footer.summary_start:
        return True
    size = p.stat().st_size
    footer_start = size - len(MAGIC) - (1 + 8 + 20)
    with open(p, "rb") as f:
        f.seek(footer.summary_start)
        body = f.read(footer_start - footer.summary_start + 1 + 8 + 16)
    return zlib.crc32(body) == footer.summary_crc


def scan(path: str | Path) -> Raw:
    """Every record of the log with its checksums checked; stops at the first problem."""
    from mcap.exceptions import EndOfFile, InvalidMagic
    from mcap.records import Channel, DataEnd, Footer, Message, Schema
    from mcap.stream_reader import StreamReader

    p = Path(path)
    if not p.is_file():
        raise UserError(f"no such run file: {p}")
    raw = Raw()
    size = p.stat().st_size
    with open(p, "rb") as f:
        if f.read(len(MAGIC)) != MAGIC:
            raise UserError(f"{p} is not an MCAP file (it does not start with the MCAP magic)")
        f.seek(0)
        reader = StreamReader(_Exact(f), validate_crcs=True, record_size_limit=size)
        footer = None
        in_summary = False
        try:
            for rec in reader.records:
                if isinstance(rec, Message):
                    if not in_summary:
                        raw.messages.append(rec)
                elif isinstance(rec, Schema):
                    raw.schemas.setdefault(rec.id, rec)
                elif isinstance(rec, Channel):
                    raw.channels.setdefault(rec.id, rec)
                elif isinstance(rec, DataEnd):
                    in_summary = True
                elif isinstance(rec, Footer):
                    footer = rec
        except InvalidMagic:
            if footer is None:
                raw.damaged = "a record is not where the file says it is"
            else:
                raw.summary_damaged = "the closing magic is wrong"
        except EndOfFile:
            if in_summary:
                raw.summary_damaged = "the index after the data is cut or damaged"
            elif _ends_like_mcap(p):
                raw.damaged = "a record's length does not match the file"
            else:
                raw.truncated = "the file ends before its footer (the writer stopped early)"
        except Exception as exc:  # CRC mismatch, zstd, record parsing: the data are damaged
            what = f"{type(exc).__name__}: {exc}"
            if in_summary:
                raw.summary_damaged = what
            else:
                raw.damaged = what
        else:
            raw.finished = footer is not None
    if footer is not None and not raw.summary_damaged and not _summary_crc_ok(p, footer):
        raw.summary_damaged = "the summary section's CRC does not match"
    if raw.finished and raw.summary_damaged:
        raw.finished = False
    return raw


def _complete_windows(per: dict[str, list[dict]]) -> int:
    """Windows whose every per-window message is present (a cut log may end mid-window)."""
    n = min(len(per.get(t, [])) for t in WINDOW_TOPICS)
    if per.get("/dda/contacts"):
        n = min(n, len(per["/dda/contacts"]))
    return n


def _decode(raw: Raw, p: Path) -> tuple[dict[str, list[dict]], dict[str, int], list[int]]:
    per: dict[str, list[dict]] = {}
    counts: dict[str, int] = {}
    times: list[int] = []
    for m in raw.messages:
        ch = raw.channels.get(m.channel_id)
        if ch is None:
            raise UserError(f"{p} is damaged: a message names channel {m.channel_id}, "
                            "which the log never declared")
        counts[ch.topic] = counts.get(ch.topic, 0) + 1
        times.append(m.log_time)
        if ch.topic in ("/dda/blocks", "/scene/geometry"):
            continue
        try:
            msg = json.loads(m.data)
        except (UnicodeDecodeError, ValueError):
            raise UserError(f"{p} is malformed: a {ch.topic} message is not JSON") from None
        if not isinstance(msg, dict):
            raise UserError(f"{p} is malformed: a {ch.topic} message is not a JSON object")
        per.setdefault(ch.topic, []).append(msg)
    return per, counts, times


def read_run(path: str | Path, warn: bool = True) -> RunData:
    """The run log at `path`; a cut log is read up to its last complete window (with a
    warning on stderr when `warn`), a damaged, foreign or malformed one is a UserError."""
    p = Path(path)
    raw = scan(p)
    if raw.damaged:
        n = _windows_before(raw)
        raise UserError(
            f"{p} is damaged ({raw.damaged}); {n} complete windows lie before the damage: "
            f"`cosim inspect {p} --recover FIXED.mcap` writes a finished copy of them")
    per, counts, times = _decode(raw, p)
    if "/scene" not in per:
        raise UserError(f"{p} holds no /scene message: not a cosim run log")
    try:
        data = _arrays(p, per, counts, times, raw)
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        raise UserError(f"{p} is malformed: its messages do not have the layout of a cosim "
                        f"run log ({type(exc).__name__}: {exc})") from None
    if warn and data.problem:
        print(f"cosim: warning: {data.problem}", file=sys.stderr)
    return data


def _windows_before(raw: Raw) -> int:
    try:
        per, _, _ = _decode(raw, Path("log"))
    except UserError:
        return 0
    return _complete_windows(per) if "/scene" in per else 0


def _check_scene(scene: dict[str, Any]) -> None:
    """The /scene message has the layout mcap_encode.scene_message writes (ValueError if not)."""
    def need(obj: Any, key: str, kind, where: str = "scene") -> Any:
        if not isinstance(obj, dict) or key not in obj or not isinstance(obj[key], kind):
            raise ValueError(f"{where}.{key} is missing or of the wrong type")
        return obj[key]

    for key, kind in (("name", str), ("scheme", str), ("mode", str), ("n_windows", int),
                      ("window_s", int | float), ("still_level", int | float), ("bed", list),
                      ("units", dict), ("blocks", list), ("probes", dict), ("gauges", dict)):
        need(scene, key, kind)
    for i, b in enumerate(scene["blocks"]):
        for key, kind in (("name", str), ("kind", str), ("fixed", bool), ("mass", int | float),
                          ("centroid", list), ("vertices", list)):
            need(b, key, kind, f"scene.blocks[{i}]")
    pr = scene["probes"]
    n = len(need(pr, "points", list, "scene.probes"))
    for key in ("normals", "block", "edge", "length"):
        if len(need(pr, key, list, "scene.probes")) != n:
            raise ValueError(f"scene.probes.{key} has a length other than the points'")
    g = scene["gauges"]
    if len(need(g, "names", list, "scene.gauges")) != len(need(g, "x", list, "scene.gauges")):
        raise ValueError("scene.gauges names and x differ in length")
    w = scene.get("wall")
    if w is not None:
        for key in ("block", "x", "y_base", "y_top", "width"):
            need(w, key, int | float, "scene.wall")


def window_nans(w: dict[str, Any]) -> dict[str, Any]:
    """A /coupling/window message with NaN again where a number JSON could not hold (the
    encoder's `finite`) was written as null; changed in place and returned."""
    for k in ("residual_pose", "residual_pressure"):
        if w.get(k) is None:
            w[k] = float("nan")
    w["wall_s"] = {k: (float("nan") if v is None else v)
                   for k, v in dict(w.get("wall_s") or {}).items()}
    return w


def _arrays(p: Path, per, counts, times, raw: Raw) -> RunData:
    scene = per["/scene"][0]
    _check_scene(scene)
    n_probes = len(scene["probes"]["points"])
    n_gauges = len(scene["gauges"]["names"])
    n_blocks = len(scene["blocks"])
    n = _complete_windows(per)
    problem = ""
    if raw.truncated:
        problem = (f"{p} is cut short ({raw.truncated}): reading the {n} complete windows it "
                   f"holds; `cosim inspect {p} --recover FIXED.mcap` writes a finished copy")
    elif raw.summary_damaged:
        problem = (f"the index at the end of {p} is damaged ({raw.summary_damaged}); its "
                   f"{n} windows passed their checksums and are read in full")
    rows = {t: per.get(t, [])[:n] for t in (*WINDOW_TOPICS, "/dda/contacts")}
    for w in rows["/coupling/window"]:
        window_nans(w)
    for i, m in enumerate(rows["/dda/pose"]):
        if m["window"] != i:
            raise ValueError(f"/dda/pose message {i} is for window {m['window']}")

    def stack(topic: str, key: str, shape: tuple[int, ...]) -> np.ndarray:
        r = rows[topic]
        if not r:
            return np.zeros((0, *shape))
        a = np.array([x[key] for x in r], dtype=float)
        return a.reshape(len(r), *shape)

    status = (per.get("/run/status") or [None])[-1]
    if raw.truncated or status is None:
        status = None if not raw.truncated else {
            "status": "failed", "windows": n, "message": f"log cut short after {n} windows",
            "unit": "", "signal": "", "window": n, "wall_s": None}
    return RunData(
        path=p, scene=scene,
        t=np.array([m["t"] for m in rows["/dda/pose"]], dtype=float),
        pressure=stack("/fluid/pressure", "pressure", (n_probes,)),
        eta=stack("/fluid/eta", "eta", (n_gauges,)),
        velocity=stack("/fluid/eta", "velocity", (n_gauges, 2)),
        pose=stack("/dda/pose", "pose", (n_blocks, 3)),
        windows=rows["/coupling/window"],
        contacts=rows["/dda/contacts"],
        status=status,
        counts=counts,
        span_ns=(min(times), max(times)) if times else (0, 0),
        channels={c.topic: (raw.schemas[c.schema_id].name if c.schema_id in raw.schemas
                            else "-") for c in raw.channels.values()},
        problem=problem,
        overtopping=np.array([[m["discharge_m3_s_per_m"], m["volume_m3_per_m"]]
                              for m in per.get("/fluid/overtopping", [])[:n]],
                             dtype=float).reshape(-1, 2),
    )


def recover(path: str | Path, out: str | Path) -> tuple[int, str]:
    """Write to `out` a finished log holding every complete window of `path` that passes its
    checksums (all of them for an intact log), with its scene, schemas and channels; the run
    status is kept when it survived, else it says the log was recovered. Returns the number
    of windows and what was wrong with the original ("" if nothing)."""
    from mcap.writer import CompressionType, Writer

    from orchestrator.observers.mcap_encode import LogFile

    src, dst = Path(path), Path(out)
    if dst.exists():
        raise UserError(f"{dst} exists; the repaired copy is written to a new file only")
    if dst.resolve() == src.resolve():
        raise UserError("the repaired copy must go to another file than the log itself")
    raw = scan(src)
    per, _, _ = _decode(raw, src)
    if "/scene" not in per:
        raise UserError(f"{src} holds no readable /scene message: nothing to recover")
    n = _complete_windows(per)
    t_last = None
    if n:
        try:
            t_last = round(float(per["/dda/pose"][n - 1]["t"]) * 1e9)
        except (KeyError, TypeError, ValueError):
            raise UserError(f"{src} is malformed: its pose messages have no time") from None
    why = raw.damaged or raw.truncated or raw.summary_damaged
    cut = bool(raw.damaged or raw.truncated)  # the status (written last) did not survive
    status_kept = False
    if not dst.parent.is_dir():
        raise UserError(f"cannot write {dst}: {dst.parent} is not a folder")
    f = LogFile(dst)
    try:
        w = Writer(f, compression=CompressionType.ZSTD, enable_data_crcs=True)
        w.start(profile="", library="breakwater-cosim (recovered)")
        schema_ids = {sid: w.register_schema(s.name, s.encoding, s.data)
                      for sid, s in raw.schemas.items()}
        chan_ids = {cid: w.register_channel(c.topic, c.message_encoding,
                                            schema_ids.get(c.schema_id, 0), c.metadata)
                    for cid, c in raw.channels.items()}
        status_topic = None
        seq = 0
        for m in raw.messages:
            ch = raw.channels[m.channel_id]
            if ch.topic == "/run/status":
                status_topic = m.channel_id
                if cut:
                    continue
                status_kept = True
            elif ch.topic not in ("/scene", "/scene/geometry") and (
                    t_last is None or m.log_time > t_last):
                continue
            w.add_message(chan_ids[m.channel_id], log_time=m.log_time,
                          publish_time=m.publish_time, data=m.data, sequence=seq)
            seq += 1
        if not status_kept and status_topic is None:
            status_topic = next((cid for cid, c in raw.channels.items()
                                 if c.topic == "/run/status"), None)
        if not status_kept and status_topic is not None:
            msg = {"status": "failed", "windows": n,
                   "message": f"recovered by cosim inspect --recover: {why}; the {n} complete "
                              "windows before it are kept",
                   "unit": "orchestrator", "signal": "", "window": n, "wall_s": 0.0}
            w.add_message(chan_ids[status_topic], log_time=t_last or 0, publish_time=t_last or 0,
                          data=json.dumps(msg).encode(), sequence=seq)
        w.finish()
    except BaseException:
        f.discard()
        raise
    f.close()
    return n, why
