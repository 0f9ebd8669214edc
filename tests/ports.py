"""A free loopback TCP port for the tests that start ZeroMQ services (importable as `ports`
from the tests folder, as pytest puts that folder on the path)."""

from __future__ import annotations

import socket


def free_port() -> int:
    """A port that the kernel just handed out on 127.0.0.1 and that nothing holds now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]
