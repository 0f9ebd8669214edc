"""Small units for transport tests (importable as `toy_units` from the tests folder)."""

from __future__ import annotations

import pickle

import numpy as np

from services.protocol.unit import Port, Ports


class Integrator:
    """Per block: pose += dt * pressure-mean; counts its steps (so rollback is visible)."""

    def setup(self, scene):
        self.nb, self.np_ = scene.n_blocks, scene.probes.count
        self.pose = np.zeros((self.nb, 3))
        self.steps = 0
        return Ports((Port("pressure", (self.np_,), "Pa"),),
                     (Port("pose", (self.nb, 3), "m"), Port("count", (1,), "1")), {"model": "toy"})

    def step(self, t, dt, inputs):
        p = np.asarray(inputs["pressure"])
        if not np.isfinite(p).all():
            raise ValueError("non-finite pressure")
        self.pose = self.pose + dt * (p.mean() if p.size else 1.0)
        self.steps += 1
        return {"pose": self.pose.copy(), "count": np.array([float(self.steps)])}

    def save(self) -> bytes:
        return pickle.dumps((self.pose, self.steps))

    def restore(self, state: bytes) -> None:
        self.pose, self.steps = pickle.loads(state)

    def close(self) -> None:
        pass
