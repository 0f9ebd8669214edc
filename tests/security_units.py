"""A unit for the service tests (importable as `security_units` from the tests folder, so a
service's worker process can load it)."""

from __future__ import annotations

import numpy as np

from services.protocol.state import pack_state, unpack_state
from services.protocol.unit import Port, Ports


class Hog:
    """Its step sums range(n) for the input n: a loop in C that holds the interpreter lock and
    never returns to Python, which is what a compiled kernel stuck in a long step looks like
    (no thread, timer or signal handler of that process can run meanwhile)."""

    def setup(self, scene) -> Ports:
        self.x = np.zeros(1)
        return Ports((Port("n", (1,), "1"),), (Port("x", (1,), "1"),), {"model": "hog"})

    def step(self, t, dt, inputs):
        n = int(np.asarray(inputs.get("n", [0.0]))[0])
        self.x = self.x + float(sum(range(n)) % 7) + dt
        return {"x": self.x.copy()}

    def save(self) -> bytes:
        return pack_state("hog", {"x": self.x})

    def restore(self, state: bytes) -> None:
        self.x = unpack_state(state, "hog")["x"]

    def close(self) -> None:
        pass
