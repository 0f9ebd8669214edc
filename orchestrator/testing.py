"""Small units that follow the Unit contract, for testing the orchestrator without the real
solvers, and a wrapper that makes a unit fail on purpose.

ToySolid: the caisson as a mass on a spring, m x'' + k x = F_x, F_x = sum p L (-n_x) over the
caisson's probes, integrated by symplectic Euler over each window (v_{n+1} = v_n + dt a,
x_{n+1} = x_n + dt v_{n+1}).

ToyFluid: hydrostatic pressure plus a Gaussian impact pulse on the seaward face and, in
two-way mode, the added-mass pressure of the water the wall pushes, p_a = -m_a a / L_face,
with the wall's acceleration a taken from the pose it is given (the same finite difference the
solid integrates). Staggered explicit coupling then gives m a_{n+1} = F - m_a a_n: the
iteration factor is -m_a / m, unstable once m_a > m (Causin, Gerbeau & Nobile 2005), while the
implicit fixed point solves (m + m_a) a = F.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from services.protocol.state import pack_state, unpack_state
from services.protocol.unit import ETA, POSE, PRESSURE, VELOCITY, Port, Ports, UnitError
from services.scene.model import Scene


def westergaard_added_mass(rho: float, depth: float) -> float:
    """Added mass per metre of a rigid vertical wall in water of depth h: 0.543 rho h^2
    (Westergaard 1933, incompressible limit), kg/m."""
    return 0.543 * rho * depth**2


def _face(scene: Scene) -> np.ndarray:
    """Probe indices on the caisson's seaward face (outward normal -x)."""
    assert scene.wall is not None
    pr = scene.probes
    return np.flatnonzero((pr.block == scene.wall.block) & (pr.normals[:, 0] < -0.9))


class ToyFluid:
    """A fluid stand-in; `added_mass` None: Westergaard's for the water against the wall."""

    def __init__(self, model: str | None = None, added_mass: float | None = None,
                 pulse_Pa: float = 2e4, pulse_t: float = 0.3, pulse_w: float = 0.1) -> None:
        self.model_name = model or "toy"
        self.added_mass = added_mass
        self.pulse = (pulse_Pa, pulse_t, pulse_w)

    def setup(self, scene: Scene) -> Ports:
        self.scene = scene
        self.rho, self.g = scene.water.density, scene.water.gravity
        self.level = scene.water.still_level
        self.pr = scene.probes
        self.face = _face(scene)
        self.L_face = float(self.pr.length[self.face].sum())
        self.wall = scene.wall.block
        self.two_way = scene.scenario.coupling.mode == "two-way"
        depth = self.level - scene.wall.y_base
        self.m_a = self.added_mass if self.added_mass is not None else westergaard_added_mass(
            self.rho, depth)
        self.x_prev = 0.0
        self.v_prev = 0.0
        n, g = self.pr.count, scene.gauges.count
        return Ports(
            inputs=(Port(POSE, (scene.n_blocks, 3), "m,m,rad"),),
            outputs=(Port(PRESSURE, (n,), "Pa"), Port(ETA, (g,), "m"),
                     Port(VELOCITY, (g, 2), "m/s")),
            info={"model": self.model_name},
        )

    def step(self, t: float, dt: float, inputs: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        te = t + dt
        y = self.pr.points[:, 1]
        p = self.rho * self.g * np.maximum(self.level - y, 0.0)
        amp, t0, w = self.pulse
        p[self.face] += amp * math.exp(-(((te - t0) / w) ** 2))
        if self.two_way:
            x = float(inputs[POSE][self.wall, 0])
            v = (x - self.x_prev) / dt
            a = (v - self.v_prev) / dt
            p[self.face] -= self.m_a * a / self.L_face
            self.x_prev, self.v_prev = x, v
        gx = self.scene.gauges.x
        eta = 0.5 * np.exp(-(((gx - 10.0 * te) / 20.0) ** 2))
        return {PRESSURE: p, ETA: eta, VELOCITY: np.zeros((gx.size, 2))}

    def save(self) -> bytes:
        return pack_state("toy-fluid", {"x": self.x_prev, "v": self.v_prev})

    def restore(self, state: bytes) -> None:
        d = unpack_state(state, "toy-fluid")
        self.x_prev, self.v_prev = d["x"], d["v"]

    def close(self) -> None:
        pass


class ToySolid:
    """A DDA stand-in: only the caisson moves, horizontally, on a spring of period `period`."""

    def __init__(self, period: float = 1.0) -> None:
        self.period = period

    def setup(self, scene: Scene) -> Ports:
        self.scene = scene
        self.pr = scene.probes
        self.wall = scene.wall.block
        self.mass = scene.blocks[self.wall].mass
        self.k = self.mass * (2 * math.pi / self.period) ** 2
        on = self.pr.block == self.wall
        self.lever = np.where(on, -self.pr.normals[:, 0] * self.pr.length, 0.0)
        w = scene.water
        p_still = w.density * w.gravity * np.maximum(w.still_level - self.pr.points[:, 1], 0.0)
        self.f_still = float(self.lever @ p_still)  # carried by the (pre-loaded) spring
        self.x = self.v = 0.0
        return Ports(
            inputs=(Port(PRESSURE, (self.pr.count,), "Pa"),),
            outputs=(Port(POSE, (scene.n_blocks, 3), "m,m,rad"),),
            info={"model": "toy-solid"},
        )

    def _pose(self) -> np.ndarray:
        pose = np.zeros((self.scene.n_blocks, 3))
        pose[self.wall, 0] = self.x
        return pose

    def step(self, t: float, dt: float, inputs: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        p = np.asarray(inputs[PRESSURE], float)
        f = float(self.lever @ p) - self.f_still
        self.v += dt * (f - self.k * self.x) / self.mass
        self.x += dt * self.v
        return {POSE: self._pose()}

    def contact_state(self) -> dict[str, np.ndarray]:
        w = self.scene.wall
        return {"points": np.array([[w.x, w.y_base], [w.x + w.width, w.y_base]]),
                "blocks": np.array([[self.wall, 1], [self.wall, 1]]),
                "normal_force": np.full(2, 0.5 * self.mass * self.scene.water.gravity),
                "shear_force": np.full(2, -0.5 * self.k * self.x),
                "state": np.array([2, 2])}

    def vertices(self) -> list[np.ndarray]:
        from orchestrator.observers.mcap_encode import placed

        pose = self._pose()
        return [placed(b.vertices, b.centroid, pose[i]) for i, b in enumerate(self.scene.blocks)]

    def save(self) -> bytes:
        return pack_state("toy-solid", {"x": self.x, "v": self.v})

    def restore(self, state: bytes) -> None:
        d = unpack_state(state, "toy-solid")
        self.x, self.v = d["x"], d["v"]

    def close(self) -> None:
        pass


class Faulty:
    """Wraps a unit; from step number `at_step` (0-based, counting every step call) it raises
    a UnitError (`mode="raise"`), puts a NaN into output `signal` (`mode="nan"`) or raises
    KeyboardInterrupt as Ctrl-C would (`mode="interrupt"`)."""

    def __init__(self, inner, name: str, at_step: int, mode: str = "raise",
                 signal: str = PRESSURE) -> None:
        self.inner, self.name, self.at_step, self.mode, self.signal = (
            inner, name, at_step, mode, signal)
        self.calls = 0

    def __getattr__(self, attr):
        return getattr(self.inner, attr)

    def setup(self, scene: Scene) -> Ports:
        return self.inner.setup(scene)

    def step(self, t, dt, inputs):
        k = self.calls
        self.calls += 1
        out = self.inner.step(t, dt, inputs)
        if k >= self.at_step:
            if self.mode == "raise":
                raise UnitError(self.name, f"injected failure at t = {t:g} s")
            if self.mode == "interrupt":
                raise KeyboardInterrupt
            out = dict(out)
            a = np.array(out[self.signal], dtype=float)
            a.flat[0] = np.nan
            out[self.signal] = a
        return out

    def save(self) -> bytes:
        return self.inner.save()

    def restore(self, state: bytes) -> None:
        self.inner.restore(state)

    def close(self) -> None:
        self.inner.close()


def check_run_log(path) -> dict[str, int]:
    """Validate a run log: every message against its channel's JSON schema, log times
    non-decreasing per topic and one message per window on the window topics. Returns the
    message count per topic; raises AssertionError with the first problem."""
    import json

    import jsonschema
    from mcap.reader import make_reader

    from orchestrator.observers.schemas import WINDOW_TOPICS

    counts: dict[str, int] = {}
    last: dict[str, int] = {}
    windows: dict[str, list[int]] = {}
    validators: dict[int, jsonschema.protocols.Validator] = {}
    with open(path, "rb") as f:
        reader = make_reader(f)
        for schema, channel, msg in reader.iter_messages(log_time_order=False):
            assert schema is not None and schema.encoding == "jsonschema", channel.topic
            assert channel.message_encoding == "json", channel.topic
            if schema.id not in validators:
                sch = json.loads(schema.data)
                jsonschema.Draft202012Validator.check_schema(sch)
                validators[schema.id] = jsonschema.Draft202012Validator(sch)
            body = json.loads(msg.data)
            err = next(iter(validators[schema.id].iter_errors(body)), None)
            assert err is None, f"{channel.topic}: {err.message if err else ''}"
            topic = channel.topic
            if topic in WINDOW_TOPICS:
                assert msg.log_time > last.get(topic, -1), f"{topic}: log time not increasing"
            assert msg.log_time >= last.get(topic, -1), f"{topic}: log time went back"
            last[topic] = msg.log_time
            counts[topic] = counts.get(topic, 0) + 1
            if topic in WINDOW_TOPICS and "window" in body:
                windows.setdefault(topic, []).append(body["window"])
    for topic, ks in windows.items():
        assert ks == list(range(len(ks))), f"{topic}: windows {ks[:5]}... not 0, 1, 2, ..."
    return counts
