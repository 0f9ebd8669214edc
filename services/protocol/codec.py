"""Wire codec for unit requests and replies (protocol v2): msgpack, with numpy arrays carried
as {"__nd__": true, "dtype", "shape", "data"} (raw little-endian bytes).

Decoding builds data only (maps, lists, numbers, strings, bytes and arrays of the dtypes
below); anything else, or an array whose dtype, shape and byte count disagree, is a
CodecError, which a service answers as a malformed request. No pickling anywhere: what a peer
sends can never run."""

from __future__ import annotations

from typing import Any

import msgpack
import numpy as np

from services.protocol.state import StateError, array_from_parts

_ND = "__nd__"
# Array dtypes on the wire: little-endian float64, int64, int32, uint8 and bool.
WIRE_DTYPES = frozenset({"<f8", "<i8", "<i4", "|u1", "|b1"})


class CodecError(ValueError):
    """Bytes that are not a well-formed protocol message."""


def _default(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        a = np.ascontiguousarray(obj)
        if a.dtype.byteorder == ">":
            a = a.astype(a.dtype.newbyteorder("<"))
        if a.dtype.str not in WIRE_DTYPES:
            if a.dtype.kind == "f":
                a = a.astype("<f8")
            elif a.dtype.kind in "iu":
                a = a.astype("<i8")
            else:
                raise TypeError(f"cannot encode an array of dtype {a.dtype}")
        return {_ND: True, "dtype": a.dtype.str, "shape": list(a.shape), "data": a.tobytes()}
    if isinstance(obj, np.generic):
        return obj.item()
    raise TypeError(f"cannot encode {type(obj).__name__}")


def _hook(obj: dict) -> Any:
    if obj.get(_ND) is True:
        if set(obj) != {_ND, "dtype", "shape", "data"}:
            raise CodecError("an array needs exactly the keys __nd__, dtype, shape, data")
        try:
            return array_from_parts(obj["dtype"], obj["shape"], obj["data"], WIRE_DTYPES)
        except StateError as exc:
            raise CodecError(str(exc)) from None
    return obj


def encode(message: Any) -> bytes:
    """Python object (dicts, lists, numbers, str, bytes, numpy arrays) -> bytes."""
    return msgpack.packb(message, default=_default, use_bin_type=True)


def decode(payload: bytes) -> Any:
    """bytes -> Python object, numpy arrays restored with their dtype and shape; CodecError for
    anything that is not a well-formed message."""
    try:
        return msgpack.unpackb(payload, object_hook=_hook, raw=False, strict_map_key=False)
    except CodecError:
        raise
    except Exception as exc:  # msgpack's errors, unhashable keys, depth, extra data
        raise CodecError(f"undecodable message ({type(exc).__name__}: {exc})") from None


def ports_to_wire(ports) -> dict:
    """Ports -> plain dict for the wire."""
    def port(p):
        return {"name": p.name, "shape": list(p.shape), "unit": p.unit,
                "description": p.description}

    return {"inputs": [port(p) for p in ports.inputs], "outputs": [port(p) for p in ports.outputs],
            "info": dict(ports.info)}


def ports_from_wire(d: Any):
    """A Ports from its wire form; CodecError when it is not one."""
    from services.protocol.unit import Port, Ports

    def port(p):
        if (not isinstance(p, dict) or not isinstance(p.get("name"), str)
                or not isinstance(p.get("shape"), list)
                or not all(isinstance(n, int) and not isinstance(n, bool) and n >= 0
                           for n in p["shape"])):
            raise CodecError(f"malformed port {p!r}")
        return Port(p["name"], tuple(p["shape"]), str(p.get("unit", "")),
                    str(p.get("description", "")))

    if (not isinstance(d, dict) or not isinstance(d.get("inputs"), list)
            or not isinstance(d.get("outputs"), list)):
        raise CodecError("malformed ports")
    info = d.get("info", {})
    if not isinstance(info, dict):
        raise CodecError("malformed ports info")
    return Ports(tuple(port(p) for p in d["inputs"]), tuple(port(p) for p in d["outputs"]),
                 {str(k): str(v) for k, v in info.items()})
