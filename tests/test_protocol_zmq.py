"""The wire codec and the ZeroMQ unit service/client, with a small unit that integrates its
input (so save/restore and errors are observable)."""

from __future__ import annotations

import threading

import numpy as np
import pytest
from ports import free_port

from services.protocol.client import ZmqUnit
from services.protocol.codec import decode, encode, ports_from_wire, ports_to_wire
from services.protocol.server import serve
from services.protocol.state import pack_state, unpack_state
from services.protocol.unit import Port, Ports, UnitError
from services.scene import load_scene


class Accumulator:
    """x <- x + dt * u; raises when u is negative (a unit failing mid-run)."""

    def __init__(self, gain: float = 1.0) -> None:
        self.gain = gain
        self.x = np.zeros(3)

    def setup(self, scene):
        self.n = scene.n_blocks
        return Ports((Port("u", (3,), "1/s"),), (Port("x", (3,), "1"),), {"blocks": str(self.n)})

    def step(self, t, dt, inputs):
        u = np.asarray(inputs["u"])
        if (u < 0).any():
            raise ValueError("negative input")
        self.x = self.x + self.gain * dt * u
        return {"x": self.x.copy()}

    def save(self) -> bytes:
        return pack_state("acc", {"x": self.x})

    def restore(self, state: bytes) -> None:
        self.x = unpack_state(state, "acc")["x"]

    def close(self) -> None:
        pass


WINDOW_1S = ["coupling.window_s=1.0", "coupling.duration_s=10.0"]


@pytest.fixture
def served():
    endpoint = f"tcp://127.0.0.1:{free_port()}"
    ready, stop = threading.Event(), threading.Event()
    th = threading.Thread(target=serve, args=(Accumulator, "acc", endpoint, ready, stop),
                          daemon=True)
    th.start()
    assert ready.wait(5)
    yield endpoint
    stop.set()
    th.join(5)


def test_codec_round_trips_arrays_and_scalars() -> None:
    msg = {"a": np.arange(12, dtype=np.float64).reshape(3, 4), "b": np.array([1, 2], np.int32),
           "c": 1.5, "d": "text", "e": b"\x00\x01", "f": [np.float64(2.5)],
           "g": np.asfortranarray(np.ones((2, 3)))}
    out = decode(encode(msg))
    assert out["a"].shape == (3, 4) and np.array_equal(out["a"], msg["a"])
    assert out["b"].dtype == np.int32 and out["c"] == 1.5 and out["e"] == b"\x00\x01"
    assert out["f"] == [2.5] and np.array_equal(out["g"], msg["g"])
    ports = Ports((Port("pose", (9, 3), "m"),), (Port("pressure", (224,), "Pa"),), {"m": "x"})
    assert ports_from_wire(decode(encode(ports_to_wire(ports)))) == ports


def test_remote_unit_steps_saves_and_restores(served) -> None:
    scene = load_scene("scenarios/wall-flat.toml", WINDOW_1S)
    unit = ZmqUnit(served, "acc", timeout_s=5)
    ports = unit.setup(scene)
    assert ports.outputs[0].name == "x" and ports.info["blocks"] == str(scene.n_blocks)
    u = {"u": np.array([1.0, 2.0, 3.0])}
    unit.step(0.0, 0.5, u)
    state = unit.save()
    a = unit.step(0.5, 0.5, u)["x"]
    unit.restore(state)
    b = unit.step(0.5, 0.5, u)["x"]
    assert np.array_equal(a, b) and np.allclose(a, [1.0, 2.0, 3.0])
    unit.begin_step(1.0, 1.0, u)
    assert np.allclose(unit.end_step()["x"], [2.0, 4.0, 6.0])
    empty = unit.contact_state()  # this unit keeps no contacts
    assert empty["points"].shape == (0, 2) and empty["state"].size == 0
    unit.close()


def test_remote_dda_contact_state_matches_in_process() -> None:
    """/dda/contacts over the wire: the served DDA unit's contact state equals the local one."""
    from services.dda.unit import DdaUnit

    endpoint = f"tcp://127.0.0.1:{free_port()}"
    ready, stop = threading.Event(), threading.Event()
    th = threading.Thread(target=serve, args=(DdaUnit, "dda", endpoint, ready, stop), daemon=True)
    th.start()
    assert ready.wait(5)
    try:
        scene = load_scene("scenarios/paper-caisson.toml")
        remote, local = ZmqUnit(endpoint, "dda", timeout_s=60), DdaUnit()
        remote.setup(scene)
        local.setup(scene)
        p = {"pressure": np.zeros(scene.probes.count)}
        for k in range(5):
            remote.step(0.01 * k, 0.01, p)
            local.step(0.01 * k, 0.01, p)
        a, b = remote.contact_state(), local.contact_state()
        assert len(a["points"]) > 0  # the caisson and the units rest on something
        assert set(a) >= {"points", "blocks", "normal_force", "shear_force", "state"}
        for key in ("points", "blocks", "normal_force", "state"):
            assert np.array_equal(np.asarray(a[key]), np.asarray(b[key])), key
        remote.close()
    finally:
        stop.set()
        th.join(5)


def test_remote_failure_names_the_unit_and_service_survives(served) -> None:
    scene = load_scene("scenarios/wall-flat.toml", WINDOW_1S)
    unit = ZmqUnit(served, "acc", timeout_s=5)
    unit.setup(scene)
    with pytest.raises(UnitError, match=r"unit 'acc'.*negative input"):
        unit.step(0.0, 1.0, {"u": np.array([-1.0, 0.0, 0.0])})
    assert np.allclose(unit.step(0.0, 1.0, {"u": np.ones(3)})["x"], 1.0)
    unit.close()


def test_timeout_names_the_unit_and_the_client_recovers() -> None:
    endpoint = f"tcp://127.0.0.1:{free_port()}"
    unit = ZmqUnit(endpoint, "fluid", timeout_s=0.3)
    with pytest.raises(UnitError, match=r"unit 'fluid'.*no reply to 'ping' within 0.3 s"):
        unit.ping(timeout_s=0.3)
    ready, stop = threading.Event(), threading.Event()
    th = threading.Thread(target=serve, args=(Accumulator, "fluid", endpoint, ready, stop),
                          daemon=True)
    th.start()
    assert ready.wait(5)
    try:
        assert unit.ping(timeout_s=5)  # a fresh socket after the timeout works
    finally:
        unit.close()
        stop.set()
        th.join(5)
