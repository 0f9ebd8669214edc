"""Wire codec for unit requests and replies: msgpack with numpy arrays carried as raw
little-endian bytes plus dtype and shape (no pickling: a service never unpickles)."""

from __future__ import annotations

from typing import Any

import msgpack
import numpy as np

_ND = "__nd__"


def _default(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        a = np.ascontiguousarray(obj)
        if a.dtype.byteorder == ">":
            a = a.astype(a.dtype.newbyteorder("<"))
        return {_ND: True, "dtype": a.dtype.str, "shape": list(a.shape), "data": a.tobytes()}
    if isinstance(obj, np.generic):
        return obj.item()
    raise TypeError(f"cannot encode {type(obj).__name__}")


def _hook(obj: dict) -> Any:
    if obj.get(_ND) is True:
        return np.frombuffer(obj["data"], dtype=np.dtype(obj["dtype"])).reshape(obj["shape"]).copy()
    return obj


def encode(message: Any) -> bytes:
    """Python object (dicts, lists, numbers, str, bytes, numpy arrays) -> bytes."""
    return msgpack.packb(message, default=_default, use_bin_type=True)


def decode(payload: bytes) -> Any:
    """bytes -> Python object, numpy arrays restored with their dtype and shape."""
    return msgpack.unpackb(payload, object_hook=_hook, raw=False, strict_map_key=False)


def ports_to_wire(ports) -> dict:
    """Ports -> plain dict for the wire."""
    def port(p):
        return {"name": p.name, "shape": list(p.shape), "unit": p.unit,
                "description": p.description}

    return {"inputs": [port(p) for p in ports.inputs], "outputs": [port(p) for p in ports.outputs],
            "info": dict(ports.info)}


def ports_from_wire(d: dict):
    from services.protocol.unit import Port, Ports

    def port(p):
        return Port(p["name"], tuple(p["shape"]), p["unit"], p.get("description", ""))

    return Ports(tuple(port(p) for p in d["inputs"]), tuple(port(p) for p in d["outputs"]),
                 dict(d.get("info", {})))
