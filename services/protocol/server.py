"""A unit as a ZeroMQ service (wire protocol v2): one orchestrator at a time, every request
checked and answered, nothing received ever executed.

The socket is a ROUTER, which REQ clients (the orchestrator's ZmqUnit, the native proxy FMU)
talk to exactly as to a REP socket; unlike REP it lets the service answer a second client
("busy") or a ping while the unit is still working. The unit itself runs in a worker process
(services.protocol.worker), so a step that runs past the deadline is abandoned by killing that
process, a crash or an out-of-memory kill of the unit takes only the worker, and SIGTERM always
ends the service at once.

Trust: a request is a msgpack map (services.protocol.codec; arrays as raw bytes, never
pickle) of at most --max-message-mb (ZMQ_MAXMSGSIZE: a larger message drops the connection).
`setup` hands out a lease (32 hex characters) that every later request must carry; while it is
held, another client's `setup` gets {"ok": false, "busy": true} and only the holder may
`shutdown`. A lease lapses after --lease-idle-s without a request. Step requests are checked:
t and dt finite, 0 < dt <= STEP_DT_FACTOR x coupling.window_s of the scenario set up, inputs
named by the unit's ports, of their shape, finite. Without CURVE keys (--keys DIR or
COSIM_KEYS_DIR) the service binds loopback addresses only (127.0.0.1, ::1, ipc://) unless
--insecure is given; with keys it accepts only the clients in DIR/authorized_clients/.
"""

from __future__ import annotations

import math
import os
import secrets
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import zmq

from services.protocol.codec import CodecError, decode, encode, ports_from_wire, ports_to_wire
from services.protocol.keys import KeysError, keys_dir, server_keys
from services.protocol.unit import Ports

PROTOCOL = 2
DEFAULT_PORTS = {"fluid": 5555, "dda": 5556}
DEFAULT_BIND = "tcp://127.0.0.1:5555"
MAX_MESSAGE_MB = 64.0
STEP_TIMEOUT_S = 600.0
LEASE_IDLE_S = 900.0
STEP_DT_FACTOR = 1.5  # a step may be up to this many windows long (the last one)
KILL_GRACE_S = 3.0  # SIGTERM, then SIGKILL, for a worker that overran its deadline
OPS = ("ping", "setup", "step", "save", "restore", "contacts", "close", "shutdown")


class ServiceError(RuntimeError):
    """The service cannot start as asked (bind refused, keys missing); one line for the user."""


def is_loopback(endpoint: str) -> bool:
    """Whether binding `endpoint` exposes the service to this machine only."""
    if endpoint.startswith(("ipc://", "inproc://")):
        return True
    if not endpoint.startswith("tcp://"):
        return False
    host = endpoint[len("tcp://"):].rsplit(":", 1)[0].strip("[]")
    return host in ("localhost", "::1") or host.startswith("127.")


def _factory_spec(factory: Callable[..., Any] | str) -> str:
    if isinstance(factory, str):
        return factory
    module, name = factory.__module__, factory.__qualname__
    if module == "__main__" or "<locals>" in name:
        raise ServiceError(f"the unit factory {name} must be importable (module-level)")
    return f"{module}:{name}"


def _stderr_fd() -> int | None:
    """The unit's prints go to the service's stderr (its stdout when that has no file)."""
    try:
        return sys.stderr.fileno()
    except (AttributeError, ValueError, OSError):
        return None


def _worker_env() -> dict[str, str]:
    env = dict(os.environ)
    paths = [p for p in sys.path if p]
    env["PYTHONPATH"] = os.pathsep.join(paths)
    return env


class WorkerProcess:
    """The unit's process and the private PAIR socket to it."""

    def __init__(self, ctx: zmq.Context, spec: str, work_dir: Path) -> None:
        self._dir = tempfile.mkdtemp(prefix="cosim-worker-")  # mode 0700: this user only
        self.endpoint = f"ipc://{self._dir}/unit"
        self.sock = ctx.socket(zmq.PAIR)
        self.sock.setsockopt(zmq.LINGER, 0)
        self.sock.bind(self.endpoint)
        self.ready = False
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "services.protocol.worker", "--connect", self.endpoint,
             "--factory", spec, "--work-dir", str(work_dir)],
            stdin=subprocess.DEVNULL, stdout=_stderr_fd(), start_new_session=True,
            env=_worker_env(),
        )

    def alive(self) -> bool:
        return self.proc.poll() is None

    def describe_exit(self) -> str:
        code = self.proc.poll()
        if code is None:
            return "still running"
        if code < 0:
            try:
                return f"killed by {signal.Signals(-code).name}"
            except ValueError:
                return f"killed by signal {-code}"
        return f"exited with status {code}"

    def stop(self, grace_s: float = KILL_GRACE_S) -> None:
        """End the worker: SIGTERM (it closes its unit, e.g. stops interFoam), then SIGKILL."""
        try:
            if self.proc.poll() is None:
                try:
                    os.killpg(self.proc.pid, signal.SIGTERM)
                except ProcessLookupError:
                    pass
                try:
                    self.proc.wait(grace_s)
                except subprocess.TimeoutExpired:
                    try:
                        os.killpg(self.proc.pid, signal.SIGKILL)
                    except ProcessLookupError:
                        pass
                    self.proc.wait(10)
        finally:
            self.sock.close(0)
            shutil.rmtree(self._dir, ignore_errors=True)  # the folder this object made


@dataclass
class Pending:
    """A request the worker is working on; `client` None for the service's own (lapse)."""

    op: str
    client: list[bytes] | None
    started: float
    lease: str | None = None


class UnitService:
    """The ROUTER loop: leases, checks, forwarding to the worker, deadlines."""

    def __init__(
        self, factory: Callable[..., Any] | str, name: str, bind: str,
        keys: str | None = None, insecure: bool = False,
        max_message_mb: float = MAX_MESSAGE_MB, step_timeout_s: float = STEP_TIMEOUT_S,
        lease_idle_s: float = LEASE_IDLE_S, work_dir: str | Path | None = None,
        log: Callable[[str], None] | None = None,
    ) -> None:
        self.name = name
        self.spec = _factory_spec(factory)
        self.step_timeout_s = float(step_timeout_s)
        self.lease_idle_s = float(lease_idle_s)
        self.max_bytes = int(max_message_mb * 1024 * 1024)
        self.log = log or (lambda msg: print(f"{name}: {msg}", file=sys.stderr, flush=True))
        if not (self.step_timeout_s > 0 and self.lease_idle_s > 0 and self.max_bytes > 0):
            raise ServiceError("--step-timeout-s, --lease-idle-s and --max-message-mb must be "
                               "positive")
        kdir = keys_dir(keys)
        if kdir is None and not insecure and not is_loopback(bind):
            raise ServiceError(
                f"refusing to bind {bind} without CURVE keys: anyone who can reach it could "
                "drive the unit. Write keys with `cosim keys DIR` and pass --keys DIR (or set "
                "COSIM_KEYS_DIR), bind 127.0.0.1, or pass --insecure on a network you trust")
        self.ctx = zmq.Context()  # its own: one ZAP authenticator per context
        self.auth = None
        self._queued: dict[str, Any] | None = None
        self._close_after = False
        self.sock = self.ctx.socket(zmq.ROUTER)
        self.sock.setsockopt(zmq.LINGER, 0)
        self.sock.setsockopt(zmq.MAXMSGSIZE, self.max_bytes)
        if bind.startswith("tcp://[") or bind.startswith("tcp://::"):
            self.sock.setsockopt(zmq.IPV6, 1)
        try:
            if kdir is not None:
                ks = server_keys(kdir)
                from zmq.auth.thread import ThreadAuthenticator

                self.auth = ThreadAuthenticator(self.ctx)
                self.auth.start()
                self.auth.configure_curve(domain="*", location=str(ks.authorized))
                self.sock.curve_secretkey = ks.secret
                self.sock.curve_publickey = ks.public
                self.sock.curve_server = True
            self.sock.bind(bind)
        except KeysError as exc:
            self._close_socket()
            raise ServiceError(str(exc)) from None
        except zmq.ZMQError as exc:
            self._close_socket()
            raise ServiceError(f"cannot bind {bind}: {exc}") from None
        self.bind = bind
        self.secure = kdir is not None
        self._own_work_dir = work_dir is None
        self.work_dir = Path(work_dir or tempfile.mkdtemp(prefix=f"cosim-{name}-")).resolve()
        self.worker: WorkerProcess | None = None
        self.pending: Pending | None = None
        self.lease: str | None = None
        self.last_seen = 0.0
        self.ports: Ports | None = None
        self.window_s = 0.0
        self.running = True
        self._start_worker()

    # ---- worker --------------------------------------------------------------------------
    def _start_worker(self) -> None:
        self.worker = WorkerProcess(self.ctx, self.spec, self.work_dir)

    def _drop_worker(self) -> None:
        self._close_after = False
        if self.worker is not None:
            w, self.worker = self.worker, None
            w.stop()

    def _forward(self, msg: dict[str, Any], pending: Pending) -> None:
        if self.worker is None or not self.worker.alive():
            self._drop_worker()
            self._start_worker()
        self.pending = pending
        self._queued = msg
        self._send_queued()

    def _send_queued(self) -> None:
        w = self.worker
        if w is not None and w.ready and self._queued is not None:
            w.sock.send(encode(self._queued))
            self._queued = None

    # ---- replies -------------------------------------------------------------------------
    def _reply(self, client: list[bytes] | None, reply: dict[str, Any]) -> None:
        if client is None:
            return
        try:
            data = encode(reply)
        except TypeError as exc:
            data = encode({"ok": False, "error": f"unencodable reply: {exc}"})
        try:
            self.sock.send_multipart([*client, data], flags=zmq.NOBLOCK)
        except zmq.ZMQError:
            pass  # the client went away

    def _release(self, why: str) -> None:
        if self.lease is not None:
            self.log(f"lease released: {why}")
        self.lease = None
        self.ports = None
        self.window_s = 0.0

    # ---- requests ------------------------------------------------------------------------
    def _busy(self) -> dict[str, Any]:
        return {"ok": False, "busy": True,
                "error": f"the {self.name} service is serving another orchestrator (its lease "
                         "is held); try again when that run has ended"}

    def on_request(self, frames: list[bytes]) -> None:
        # A REQ client's message arrives as [identity, b"", body]; anything else is malformed.
        if b"" in frames[1:]:
            cut = frames.index(b"", 1)
            client, body = frames[: cut + 1], frames[cut + 1:]
        else:
            client, body = frames[:1], frames[1:]
        if len(body) != 1:
            self._reply(client, {"ok": False, "error": f"expected one frame per message, got "
                                                       f"{len(body)}"})
            return
        try:
            req = decode(body[0])
        except CodecError as exc:
            self._reply(client, {"ok": False, "error": f"malformed request: {exc}"})
            return
        if not isinstance(req, dict):
            self._reply(client, {"ok": False, "error": "malformed request: expected a map with "
                                                       f"an 'op', got {type(req).__name__}"})
            return
        op = req.get("op")
        if not isinstance(op, str) or op not in OPS:
            self._reply(client, {"ok": False, "error": f"unknown op {op!r}; expected one of "
                                                       f"{', '.join(OPS)}"})
            return
        try:
            self._handle(client, op, req)
        except (KeyError, TypeError, ValueError) as exc:
            self._reply(client, {"ok": False, "error": f"malformed '{op}' request: {exc}"})

    def _handle(self, client: list[bytes], op: str, req: dict[str, Any]) -> None:
        now = time.monotonic()
        held = self.lease
        mine = held is not None and req.get("lease") == held
        if op == "ping":
            self._reply(client, {"ok": True, "name": self.name, "protocol": PROTOCOL,
                                 "leased": held is not None, "secure": self.secure})
            return
        if op == "shutdown":
            if held is not None and not mine:
                self._reply(client, {"ok": False, "busy": True, "error": "shutdown refused: "
                                     "another orchestrator holds this service's lease"})
                return
            self._reply(client, {"ok": True})
            self.running = False
            return
        if op == "setup":
            if held is not None and not mine:
                self._reply(client, self._busy())
                return
            if self.pending is not None:
                self._reply(client, self._busy())
                return
            msg = self._setup_request(req)
            self.lease = None  # re-setup by the holder: the old unit goes
            self._forward(msg, Pending("setup", client, now))
            return
        # Every other op needs the caller's lease.
        if held is None:
            self._reply(client, {"ok": False, "error": f"'{op}' without a lease: send 'setup' "
                                                       "first (or the lease lapsed)"})
            return
        if not mine:
            self._reply(client, self._busy())
            return
        self.last_seen = now
        if self.pending is not None and op == "close":  # e.g. the holder gave up on a step
            self._release("closed by its holder")
            self._close_after = True
            self._reply(client, {"ok": True})
            return
        if self.pending is not None:
            self._reply(client, {"ok": False, "busy": True, "error": f"'{op}' while "
                                 f"'{self.pending.op}' is still running"})
            return
        if op == "step":
            msg = self._step_request(req)
        elif op == "restore":
            state = req.get("state")
            if not isinstance(state, bytes):
                raise TypeError("'state' must be bytes")
            msg = {"op": "restore", "state": state}
        else:
            msg = {"op": op}
        self._forward(msg, Pending(op, client, now, held))

    def _setup_request(self, req: dict[str, Any]) -> dict[str, Any]:
        text = req.get("scenario")
        if not isinstance(text, str):
            raise TypeError("'scenario' must be the scenario's TOML text")
        options = req.get("options", {})
        if options is None:
            options = {}
        if not isinstance(options, dict) or len(options) > 16 or not all(
                isinstance(k, str) and k.isidentifier() and not k.startswith("_")
                and (v is None or isinstance(v, str | int | float | bool))
                for k, v in options.items()):
            raise TypeError("'options' must be a map of names to plain values")
        return {"op": "setup", "scenario": text, "options": options}

    def _step_request(self, req: dict[str, Any]) -> dict[str, Any]:
        t, dt = req.get("t"), req.get("dt")
        for key, v in (("t", t), ("dt", dt)):
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise ValueError(f"'{key}' must be a finite number, got {v!r}")
        bound = STEP_DT_FACTOR * self.window_s
        if not 0 < dt <= bound:
            raise ValueError(f"dt = {dt!r} s; expected 0 < dt <= {bound:g} s ({STEP_DT_FACTOR:g} "
                             f"coupling windows of {self.window_s:g} s)")
        if abs(t) > 1e9:
            raise ValueError(f"t = {t!r} s is out of range")
        inputs = req.get("inputs", {})
        if not isinstance(inputs, dict):
            raise TypeError("'inputs' must be a map of names to arrays")
        assert self.ports is not None
        shapes = {p.name: tuple(p.shape) for p in self.ports.inputs}
        clean = {}
        for name, value in inputs.items():
            if name not in shapes:
                raise ValueError(f"unknown input {name!r}; the unit reads {sorted(shapes)}")
            if not isinstance(value, np.ndarray) or value.dtype.kind not in "fi":
                raise TypeError(f"input {name!r} must be a numeric array")
            a = value.astype(np.float64, copy=False)
            if a.shape != shapes[name]:
                raise ValueError(f"input {name!r} has shape {a.shape}; expected {shapes[name]}")
            if not np.all(np.isfinite(a)):
                raise ValueError(f"input {name!r} holds NaN or Inf")
            clean[name] = a
        return {"op": "step", "t": float(t), "dt": float(dt), "inputs": clean}

    # ---- worker replies --------------------------------------------------------------------
    def on_worker(self) -> None:
        w = self.worker
        assert w is not None
        try:
            msg = decode(w.sock.recv())
        except CodecError as exc:
            msg = {"ok": False, "error": f"unreadable reply from the unit: {exc}"}
        if isinstance(msg, dict) and msg.get("op") == "ready":
            w.ready = True
            self._send_queued()
            return
        p, self.pending = self.pending, None
        if p is None:
            return
        if p.client is not None:
            self.last_seen = time.monotonic()
        if not isinstance(msg, dict):
            msg = {"ok": False, "error": "unreadable reply from the unit"}
        if p.op == "setup" and msg.get("ok"):
            try:
                self.ports = ports_from_wire(msg.pop("ports"))
                self.window_s = float(msg.pop("window_s"))
            except (CodecError, KeyError, TypeError, ValueError) as exc:
                msg = {"ok": False, "error": f"unit setup gave malformed ports: {exc}"}
            else:
                self.lease = secrets.token_hex(16)
                self.last_seen = time.monotonic()
                msg = {"ok": True, "ports": ports_to_wire(self.ports), "lease": self.lease}
                self.log(f"lease granted ({self.window_s:g} s windows)")
        elif p.op == "close" and p.lease == self.lease:
            self._release("closed by its holder")
        self._reply(p.client, msg)
        if self._close_after:
            self._close_after = False
            self._forward({"op": "close"}, Pending("close", None, time.monotonic()))

    def check_timers(self) -> None:
        now = time.monotonic()
        p, w = self.pending, self.worker
        if p is not None and w is not None and not w.alive():
            self.pending = None
            why = w.describe_exit()
            self._drop_worker()
            self._release(f"the unit's process {why}")
            self._reply(p.client, {"ok": False, "error": f"the {self.name} unit's process {why} "
                                   f"during '{p.op}'; the lease is released (set up again)"})
            self._start_worker()
            return
        if p is not None and now - p.started > self.step_timeout_s:
            self.pending = None
            self._drop_worker()
            self._release(f"'{p.op}' overran the {self.step_timeout_s:g} s deadline")
            self._reply(p.client, {"ok": False, "error": (
                f"'{p.op}' did not finish within the service's deadline of "
                f"{self.step_timeout_s:g} s (--step-timeout-s): the unit was stopped and the "
                "lease released (set up again)")})
            self._start_worker()
            return
        if p is None and self.lease is not None and now - self.last_seen > self.lease_idle_s:
            self._release(f"no request for {self.lease_idle_s:g} s (--lease-idle-s)")
            self._forward({"op": "close"}, Pending("close", None, now))
        if p is None and w is not None and not w.alive():
            self.log(f"the unit's process {w.describe_exit()}; starting a new one")
            self._drop_worker()
            self._release("the unit's process ended")
            self._start_worker()

    # ---- loop ------------------------------------------------------------------------------
    def serve(self, stop: threading.Event | None = None, poll_ms: int = 200) -> None:
        poller = zmq.Poller()
        poller.register(self.sock, zmq.POLLIN)
        registered = None
        try:
            while self.running and not (stop is not None and stop.is_set()):
                if self.worker is not None and registered is not self.worker.sock:
                    if registered is not None:
                        try:
                            poller.unregister(registered)
                        except KeyError:
                            pass
                    poller.register(self.worker.sock, zmq.POLLIN)
                    registered = self.worker.sock
                events = dict(poller.poll(poll_ms))
                if self.sock in events:
                    try:
                        frames = self.sock.recv_multipart(zmq.NOBLOCK)
                    except zmq.Again:
                        frames = None
                    if frames:
                        self.on_request(frames)
                if self.worker is not None and self.worker.sock in events:
                    self.on_worker()
                self.check_timers()
        finally:
            self.close()

    def _close_socket(self) -> None:
        self.sock.close(0)
        if self.auth is not None:
            self.auth.stop()
            self.auth = None
        self.ctx.term()

    def close(self) -> None:
        self._drop_worker()
        self._close_socket()
        if self._own_work_dir:
            shutil.rmtree(self.work_dir, ignore_errors=True)  # the folder this service made


def serve(
    factory: Callable[..., Any] | str,
    name: str,
    bind: str = DEFAULT_BIND,
    ready: threading.Event | None = None,
    stop: threading.Event | None = None,
    poll_ms: int = 200,
    **options: Any,
) -> None:
    """Serve `factory`'s unit on `bind` until a shutdown request (or `stop` is set); `options`
    are UnitService's (keys, insecure, max_message_mb, step_timeout_s, lease_idle_s,
    work_dir)."""
    service = UnitService(factory, name, bind, **options)
    if ready is not None:
        ready.set()
    service.serve(stop, poll_ms)


def main(factory: Callable[..., Any] | str, name: str, argv: list[str] | None = None) -> int:
    """`python -m services.<unit>`: serve that unit until shut down or sent SIGTERM."""
    import argparse

    port = DEFAULT_PORTS.get(name, 5555)
    default_bind = f"tcp://127.0.0.1:{port}"
    p = argparse.ArgumentParser(
        prog=f"python -m services.{name}",
        description=f"Serve the {name} unit over ZeroMQ (wire protocol v2).")
    p.add_argument("--bind", default=default_bind,
                   help=f"ZeroMQ endpoint to bind (default {default_bind}); an address other "
                        "than loopback needs --keys (or --insecure)")
    p.add_argument("--keys", metavar="DIR", default=None,
                   help="CURVE keys folder written by `cosim keys DIR` (default: "
                        "$COSIM_KEYS_DIR); only clients in DIR/authorized_clients/ get in")
    p.add_argument("--insecure", action="store_true",
                   help="allow a non-loopback bind without keys (a network you trust only)")
    p.add_argument("--max-message-mb", type=float, default=MAX_MESSAGE_MB,
                   help=f"largest request accepted, MiB (default {MAX_MESSAGE_MB:g})")
    p.add_argument("--step-timeout-s", type=float, default=STEP_TIMEOUT_S,
                   help=f"a unit call running longer is abandoned (default {STEP_TIMEOUT_S:g})")
    p.add_argument("--lease-idle-s", type=float, default=LEASE_IDLE_S,
                   help=f"a lease lapses after this long without a request "
                        f"(default {LEASE_IDLE_S:g})")
    p.add_argument("--work-dir", default=None,
                   help="folder for the unit's files, e.g. OpenFOAM cases (default: a new "
                        "temporary folder, removed at exit)")
    args = p.parse_args(argv)
    stop = threading.Event()

    def _stop(signum, _frame) -> None:
        stop.set()

    signal.signal(signal.SIGTERM, _stop)
    signal.signal(signal.SIGINT, _stop)
    try:
        service = UnitService(factory, name, args.bind, keys=args.keys, insecure=args.insecure,
                              max_message_mb=args.max_message_mb,
                              step_timeout_s=args.step_timeout_s,
                              lease_idle_s=args.lease_idle_s, work_dir=args.work_dir)
    except ServiceError as exc:
        print(f"{name}: error: {exc}", file=sys.stderr, flush=True)
        return 2
    auth = "CURVE keys" if service.secure else "no keys (loopback only)" if is_loopback(
        args.bind) else "no keys (--insecure)"
    print(f"{name} unit serving on {args.bind} ({auth}, protocol {PROTOCOL})", file=sys.stderr,
          flush=True)
    service.serve(stop)
    print(f"{name}: stopped", file=sys.stderr, flush=True)
    return 0
