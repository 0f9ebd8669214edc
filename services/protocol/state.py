"""Unit state as data: the bytes a unit's `save()` returns and `restore()` accepts.

A state is a tree of dicts (str keys), lists, None, bool, int, float, str, bytes and numpy
arrays of plain numeric dtypes, packed with msgpack; arrays travel as raw little-endian bytes
with their dtype and shape, so a restore is bit for bit. Nothing in a state can execute: the
decoder builds only those types (no pickle, whose loads runs whatever the bytes name), and
refuses anything else with StateError. The same bytes are used in-process (implicit
coupling's rollback), inside an FMU and over the wire, so a state crafted by a peer can do no
more than a wrong state can: `conform` then checks it against the unit's own layout (keys,
dtypes, shapes, finite values) before a unit takes it over.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from typing import Any

import msgpack
import numpy as np

FORMAT = "cosim-state"
VERSION = 1
_ARRAY_EXT = 1
# Plain numeric dtypes a state may hold (booleans, integers, floats), little-endian.
STATE_DTYPES = frozenset({"|b1", "|i1", "<i2", "<i4", "<i8", "|u1", "<u2", "<u4", "<u8",
                          "<f4", "<f8"})
MAX_STATE_BYTES = 1 << 30


class StateError(ValueError):
    """Bytes that are not a unit state of the expected layout; the message names the key."""


def _little(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a)
    if a.dtype.byteorder == ">":
        a = a.astype(a.dtype.newbyteorder("<"))
    return a


def _default(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        a = _little(obj)
        if a.dtype.str not in STATE_DTYPES:
            raise StateError(f"array of dtype {a.dtype} cannot be part of a unit state")
        return msgpack.ExtType(_ARRAY_EXT, msgpack.packb(
            [a.dtype.str, list(a.shape), a.tobytes()], use_bin_type=True))
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, tuple):
        return list(obj)
    raise StateError(f"a {type(obj).__name__} cannot be part of a unit state")


def array_from_parts(dtype: Any, shape: Any, data: Any, allowed: Iterable[str]) -> np.ndarray:
    """A writable array from (dtype string, shape list, raw bytes), each checked."""
    if not isinstance(dtype, str) or dtype not in allowed:
        raise StateError(f"array dtype {dtype!r} is not one of {sorted(allowed)}")
    if (not isinstance(shape, list) or len(shape) > 32
            or not all(isinstance(n, int) and not isinstance(n, bool) and n >= 0
                       for n in shape)):
        raise StateError(f"array shape {shape!r} is not a list of non-negative integers")
    if not isinstance(data, bytes):
        raise StateError("array data is not bytes")
    dt = np.dtype(dtype)
    if math.prod(shape) * dt.itemsize != len(data):
        raise StateError(f"array of shape {shape} and dtype {dtype} needs "
                         f"{math.prod(shape) * dt.itemsize} bytes, got {len(data)}")
    return np.frombuffer(data, dtype=dt).reshape(shape).copy()


def _ext_hook(code: int, data: bytes) -> Any:
    if code != _ARRAY_EXT:
        raise StateError(f"unknown msgpack extension type {code}")
    parts = msgpack.unpackb(data, raw=False, use_list=True)
    if not isinstance(parts, list) or len(parts) != 3:
        raise StateError("malformed array in the state")
    return array_from_parts(*parts, allowed=STATE_DTYPES)


def _check_keys(obj: Any, depth: int = 0) -> None:
    if depth > 64:
        raise StateError("the state is nested more than 64 levels deep")
    if isinstance(obj, dict):
        for k, v in obj.items():
            if not isinstance(k, str):
                raise StateError(f"state key {k!r} is not a string")
            _check_keys(v, depth + 1)
    elif isinstance(obj, list):
        for v in obj:
            _check_keys(v, depth + 1)


def pack_state(unit: str, data: Mapping[str, Any]) -> bytes:
    """`data` (a dict of arrays, scalars, nested dicts and lists) as the state of `unit`."""
    return msgpack.packb({"format": FORMAT, "version": VERSION, "unit": unit, "data": data},
                         default=_default, use_bin_type=True, strict_types=False)


def unpack_state(blob: Any, unit: str) -> dict[str, Any]:
    """The data of a state packed by `pack_state(unit, ...)`; StateError for anything else."""
    if isinstance(blob, bytearray | memoryview):
        blob = bytes(blob)
    if not isinstance(blob, bytes):
        raise StateError(f"a unit state is bytes, got {type(blob).__name__}")
    if len(blob) > MAX_STATE_BYTES:
        raise StateError(f"a state of {len(blob)} bytes is larger than {MAX_STATE_BYTES}")
    try:
        obj = msgpack.unpackb(blob, raw=False, use_list=True, ext_hook=_ext_hook,
                              strict_map_key=False)
    except StateError:
        raise
    except Exception as exc:  # msgpack's own errors, unhashable keys, extra data, depth
        raise StateError(f"not a unit state ({type(exc).__name__}: {exc})") from None
    if not isinstance(obj, dict) or obj.get("format") != FORMAT:
        raise StateError("not a unit state (no cosim-state header)")
    if obj.get("version") != VERSION:
        raise StateError(f"state format version {obj.get('version')!r}; expected {VERSION}")
    if obj.get("unit") != unit:
        raise StateError(f"a state of unit {obj.get('unit')!r} cannot be restored into {unit!r}")
    data = obj.get("data")
    if not isinstance(data, dict):
        raise StateError("the state holds no data map")
    _check_keys(data)
    return data


# ---- checking a decoded state against a unit's own layout ---------------------------------
def _kind(v: Any) -> str:
    if isinstance(v, bool | np.bool_):
        return "bool"
    if isinstance(v, int | np.integer):
        return "int"
    if isinstance(v, float | np.floating):
        return "float"
    if isinstance(v, np.ndarray):
        return "array"
    if isinstance(v, dict):
        return "dict"
    if isinstance(v, list | tuple):
        return "list"
    if v is None:
        return "none"
    return type(v).__name__


def check_array(value: Any, key: str, dtype: Any, shape: tuple[int | None, ...] | None = None,
                finite: bool = True) -> np.ndarray:
    """`value` as an array of exactly `dtype` and `shape` (None: any length on that axis)."""
    if not isinstance(value, np.ndarray):
        raise StateError(f"[{key}] expected an array, got {_kind(value)}")
    if value.dtype != np.dtype(dtype):
        raise StateError(f"[{key}] expected dtype {np.dtype(dtype)}, got {value.dtype}")
    if shape is not None:
        if value.ndim != len(shape) or any(
                s is not None and n != s for n, s in zip(value.shape, shape, strict=True)):
            want = tuple("any" if s is None else s for s in shape)
            raise StateError(f"[{key}] expected shape {want}, got {value.shape}")
    if finite and value.dtype.kind == "f" and not np.all(np.isfinite(value)):
        raise StateError(f"[{key}] holds NaN or Inf")
    return value


def check_float(value: Any, key: str, lo: float = -math.inf, hi: float = math.inf) -> float:
    """A finite float in [lo, hi] (an int is taken as the float it equals)."""
    if _kind(value) not in ("float", "int"):
        raise StateError(f"[{key}] expected a number, got {_kind(value)}")
    x = float(value)
    if not math.isfinite(x) or not lo <= x <= hi:
        raise StateError(f"[{key}] got {x!r}; expected a finite number in [{lo:g}, {hi:g}]")
    return x


def conform(value: Any, like: Any, key: str = "",
            free_length: Iterable[str] = ()) -> Any:
    """`value` checked against `like`, the unit's current state of the same layout: the same
    dict keys, list lengths and scalar kinds, arrays of the same dtype and shape (keys listed
    in `free_length`, as dotted paths, may differ in their first axis), finite floats. Returns
    `value` with its arrays writable (they are fresh copies from the decoder)."""
    free = set(free_length)
    kind, want = _kind(value), _kind(like)
    where = f"[{key}] " if key else ""
    if want == "dict":
        if kind != "dict":
            raise StateError(f"{where}expected a map, got {kind}")
        missing, extra = set(like) - set(value), set(value) - set(like)
        if missing or extra:
            raise StateError(f"{where}keys differ from the unit's state (missing "
                             f"{sorted(missing)}, unexpected {sorted(extra)})")
        return {k: conform(value[k], like[k], f"{key}.{k}" if key else k, free) for k in like}
    if want == "list":
        if kind != "list" or len(value) != len(like):
            raise StateError(f"[{key}] expected a list of {len(like)} items")
        return [conform(v, w, f"{key}[{i}]", free) for i, (v, w) in
                enumerate(zip(value, like, strict=True))]
    if want == "array":
        shape = tuple(like.shape)
        if key in free and shape:
            shape = (None, *shape[1:])
        return check_array(value, key, like.dtype, shape)
    if want == "float":
        return check_float(value, key)
    if want != kind:
        raise StateError(f"[{key}] expected {want}, got {kind}")
    return value
