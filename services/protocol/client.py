"""The orchestrator's side of a ZeroMQ unit: a REQ client that is itself a Unit.

Every request has a timeout; a REQ socket that timed out is unusable (FACTS.md), so it is
closed (linger 0) and a fresh one connected. Failures raise UnitError naming the unit.
`begin_step` / `end_step` let a Jacobi scheme step several remote units concurrently.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import zmq

from services.protocol.codec import decode, encode, ports_from_wire
from services.protocol.unit import Ports, UnitError
from services.scene.model import Scene


class ZmqUnit:
    """A unit served by services.protocol.server at `endpoint`."""

    def __init__(
        self,
        endpoint: str,
        name: str,
        timeout_s: float = 60.0,
        setup_timeout_s: float = 300.0,
        options: Mapping[str, Any] | None = None,
    ) -> None:
        self.endpoint = endpoint
        self.name = name
        self.timeout_s = timeout_s
        self.setup_timeout_s = setup_timeout_s
        self.options = dict(options or {})
        self._ctx = zmq.Context.instance()
        self._sock: zmq.Socket | None = None
        self._pending: str | None = None
        self._connect()

    def _connect(self) -> None:
        if self._sock is not None:
            self._sock.close(0)
        self._sock = self._ctx.socket(zmq.REQ)
        self._sock.setsockopt(zmq.LINGER, 0)
        self._sock.connect(self.endpoint)

    def _send(self, msg: dict[str, Any]) -> None:
        assert self._sock is not None
        if self._pending is not None:
            raise UnitError(self.name, f"'{msg['op']}' sent while '{self._pending}' is pending")
        self._sock.send(encode(msg))
        self._pending = msg["op"]

    def _recv(self, timeout_s: float) -> dict[str, Any]:
        assert self._sock is not None
        op = self._pending
        if not self._sock.poll(int(timeout_s * 1000)):
            self._pending = None
            self._connect()
            raise UnitError(self.name, f"no reply to '{op}' within {timeout_s:g} s from "
                                       f"{self.endpoint} (is the service running?)")
        self._pending = None
        reply = decode(self._sock.recv())
        if not reply.get("ok"):
            raise UnitError(self.name, f"'{op}' failed: {reply.get('error', 'unknown error')}")
        return reply

    def request(self, msg: dict[str, Any], timeout_s: float | None = None) -> dict[str, Any]:
        self._send(msg)
        return self._recv(self.timeout_s if timeout_s is None else timeout_s)

    def ping(self, timeout_s: float = 5.0) -> bool:
        self.request({"op": "ping"}, timeout_s)
        return True

    # The Unit contract -------------------------------------------------------------------
    def setup(self, scene: Scene) -> Ports:
        from services.scene.load import scenario_to_toml

        reply = self.request(
            {"op": "setup", "scenario": scenario_to_toml(scene.scenario), "options": self.options},
            self.setup_timeout_s,
        )
        return ports_from_wire(reply["ports"])

    def begin_step(self, t: float, dt: float, inputs: Mapping[str, np.ndarray]) -> None:
        ins = {k: np.asarray(v, dtype=float) for k, v in inputs.items()}
        self._send({"op": "step", "t": float(t), "dt": float(dt), "inputs": ins})

    def end_step(self) -> dict[str, np.ndarray]:
        return dict(self._recv(self.timeout_s)["outputs"])

    def step(self, t: float, dt: float, inputs: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        self.begin_step(t, dt, inputs)
        return self.end_step()

    def save(self) -> bytes:
        return bytes(self.request({"op": "save"})["state"])

    def contact_state(self) -> dict[str, np.ndarray]:
        """The remote unit's contact state (the DDA's /dda/contacts); empty arrays when the
        unit keeps none."""
        c = self.request({"op": "contacts"})["contacts"]
        if c is None:
            return {"points": np.zeros((0, 2)), "blocks": np.zeros((0, 2), int),
                    "normal_force": np.zeros(0), "shear_force": np.zeros(0),
                    "state": np.zeros(0, int)}
        return dict(c)

    def restore(self, state: bytes) -> None:
        self.request({"op": "restore", "state": state})

    def close(self) -> None:
        if self._sock is None:
            return
        try:
            if self._pending is None:
                self.request({"op": "close"}, min(self.timeout_s, 10.0))
        except UnitError:
            pass
        finally:
            self._sock.close(0)
            self._sock = None

    def shutdown(self, timeout_s: float = 5.0) -> None:
        """Ask the service to exit (used when the orchestrator started it)."""
        if self._sock is None:
            self._connect()
        try:
            self.request({"op": "shutdown"}, timeout_s)
        except UnitError:
            pass
