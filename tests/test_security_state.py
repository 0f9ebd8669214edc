"""Unit state is data (services/protocol/state.py): a restore never executes what it is given.

The DDA and fluid units' save() bytes are msgpack of arrays and scalars; restore() refuses
anything that is not one of the unit's own states (a pickle, random bytes, another unit's or
another scene's state, wrong dtypes or shapes, NaN, contact keys outside the model) with a
UnitError, and leaves the unit as it was. The crafted-pickle test uses a payload that would
create a file if it were ever unpickled."""

from __future__ import annotations

import os
import pickle

import numpy as np
import pytest

from services.dda.unit import DdaUnit
from services.fluid.unit import FluidUnit
from services.protocol.state import StateError, conform, pack_state, unpack_state
from services.protocol.unit import UnitError
from services.scene import load_scene

SCEN = "scenarios/paper-caisson.toml"


class _Touch:
    """Unpickling this runs `touch PATH` (what an attacker's restore payload would do)."""

    def __init__(self, path: str) -> None:
        self.path = path

    def __reduce__(self):
        return (os.system, (f"touch {self.path}",))


def crafted_pickle(path) -> bytes:
    return pickle.dumps({"model": _Touch(str(path)), "state": _Touch(str(path))})


@pytest.fixture(scope="module")
def scene():
    return load_scene(SCEN, ["coupling.duration_s=0.1", "fluid.proceed_outside_validity=true"])


def _dda(scene) -> DdaUnit:
    u = DdaUnit()
    u.setup(scene)
    p = {"pressure": np.full(scene.probes.count, 1e4)}
    for k in range(3):
        u.step(0.01 * k, 0.01, p)
    return u


def test_codec_round_trips_any_tree_of_arrays_and_scalars() -> None:
    data = {"a": np.arange(6, dtype=np.int8).reshape(2, 3), "b": [1, 2.5, None, True, "x"],
            "c": {"d": np.ones(0), "e": np.float64(0.1), "f": np.int64(7), "g": b"\x00"},
            "h": np.asfortranarray(np.arange(6.0).reshape(2, 3)),
            "i": np.arange(3, dtype=">f8"), "j": (1.0, 2.0)}
    out = unpack_state(pack_state("u", data), "u")
    assert out["a"].dtype == np.int8 and np.array_equal(out["a"], data["a"])
    assert out["b"] == [1, 2.5, None, True, "x"] and out["c"]["g"] == b"\x00"
    assert out["c"]["e"] == 0.1 and out["c"]["f"] == 7 and out["c"]["d"].shape == (0,)
    assert np.array_equal(out["h"], data["h"]) and np.array_equal(out["i"], [0.0, 1.0, 2.0])
    assert out["j"] == [1.0, 2.0]
    out["a"][0, 0] = 5  # arrays come back writable
    with pytest.raises(StateError, match="cannot be part of a unit state"):
        pack_state("u", {"x": np.array([object()])})
    with pytest.raises(StateError, match="cannot be part of a unit state"):
        pack_state("u", {"x": {1, 2}})


@pytest.mark.parametrize("blob", [b"", b"\x80\x04junk", b"\xff" * 64, b"\x93\x01\x02\x03",
                                  b"\x91" * 100000 + b"\xc0", "text", 5])
def test_decoder_refuses_what_is_not_a_state(blob) -> None:
    with pytest.raises(StateError):
        unpack_state(blob, "dda")


def test_conform_names_the_key_that_differs() -> None:
    like = {"h": np.zeros(4), "n": 3, "t": 0.0, "d": {"x": np.zeros((2, 2), np.int8)}}
    ok = {"h": np.ones(4), "n": 5, "t": 1, "d": {"x": np.ones((2, 2), np.int8)}}
    assert conform(ok, like)["t"] == 1.0
    for bad, key in [({**ok, "h": np.ones(5)}, r"\[h\] expected shape"),
                     ({**ok, "h": np.ones(4, np.float32)}, r"\[h\] expected dtype"),
                     ({**ok, "h": np.array([0, np.nan, 0, 0])}, r"\[h\] holds NaN"),
                     ({**ok, "t": float("inf")}, r"\[t\]"),
                     ({**ok, "n": "5"}, r"\[n\] expected int"),
                     ({**ok, "d": {"x": np.ones((2, 2))}}, r"\[d.x\] expected dtype"),
                     ({**ok, "z": 1}, "unexpected")]:
        with pytest.raises(StateError, match=key):
            conform(bad, like)


def test_dda_state_is_data_and_restores_bit_for_bit(scene) -> None:
    u = _dda(scene)
    blob = u.save()
    assert blob[:1] != b"\x80"  # not a pickle (protocol 2+ starts with PROTO 0x80)
    p = {"pressure": np.full(scene.probes.count, 2e4)}
    a = [u.step(0.03 + 0.01 * k, 0.01, p)["pose"] for k in range(5)]
    ca = u.contact_state()
    u.restore(blob)
    b = [u.step(0.03 + 0.01 * k, 0.01, p)["pose"] for k in range(5)]
    cb = u.contact_state()
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    assert all(np.array_equal(ca[k], cb[k]) for k in ca)


@pytest.mark.parametrize("model", ["analytic", "sgn"])
def test_fluid_state_is_data_and_restores_bit_for_bit(scene, model) -> None:
    u = FluidUnit(model)
    u.setup(scene)
    pose = {"pose": np.zeros((scene.n_blocks, 3))}
    u.step(0.0, 0.01, pose)
    blob = u.save()
    a = [u.step(0.01 * k, 0.01, pose) for k in range(1, 4)]
    u.restore(blob)
    b = [u.step(0.01 * k, 0.01, pose) for k in range(1, 4)]
    for x, y in zip(a, b, strict=True):
        assert all(np.array_equal(x[k], y[k]) for k in x)


def test_crafted_pickle_restore_runs_nothing(scene, tmp_path) -> None:
    """The payload of the issue: a pickle whose loading runs a shell command. Both units
    refuse it and the command never runs (the file it would create does not appear)."""
    target = tmp_path / "pwned"
    payload = crafted_pickle(target)
    fluid = FluidUnit("sgn")
    fluid.setup(scene)
    for unit in (_dda(scene), fluid):
        with pytest.raises(UnitError, match="restore: not a unit state"):
            unit.restore(payload)
    assert not target.exists()


def test_dda_restore_refuses_states_that_do_not_fit_and_changes_nothing(scene) -> None:
    u = _dda(scene)
    good = u.save()
    d = unpack_state(good, "dda")
    nv = u.model.verts.shape[0]

    def variant(edit) -> bytes:
        e = unpack_state(good, "dda")
        edit(e)
        return pack_state("dda", e)

    bad = {
        "other unit": pack_state("fluid", d),
        "verts shape": variant(lambda e: e["model"].update(verts=np.zeros((nv + 1, 2)))),
        "NaN velocity": variant(lambda e: e["model"]["vel"].__setitem__((1, 0), np.nan)),
        "hkey outside": variant(lambda e: e["model"].update(
            hkey=np.array([nv * nv + 5], np.int64), hstate=np.zeros(1, np.int8),
            htref=np.zeros(1), hsgn=np.zeros(1, np.int8), hbond=np.zeros(1, bool))),
        "history lengths": variant(lambda e: e["model"].update(hstate=np.zeros(99, np.int8))),
        "contact index": variant(lambda e: e["model"]["last"]["io"].__setitem__((0, 1), 10**6)),
        "huge step": variant(lambda e: e["model"].update(h=1e6)),
        "pressure size": variant(lambda e: e.update(pressure=np.zeros(3))),
        "missing key": variant(lambda e: e["model"].pop("stress")),
        "truncated": good[: len(good) // 2],
    }
    before = u.model.save()
    for why, blob in bad.items():
        with pytest.raises(UnitError, match="restore"):
            u.restore(blob)
        after = u.model.save()
        for k, v in before.items():
            if isinstance(v, np.ndarray):
                assert np.array_equal(v, after[k]), (why, k)
    u.restore(good)  # and a good one still goes in


def test_fluid_restore_refuses_another_model_or_grid(scene) -> None:
    sgn, analytic = FluidUnit("sgn"), FluidUnit("analytic")
    sgn.setup(scene)
    analytic.setup(scene)
    with pytest.raises(UnitError, match="model 'analytic' cannot be restored into 'sgn'"):
        sgn.restore(analytic.save())
    d = unpack_state(sgn.save(), "fluid")
    d["state"]["h"] = d["state"]["h"][:-1]
    with pytest.raises(UnitError, match=r"\[state.h\] expected shape|\[h\] expected shape"):
        sgn.restore(pack_state("fluid", d))
