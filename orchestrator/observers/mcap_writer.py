"""The MCAP writer process: `python -m orchestrator.observers.mcap_writer PATH BLOCKS_EVERY`
reads length-prefixed frames on stdin ("scene", msg), ("window", packed record),
("finish", status) and writes PATH with McapEncoder.

The frames are msgpack (plain numbers, strings, bytes, lists and maps; the decoder builds
nothing else, so no frame can run code, whoever wrote to the pipe). The log is written to
PATH.partial and renamed to PATH once finished, so PATH is always a finished log. The writer
ignores Ctrl-C and SIGTERM (the orchestrator decides when the run ends) and, at end of input
without a "finish" frame, finishes the file with a status saying the orchestrator stopped, so
the log is readable whatever happened. Should the disk fill up, the space held in reserve
(LogFile) takes the rest of the log and "full" is reported to the parent on stdout, which then
ends the run."""

from __future__ import annotations

import errno
import os
import select
import signal
import struct
import subprocess
import sys
import tempfile
import time
from collections import deque
from pathlib import Path

import msgpack
import numpy as np

from orchestrator.record import WindowRecord

HEADER = struct.Struct("<Q")
BATCH_BYTES = 64 * 1024
BATCH_S = 0.25
MAX_QUEUE_BYTES = 64 * 1024 * 1024  # beyond this the run waits for the writer
_WALL = ("fluid", "dda", "save_restore", "orchestrator")
_CONTACT = (("points", "<f8"), ("blocks", "<i8"), ("normal_force", "<f8"),
            ("shear_force", "<f8"), ("state", "<i8"))
_BONDS = (("bond_blocks", "<i8"), ("bond_length", "<f8"), ("bond_made_t", "<f8"),
          ("bond_failed_t", "<f8"), ("bond_mode", "<i8"))


def pack_record(rec: WindowRecord) -> tuple:
    """A WindowRecord as plain numbers and raw bytes (packs in a few microseconds)."""
    c = rec.contacts
    cb = None
    if c is not None:
        cb = (int(np.shape(c["points"])[0]),
              *(np.ascontiguousarray(c[k], dtype=dt).tobytes() for k, dt in _CONTACT))
        if "bond" in c:
            cb += (np.ascontiguousarray(c["bond"], dtype="<i8").tobytes(),
                   int(np.shape(c["bond_length"])[0]),
                   *(np.ascontiguousarray(c[k], dtype=dt).tobytes() for k, dt in _BONDS))
    return (rec.index, rec.t, rec.dt, rec.iterations, rec.residual_pose, rec.residual_pressure,
            rec.converged, rec.pressure_from,
            rec.pressure.astype("<f8").tobytes(), rec.eta.astype("<f8").tobytes(),
            rec.velocity.astype("<f8").tobytes(), rec.pose.astype("<f8").tobytes(), cb,
            tuple(rec.wall.get(k, 0.0) for k in _WALL),
            None if rec.overtopping is None else rec.overtopping.astype("<f8").tobytes())


def unpack_record(p: tuple, n_gauges: int, n_blocks: int) -> WindowRecord:
    k, t, dt, its, rx, rp, conv, pfrom, pb, eb, vb, qb, cb, wall, ob = p
    contacts = None
    if cb is not None:
        m = cb[0]
        shapes = ((m, 2), (m, 2), (m,), (m,), (m,))
        contacts = {name: np.frombuffer(b, dtype=dt).reshape(sh)
                    for (name, dt), b, sh in zip(_CONTACT, cb[1:6], shapes, strict=True)}
        if len(cb) > 6:
            nb = cb[7]
            contacts["bond"] = np.frombuffer(cb[6], dtype="<i8")
            bshapes = ((nb, 2), (nb,), (nb,), (nb,), (nb,))
            contacts.update({name: np.frombuffer(b, dtype=dt).reshape(sh) for (name, dt), b, sh
                             in zip(_BONDS, cb[8:], bshapes, strict=True)})
    return WindowRecord(
        index=k, t=t, dt=dt, pressure=np.frombuffer(pb, "<f8"),
        eta=np.frombuffer(eb, "<f8"), velocity=np.frombuffer(vb, "<f8").reshape(n_gauges, 2),
        pose=np.frombuffer(qb, "<f8").reshape(n_blocks, 3), pose_in=np.zeros((n_blocks, 3)),
        pressure_from=pfrom, iterations=its, residual_pose=rx, residual_pressure=rp,
        converged=conv, contacts=contacts, wall=dict(zip(_WALL, wall, strict=True)),
        overtopping=None if ob is None else np.frombuffer(ob, "<f8"))


def _plain(obj):
    """numpy scalars (np.bool_, np.int64, ..) as the Python numbers msgpack packs."""
    if isinstance(obj, np.generic):
        return obj.item()
    raise TypeError(f"cannot send {type(obj).__name__} to the MCAP writer")


class WriterProcess:
    """Parent side: spawn the writer, send frames, wait for it on finish."""

    def __init__(self, path: Path, blocks_every: int) -> None:
        self.path = Path(path)
        self._err = tempfile.TemporaryFile()
        root = str(Path(__file__).resolve().parents[2])  # importable from any directory
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join(p for p in (root, env.get("PYTHONPATH")) if p)
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "orchestrator.observers.mcap_writer", str(path),
             str(blocks_every)],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=self._err,
            start_new_session=True, bufsize=0, env=env,
        )
        assert self.proc.stdin is not None
        self._fd = self.proc.stdin.fileno()
        os.set_blocking(self._fd, False)
        self._queue: deque[bytes] = deque()
        self._queued = 0
        self._last = time.monotonic()
        self._ready = False
        self._full = False
        try:  # a deep pipe absorbs the writer's hiccups (Linux: up to pipe-max-size, 1 MiB)
            import fcntl

            fcntl.fcntl(self._fd, getattr(fcntl, "F_SETPIPE_SZ", 1031), 1 << 20)
        except (OSError, ImportError):
            pass

    def wait_ready(self) -> None:
        """Block until the child has imported its modules and opened the file."""
        if self._ready:
            return
        assert self.proc.stdout is not None
        line = self.proc.stdout.readline()
        if line.strip() != b"ready":
            self.proc.wait(30)
            raise RuntimeError(f"the MCAP writer process did not start: {self._stderr()}")
        self._ready = True

    def flush(self) -> None:
        """Hand every queued frame to the writer now (waits for room in the pipe)."""
        self._flush(block=True)

    @property
    def disk_full(self) -> bool:
        """The writer reported a full disk (it holds the log's rest in its reserve)."""
        out = self.proc.stdout
        if not self._full and out is not None:
            while select.select([out], [], [], 0)[0]:
                line = out.readline()
                if not line:
                    break
                if line.strip() == b"full":
                    self._full = True
        return self._full

    def send(self, frame: tuple) -> None:
        """Queue a frame; hand the queue to the pipe once it holds BATCH_BYTES or every
        BATCH_S, without waiting: should the writer fall behind (a busy machine), frames wait
        here in memory, not the run. Batching wakes the writer ten times less often."""
        data = msgpack.packb(frame, default=_plain)
        self._queue.append(HEADER.pack(len(data)) + data)
        self._queued += len(data) + HEADER.size
        now = time.monotonic()
        if self._queued >= BATCH_BYTES or now - self._last >= BATCH_S:
            self._last = now
            self._flush(block=self._queued > MAX_QUEUE_BYTES)

    def _flush(self, block: bool) -> None:
        q = self._queue
        if len(q) > 1:  # one write (one wake-up of the writer) for the whole batch
            joined = b"".join(q)
            q.clear()
            q.append(joined)
        try:
            while q:
                try:
                    n = os.write(self._fd, q[0])
                except BlockingIOError:
                    if not block:
                        return
                    select.select([], [self._fd], [], 1.0)
                    continue
                self._queued -= n
                if n == len(q[0]):
                    q.popleft()
                else:
                    q[0] = q[0][n:]
        except BrokenPipeError:
            raise RuntimeError(f"the MCAP writer process died: {self._stderr()}") from None

    def _stderr(self) -> str:
        self._err.seek(0)
        return self._err.read().decode(errors="replace").strip()[-2000:]

    def abort(self) -> None:
        self.proc.kill()
        self.proc.wait(30)

    def finish(self, status: dict, timeout: float = 300.0) -> None:
        try:
            self.send(("finish", status))
            self._flush(block=True)
        finally:
            assert self.proc.stdin is not None
            try:
                self.proc.stdin.close()
            except BrokenPipeError:
                pass
            code = self.proc.wait(timeout)
        if code == 3:
            from orchestrator.observers.mcap_encode import LogFull, partial_path

            raise LogFull(errno.ENOSPC, f"disk full: the log could not be finished; "
                          f"{partial_path(self.path)} holds it up to its last complete chunk "
                          "(cosim inspect --recover writes a finished copy)")
        if code != 0:
            raise RuntimeError(f"the MCAP writer process failed ({code}): {self._stderr()}")


def _read_exact(f, n: int) -> bytes | None:
    chunks, left = [], n
    while left:
        b = f.read(left)
        if not b:
            return None
        chunks.append(b)
        left -= len(b)
    return b"".join(chunks)


def _failed(message: str, windows: int) -> dict:
    """The status a log ends with when the writer, not the orchestrator, has to end it."""
    return {"status": "failed", "windows": windows, "message": message,
            "unit": "orchestrator", "signal": "", "window": windows, "wall_s": 0.0}


def main(argv: list[str]) -> int:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)  # `docker stop` signals the whole group
    try:  # background work: run only on an otherwise idle core, never preempt the solvers
        os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))
    except (AttributeError, OSError):
        try:
            os.nice(19)
        except OSError:
            pass
    from orchestrator.observers.mcap_encode import LogFile, McapEncoder

    path, every = Path(argv[0]), int(argv[1])
    src = sys.stdin.buffer

    def full() -> None:
        sys.stdout.write("full\n")
        sys.stdout.flush()

    windows = 0
    started = False
    f = LogFile(path, on_full=full)
    try:
        enc = McapEncoder(f, every)
        sys.stdout.write("ready\n")
        sys.stdout.flush()
        while True:
            head = _read_exact(src, HEADER.size)
            if head is None and windows == 0 and not started:
                f.discard()  # the run never started: leave no log at all
                return 0
            if head is None:
                enc.finish(_failed("the orchestrator stopped without finishing the run",
                                   windows))
                break
            body = _read_exact(src, HEADER.unpack(head)[0])
            if body is None:
                continue
            try:
                kind, obj = msgpack.unpackb(body, raw=False)
            except (ValueError, TypeError) as exc:  # not a frame of ours: end the log here
                print(f"MCAP writer: a frame that is not msgpack ({exc})", file=sys.stderr)
                if not started:
                    f.discard()
                    return 2
                enc.finish(_failed("the MCAP writer received a malformed frame", windows))
                f.close()
                return 2
            if kind == "scene":
                started = True
                enc.scene(obj)
                n_gauges, n_blocks = len(obj["gauges"]["names"]), len(obj["blocks"])
            elif kind == "window":
                enc.window(unpack_record(obj, n_gauges, n_blocks))
                windows += 1
            elif kind == "finish":
                enc.finish(obj)
                break
    except OSError as exc:
        if exc.errno in (errno.ENOSPC, errno.EDQUOT, errno.EFBIG):
            full()
        print(f"MCAP writer: {exc}", file=sys.stderr)
        f.close(keep_partial=True)
        return 3
    f.close()  # finished: renamed to PATH
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
