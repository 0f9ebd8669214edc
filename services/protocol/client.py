"""The orchestrator's side of a ZeroMQ unit (wire protocol v2): a REQ client that is itself a
Unit.

Every request has a timeout; a REQ socket that timed out is unusable, so it is closed
(linger 0) and a fresh one connected. `setup` obtains the service's lease, which every later
request carries; a service serving another orchestrator answers "busy" (BusyError). With a
keys folder (`cosim keys DIR`) the connection is CURVE-authenticated and encrypted: the client
presents DIR/client.key_secret and accepts only the server whose public key is
DIR/server.key. Failures raise UnitError naming the unit. `begin_step` / `end_step` let a
Jacobi scheme step several remote units concurrently.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import zmq

from services.protocol.codec import CodecError, decode, encode, ports_from_wire
from services.protocol.keys import KeysError, client_keys
from services.protocol.unit import Ports, UnitError
from services.scene.model import Scene


class BusyError(UnitError):
    """The service holds another orchestrator's lease."""

    busy = True


class ZmqUnit:
    """A unit served by services.protocol.server at `endpoint`."""

    def __init__(
        self,
        endpoint: str,
        name: str,
        timeout_s: float = 60.0,
        setup_timeout_s: float = 300.0,
        options: Mapping[str, Any] | None = None,
        keys_dir: str | None = None,
        max_reply_mb: float = 1024.0,
    ) -> None:
        self.endpoint = endpoint
        self.name = name
        self.timeout_s = timeout_s
        self.setup_timeout_s = setup_timeout_s
        self.options = dict(options or {})
        self.lease: str | None = None
        self.max_reply_bytes = int(max_reply_mb * 1024 * 1024)
        try:
            self._keys = client_keys(keys_dir) if keys_dir else None
        except KeysError as exc:
            raise UnitError(name, str(exc)) from None
        self._ctx = zmq.Context.instance()
        self._sock: zmq.Socket | None = None
        self._pending: str | None = None
        self._connect()

    def _connect(self) -> None:
        if self._sock is not None:
            self._sock.close(0)
            self._sock = None
        sock = self._ctx.socket(zmq.REQ)
        sock.setsockopt(zmq.LINGER, 0)
        sock.setsockopt(zmq.MAXMSGSIZE, self.max_reply_bytes)
        if self._keys is not None:
            sock.curve_secretkey = self._keys.secret
            sock.curve_publickey = self._keys.public
            sock.curve_serverkey = self._keys.server
        try:
            sock.connect(self.endpoint)
        except zmq.ZMQError as exc:
            sock.close(0)
            raise UnitError(self.name, f"cannot connect to {self.endpoint!r}: {exc} (expected "
                            "tcp://HOST:PORT or ipc://PATH)") from None
        self._sock = sock

    def _send(self, msg: dict[str, Any]) -> None:
        if self._sock is None:
            self._connect()
        assert self._sock is not None
        if self._pending is not None:
            raise UnitError(self.name, f"'{msg['op']}' sent while '{self._pending}' is pending")
        if self.lease is not None and msg["op"] != "ping":
            msg = {**msg, "lease": self.lease}
        self._sock.send(encode(msg))
        self._pending = msg["op"]

    def _recv(self, timeout_s: float) -> dict[str, Any]:
        assert self._sock is not None
        op = self._pending
        if not self._sock.poll(int(timeout_s * 1000)):
            self._pending = None
            self._connect()
            raise UnitError(self.name, f"no reply to '{op}' within {timeout_s:g} s from "
                                       f"{self.endpoint} (is the service running"
                                       + (", and are its keys the same?)" if self._keys else "?)"))
        self._pending = None
        try:
            reply = decode(self._sock.recv())
        except CodecError as exc:
            raise UnitError(self.name, f"unreadable reply to '{op}': {exc}") from None
        if not isinstance(reply, dict):
            raise UnitError(self.name, f"unreadable reply to '{op}'")
        if not reply.get("ok"):
            why = str(reply.get("error", "unknown error"))
            if reply.get("busy"):
                raise BusyError(self.name, f"'{op}' refused: {why}")
            if isinstance(reply.get("key"), str):  # the service found the scenario at fault
                from services.scene.errors import ScenarioError

                raise ScenarioError(reply["key"], f"{why} (the {self.name} service at "
                                    f"{self.endpoint})")
            raise UnitError(self.name, f"'{op}' failed: {why}")
        return reply

    def request(self, msg: dict[str, Any], timeout_s: float | None = None) -> dict[str, Any]:
        self._send(msg)
        return self._recv(self.timeout_s if timeout_s is None else timeout_s)

    def ping(self, timeout_s: float = 5.0) -> dict[str, Any]:
        """The service's ping reply: name, protocol, whether another lease is held."""
        return self.request({"op": "ping"}, timeout_s)

    # The Unit contract -------------------------------------------------------------------
    def setup(self, scene: Scene) -> Ports:
        from services.scene.load import scenario_to_toml

        reply = self.request(
            {"op": "setup", "scenario": scenario_to_toml(scene.scenario), "options": self.options},
            self.setup_timeout_s,
        )
        lease = reply.get("lease")
        if not isinstance(lease, str):
            raise UnitError(self.name, "the service gave no lease (protocol v2 expected)")
        self.lease = lease
        try:
            return ports_from_wire(reply.get("ports"))
        except CodecError as exc:
            raise UnitError(self.name, f"setup reply: {exc}") from None

    def begin_step(self, t: float, dt: float, inputs: Mapping[str, np.ndarray]) -> None:
        ins = {k: np.asarray(v, dtype=float) for k, v in inputs.items()}
        self._send({"op": "step", "t": float(t), "dt": float(dt), "inputs": ins})

    def end_step(self) -> dict[str, np.ndarray]:
        out = self._recv(self.timeout_s).get("outputs")
        if not isinstance(out, dict):
            raise UnitError(self.name, "step reply holds no outputs")
        return dict(out)

    def step(self, t: float, dt: float, inputs: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        self.begin_step(t, dt, inputs)
        return self.end_step()

    def save(self) -> bytes:
        state = self.request({"op": "save"}).get("state")
        if not isinstance(state, bytes):
            raise UnitError(self.name, "save reply holds no state bytes")
        return state

    def contact_state(self) -> dict[str, np.ndarray]:
        """The remote unit's contact state (the DDA's /dda/contacts); empty arrays when the
        unit keeps none."""
        c = self.request({"op": "contacts"}).get("contacts")
        if c is None:
            return {"points": np.zeros((0, 2)), "blocks": np.zeros((0, 2), int),
                    "normal_force": np.zeros(0), "shear_force": np.zeros(0),
                    "state": np.zeros(0, int)}
        if not isinstance(c, dict):
            raise UnitError(self.name, "contacts reply is not a map")
        return dict(c)

    def restore(self, state: bytes) -> None:
        self.request({"op": "restore", "state": bytes(state)})

    def close(self) -> None:
        """Release the lease (the service is free for the next run) and the socket."""
        if self._sock is None:
            return
        try:
            if self.lease is not None:
                # a fresh socket: the old one may wait on a reply (a step in flight, a request
                # cut by Ctrl-C between its send and its bookkeeping)
                self._pending = None
                self._connect()
                self.request({"op": "close"}, min(self.timeout_s, 10.0))
        except (UnitError, zmq.ZMQError):
            pass
        finally:
            self.lease = None
            self._sock.close(0)
            self._sock = None

    def shutdown(self, timeout_s: float = 5.0) -> None:
        """Ask the service to exit (allowed to the lease holder, or to anyone when no lease
        is held)."""
        if self._sock is None:
            self._connect()
        try:
            self.request({"op": "shutdown"}, timeout_s)
        except UnitError:
            pass
