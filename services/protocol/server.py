"""A unit as a ZeroMQ REP service: one request, one reply, the Unit contract on the wire.

Requests are msgpack maps (services.protocol.codec) with an "op": ping, setup, step, save,
restore, contacts (the unit's optional contact_state()), close, shutdown. Every reply has
"ok"; a failure replies ok = false with the error text instead of killing the service, so
the orchestrator can name the unit and finish its log.
Binds to 127.0.0.1 unless told otherwise.
"""

from __future__ import annotations

import signal
import sys
import threading
import traceback
from collections.abc import Callable
from typing import Any

import zmq

from services.protocol.codec import decode, encode, ports_to_wire
from services.protocol.unit import Unit

DEFAULT_BIND = "tcp://127.0.0.1:5555"


class UnitService:
    """Holds one unit and answers requests for it."""

    def __init__(self, factory: Callable[..., Unit], name: str) -> None:
        self.factory = factory
        self.name = name
        self.unit: Unit | None = None

    def handle(self, req: dict[str, Any]) -> tuple[dict[str, Any], bool]:
        """Answer one request; the bool says whether to keep serving."""
        op = req.get("op")
        try:
            if op == "ping":
                return {"ok": True, "name": self.name}, True
            if op == "shutdown":
                self._close()
                return {"ok": True}, False
            if op == "setup":
                from services.scene.builder import build_scene
                from services.scene.load import parse_scenario_text

                text = req["scenario"]
                scene = build_scene(parse_scenario_text(text, f"<{self.name} setup>"), text)
                self._close()
                self.unit = self.factory(**req.get("options", {}))
                ports = self.unit.setup(scene)
                return {"ok": True, "ports": ports_to_wire(ports)}, True
            if op == "close":
                self._close()
                return {"ok": True}, True
            unit = self.unit
            if unit is None:
                return {"ok": False, "error": f"'{op}' before 'setup'"}, True
            if op == "step":
                out = unit.step(float(req["t"]), float(req["dt"]), req.get("inputs", {}))
                return {"ok": True, "outputs": out}, True
            if op == "save":
                return {"ok": True, "state": unit.save()}, True
            if op == "contacts":  # optional diagnostics (the DDA's contact state)
                fn = getattr(unit, "contact_state", None)
                return {"ok": True, "contacts": fn() if fn is not None else None}, True
            if op == "restore":
                unit.restore(req["state"])
                return {"ok": True}, True
            return {"ok": False, "error": f"unknown op {op!r}"}, True
        except Exception as exc:  # reply with the failure; the service stays up
            tb = traceback.format_exc(limit=6)
            return {"ok": False, "error": f"{type(exc).__name__}: {exc}", "traceback": tb}, True

    def _close(self) -> None:
        if self.unit is not None:
            try:
                self.unit.close()
            finally:
                self.unit = None


def serve(
    factory: Callable[..., Unit],
    name: str,
    bind: str = DEFAULT_BIND,
    ready: threading.Event | None = None,
    stop: threading.Event | None = None,
    poll_ms: int = 200,
) -> None:
    """Serve `factory()`'s unit on `bind` until a shutdown request (or `stop` is set)."""
    ctx = zmq.Context.instance()
    sock = ctx.socket(zmq.REP)
    sock.setsockopt(zmq.LINGER, 0)
    sock.bind(bind)
    service = UnitService(factory, name)
    if ready is not None:
        ready.set()
    try:
        running = True
        while running and not (stop is not None and stop.is_set()):
            if not sock.poll(poll_ms):
                continue
            payload = sock.recv()
            try:
                req = decode(payload)
            except Exception as exc:
                sock.send(encode({"ok": False, "error": f"undecodable request: {exc}"}))
                continue
            reply, running = service.handle(req)
            try:
                sock.send(encode(reply))
            except TypeError as exc:
                sock.send(encode({"ok": False, "error": f"unencodable reply: {exc}"}))
    finally:
        service._close()
        sock.close(0)


def main(factory: Callable[..., Unit], name: str, argv: list[str] | None = None) -> int:
    """`python -m services.<unit> [--bind ENDPOINT]`: serve that unit until shut down."""
    import argparse

    p = argparse.ArgumentParser(prog=f"python -m services.{name}",
                                description=f"Serve the {name} unit over ZeroMQ (REQ/REP).")
    p.add_argument("--bind", default=DEFAULT_BIND,
                   help=f"ZeroMQ endpoint to bind (default {DEFAULT_BIND}; 127.0.0.1 only "
                        "unless told otherwise, e.g. tcp://0.0.0.0:5555 in a container)")
    args = p.parse_args(argv)
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    print(f"{name} unit serving on {args.bind}", file=sys.stderr, flush=True)
    try:
        serve(factory, name, args.bind, stop=stop)
    except KeyboardInterrupt:
        pass
    except zmq.ZMQError as exc:
        print(f"{name}: cannot bind {args.bind}: {exc}", file=sys.stderr)
        return 2
    return 0
