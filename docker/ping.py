"""`python docker/ping.py ENDPOINT`: exit 0 when the unit service at ENDPOINT answers a
protocol `ping` within the timeout, 1 otherwise (the compose healthcheck).

With CURVE keys (env COSIM_KEYS_DIR, or --keys DIR: DIR/client.key_secret and DIR/server.key
as `cosim keys DIR` writes them) the ping is authenticated like the orchestrator's requests;
without keys it is plain TCP. One request, one reply, a timeout, nothing else.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import msgpack
import zmq
import zmq.auth


def ping(endpoint: str, keys: str | None, timeout_s: float) -> str:
    """The service's name; raises RuntimeError when it does not answer.

    With keys, a CURVE handshake the service does not answer (a service of protocol 1, which
    serves plain TCP) is followed by one plain ping: liveness only, no data crosses."""
    if keys:
        try:
            return _ping(endpoint, keys, timeout_s)
        except RuntimeError:
            return _ping(endpoint, None, timeout_s) + " (plain TCP: it does not speak CURVE)"
    return _ping(endpoint, None, timeout_s)


def _ping(endpoint: str, keys: str | None, timeout_s: float) -> str:
    ctx = zmq.Context.instance()
    sock = ctx.socket(zmq.REQ)
    sock.setsockopt(zmq.LINGER, 0)
    try:
        if keys:
            pub, sec = zmq.auth.load_certificate(Path(keys) / "client.key_secret")
            server, _ = zmq.auth.load_certificate(Path(keys) / "server.key")
            sock.curve_publickey, sock.curve_secretkey, sock.curve_serverkey = pub, sec, server
        sock.connect(endpoint)
        sock.send(msgpack.packb({"op": "ping"}))
        if not sock.poll(int(timeout_s * 1000)):
            raise RuntimeError(f"no reply within {timeout_s:g} s")
        reply = msgpack.unpackb(sock.recv(), raw=False)
        if not isinstance(reply, dict) or not reply.get("ok"):
            raise RuntimeError(f"refused: {reply!r:.200}")
        return str(reply.get("name", "?"))
    finally:
        sock.close(0)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python docker/ping.py", description=__doc__)
    p.add_argument("endpoint")
    p.add_argument("--keys", default=os.environ.get("COSIM_KEYS_DIR") or None)
    p.add_argument("--timeout", type=float, default=3.0)
    args = p.parse_args(argv)
    try:
        name = ping(args.endpoint, args.keys, args.timeout)
    except (RuntimeError, OSError, zmq.ZMQError, ValueError) as exc:
        print(f"ping {args.endpoint}: {exc}", file=sys.stderr)
        return 1
    print(f"{name} at {args.endpoint}: ok")
    return 0


if __name__ == "__main__":
    sys.exit(main())
