"""The process that holds a served unit: `python -m services.protocol.worker` (started by
services.protocol.server, never by hand).

The service keeps its socket, its leases and its checks in its own process and runs the unit
here, talking over a private ZeroMQ PAIR socket (ipc:// in a folder only this user can open,
msgpack messages, services.protocol.codec). A unit that hangs (a compiled kernel does not
return to Python, so no thread could stop it), runs out of memory or crashes therefore takes
only this process with it: the service answers, kills it, and starts a fresh one.

Requests: setup {scenario, options} -> {ports, window_s}; step {t, dt, inputs} -> {outputs};
save -> {state}; restore {state}; contacts -> {contacts}; close. The scenario's output.dir is
replaced by the service's own work folder, so a remote scenario writes nowhere else.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import signal
import sys
import traceback
from pathlib import Path
from typing import Any

import zmq

from services.protocol.codec import CodecError, decode, encode, ports_to_wire


def resolve(spec: str):
    """'package.module:Name' -> the object."""
    module, _, name = spec.partition(":")
    obj: Any = importlib.import_module(module)
    for part in name.split("."):
        obj = getattr(obj, part)
    return obj


class Worker:
    def __init__(self, factory, work_dir: Path) -> None:
        self.factory = factory
        self.work_dir = work_dir
        self.unit = None

    def close(self) -> None:
        unit, self.unit = self.unit, None
        if unit is not None:
            unit.close()

    def handle(self, req: dict[str, Any]) -> dict[str, Any]:
        op = req["op"]
        if op == "setup":
            from services.scene.builder import build_scene
            from services.scene.load import parse_scenario_text
            from services.scene.paths import safe_name

            self.close()
            text = req["scenario"]
            sc = parse_scenario_text(text, "<setup>")
            out = self.work_dir / safe_name(sc.meta.name)  # this service's files only
            sc = parse_scenario_text(text, "<setup>", [f"output.dir={json.dumps(str(out))}"])
            scene = build_scene(sc, text)
            unit = self.factory(**req["options"])
            ports = unit.setup(scene)
            self.unit = unit
            return {"ok": True, "ports": ports_to_wire(ports),
                    "window_s": float(sc.coupling.window_s)}
        if op == "close":
            self.close()
            return {"ok": True}
        unit = self.unit
        if unit is None:
            return {"ok": False, "error": f"'{op}' before 'setup'"}
        if op == "step":
            return {"ok": True, "outputs": unit.step(req["t"], req["dt"], req["inputs"])}
        if op == "save":
            return {"ok": True, "state": unit.save()}
        if op == "restore":
            unit.restore(req["state"])
            return {"ok": True}
        if op == "contacts":
            fn = getattr(unit, "contact_state", None)
            return {"ok": True, "contacts": fn() if fn is not None else None}
        return {"ok": False, "error": f"unknown op {op!r}"}


def _die_with_parent() -> None:
    """Linux: SIGKILL this process when the service that started it dies without stopping it
    (the service itself killed outright); a unit stuck in a compiled loop could not act on a
    gentler signal. A service that stops normally sends SIGTERM first, so the unit closes."""
    try:
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m services.protocol.worker")
    p.add_argument("--connect", required=True)
    p.add_argument("--factory", required=True)
    p.add_argument("--work-dir", required=True)
    args = p.parse_args(argv)
    parent = os.getppid()
    _die_with_parent()

    def _term(*_):
        raise SystemExit(0)

    signal.signal(signal.SIGTERM, _term)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the service decides when to stop
    ctx = zmq.Context()
    sock = ctx.socket(zmq.PAIR)
    sock.setsockopt(zmq.LINGER, 0)
    sock.connect(args.connect)
    worker = Worker(resolve(args.factory), Path(args.work_dir))
    sock.send(encode({"op": "ready", "pid": os.getpid()}))
    try:
        while True:
            if not sock.poll(1000):
                if os.getppid() != parent:
                    return 0
                continue
            try:
                req = decode(sock.recv())
                reply = worker.handle(req)
                data = encode(reply)
            except (CodecError, TypeError) as exc:
                data = encode({"ok": False, "error": f"{type(exc).__name__}: {exc}"})
            except Exception as exc:  # the unit failed: answer, keep the process
                from services.scene.errors import ScenarioError

                if isinstance(exc, ScenarioError):  # the scenario's fault: name its key
                    data = encode({"ok": False, "error": exc.message, "key": exc.key})
                else:
                    if type(exc).__name__ != "UnitError":
                        traceback.print_exc(limit=8, file=sys.stderr)
                    data = encode({"ok": False, "error": f"{type(exc).__name__}: {exc}"})
            sock.send(data)
    finally:
        try:
            worker.close()
        finally:
            sock.close(0)
            ctx.term()


if __name__ == "__main__":
    sys.exit(main())
