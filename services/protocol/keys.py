"""ZeroMQ CURVE keys for the unit services (pyzmq's zmq.auth certificate files).

`cosim keys DIR` writes DIR/server.key, DIR/server.key_secret, DIR/client.key,
DIR/client.key_secret and DIR/authorized_clients/client.key. A service started with
`--keys DIR` (or COSIM_KEYS_DIR=DIR) serves with the server secret key and accepts only the
clients whose public keys are in DIR/authorized_clients/; an orchestrator given the same DIR
(coupling.keys_dir or COSIM_KEYS_DIR) connects with the client secret key and checks the
server's public key, so both ends are authenticated and the traffic is encrypted.
"""

from __future__ import annotations

import os
import shutil
from dataclasses import dataclass
from pathlib import Path

ENV = "COSIM_KEYS_DIR"
FILES = ("server.key", "server.key_secret", "client.key", "client.key_secret")


class KeysError(ValueError):
    """Missing or unreadable key files; the message names the file."""


def create_keys(directory: str | Path) -> list[Path]:
    """Write a fresh server and client key pair into `directory` (created with mode 0700,
    secret files 0600). Refuses to replace keys that are already there."""
    import zmq.auth

    d = Path(directory)
    if d.exists() and not d.is_dir():
        raise KeysError(f"{d} exists and is not a folder")
    there = [f for f in (*FILES, "authorized_clients") if (d / f).exists()]
    if there:
        raise KeysError(f"{d} already holds keys ({', '.join(there)}); remove them first or "
                        "choose another folder (services and orchestrators using them would "
                        "stop connecting)")
    old = os.umask(0o077)
    try:
        d.mkdir(parents=True, exist_ok=True)
        zmq.auth.create_certificates(str(d), "server")
        zmq.auth.create_certificates(str(d), "client")
        (d / "authorized_clients").mkdir()
        shutil.copyfile(d / "client.key", d / "authorized_clients" / "client.key")
    finally:
        os.umask(old)
    return [d / f for f in FILES] + [d / "authorized_clients" / "client.key"]


def _load(path: Path, secret: bool) -> tuple[bytes, bytes | None]:
    import zmq.auth

    if not path.is_file():
        raise KeysError(f"key file {path} not found (write keys with `cosim keys DIR`)")
    try:
        public, private = zmq.auth.load_certificate(str(path))
    except (OSError, ValueError) as exc:
        raise KeysError(f"cannot read key file {path}: {exc}") from None
    if secret and not private:
        raise KeysError(f"{path} holds no secret key")
    return public, private


@dataclass(frozen=True)
class ServerKeys:
    public: bytes
    secret: bytes
    authorized: Path  # folder of the public keys of the clients allowed in


@dataclass(frozen=True)
class ClientKeys:
    public: bytes
    secret: bytes
    server: bytes  # the server's public key the client insists on


def server_keys(directory: str | Path) -> ServerKeys:
    d = Path(directory)
    public, secret = _load(d / "server.key_secret", True)
    auth = d / "authorized_clients"
    if not auth.is_dir() or not any(auth.glob("*.key")):
        raise KeysError(f"{auth} holds no client public keys (*.key): no client could connect")
    assert secret is not None
    return ServerKeys(public, secret, auth)


def client_keys(directory: str | Path) -> ClientKeys:
    d = Path(directory)
    public, secret = _load(d / "client.key_secret", True)
    server, _ = _load(d / "server.key", False)
    assert secret is not None
    return ClientKeys(public, secret, server)


def keys_dir(explicit: str | None = None) -> str | None:
    """The keys folder to use: `explicit` if given, else $COSIM_KEYS_DIR, else None."""
    return explicit or os.environ.get(ENV) or None
