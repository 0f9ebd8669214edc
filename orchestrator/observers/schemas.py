"""JSON Schemas of the MCAP channels (draft 2020-12). Every message the logger writes is valid
against its channel's schema (tests check it with jsonschema)."""

from __future__ import annotations

from typing import Any

NUM: dict[str, Any] = {"type": "number"}
INT: dict[str, Any] = {"type": "integer"}
STR: dict[str, Any] = {"type": "string"}


def arr(items: dict[str, Any], n: int | None = None) -> dict[str, Any]:
    s: dict[str, Any] = {"type": "array", "items": items}
    if n is not None:
        s["minItems"] = s["maxItems"] = n
    return s


XY = arr(NUM, 2)


def obj(props: dict[str, Any], title: str = "", required: list[str] | None = None) -> dict:
    s: dict[str, Any] = {"type": "object", "properties": props,
                         "required": list(props) if required is None else required}
    if title:
        s["title"] = title
    return s


def _window(title: str, props: dict[str, Any]) -> dict[str, Any]:
    base = {"window": INT, "t": {**NUM, "description": "simulated time at the window end, s"}}
    return {"$schema": "https://json-schema.org/draft/2020-12/schema",
            **obj({**base, **props}, title)}


SCENE = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    **obj({
        "name": STR,
        "scenario_toml": {**STR, "description": "the resolved scenario, TOML"},
        "n_windows": INT,
        "window_s": NUM,
        "scheme": STR,
        "mode": STR,
        "units": {"type": "object"},
        "still_level": NUM,
        "blocks": arr(obj({"name": STR, "kind": STR, "fixed": {"type": "boolean"},
                           "mass": NUM, "centroid": XY, "vertices": arr(XY)})),
        "probes": obj({"points": arr(XY), "normals": arr(XY), "block": arr(INT),
                       "edge": arr(INT), "length": arr(NUM)}),
        "gauges": obj({"names": arr(STR), "x": arr(NUM)}),
        "wall": {"oneOf": [{"type": "null"}, obj({"block": INT, "x": NUM, "y_base": NUM,
                                                  "y_top": NUM, "width": NUM})]},
        "bed": arr(XY),
    }, "cosim.Scene"),
}

PRESSURE = _window("cosim.Pressure", {"pressure": {**arr(NUM), "description": "Pa at probes"}})
ETA = _window("cosim.Gauges", {"eta": arr(NUM), "velocity": arr(XY)})
POSE = _window("cosim.Pose", {"pose": {**arr(arr(NUM, 3)),
                                       "description": "dx (m), dy (m), rotation (rad)"}})
CONTACTS = _window("cosim.Contacts", {
    "points": arr(XY), "blocks": arr(arr(INT, 2)), "normal_force": arr(NUM),
    "shear_force": arr(NUM), "state": arr({"enum": [0, 1, 2]}),
})
# Optional, from a DDA unit with bonds (concrete between units): each contact's bond id (-1
# none) and the bonds made.
CONTACTS["properties"]["bond"] = {**arr(INT), "description": "bond id of each contact, -1: none"}
CONTACTS["properties"]["bonds"] = obj({
    "blocks": arr(arr(INT, 2)), "length": {**arr(NUM), "description": "bond length, m"},
    "made_t": {**arr(NUM), "description": "time the bond was made, s"},
    "failed_t": {**arr(NUM), "description": "time the bond failed, s; -1 while intact"},
    "mode": {**arr({"enum": [0, 1, 2, 3]}),
             "description": "0 intact, 1 tension, 2 shear, 3 lost (out of the contact range)"},
})
WINDOW = _window("cosim.CouplingWindow", {
    "t_start": NUM, "dt": NUM, "iterations": INT, "residual_pose": NUM,
    "residual_pressure": NUM, "converged": {"type": "boolean"}, "pressure_from_window": INT,
    "wall_s": obj({
        "fluid": {**NUM, "description": "wall time in the fluid unit's step calls, s"},
        "dda": {**NUM, "description": "wall time in the DDA unit's step calls, s"},
        "save_restore": {**NUM, "description": "units' save and restore (implicit), s"},
        "orchestrator": {**NUM, "description": "the rest of the window: guards, coupling "
                         "algorithm, contact query, and the observers' handling of the "
                         "previous window (logging happens after a window is accepted), s"},
    }),
})
STATUS = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    **obj({"status": {"enum": ["completed", "failed", "interrupted"]}, "windows": INT,
           "message": STR, "unit": STR, "signal": STR, "window": INT, "wall_s": NUM},
          "cosim.RunStatus"),
}

# Foxglove's SceneUpdate, JSON flavour (https://docs.foxglove.dev/docs/visualization/
# message-schemas/scene-update); only line primitives are filled, the other lists are empty.
_TIME = obj({"sec": INT, "nsec": INT})
_VEC3 = obj({"x": NUM, "y": NUM, "z": NUM})
_QUAT = obj({"x": NUM, "y": NUM, "z": NUM, "w": NUM})
_COLOR = obj({"r": NUM, "g": NUM, "b": NUM, "a": NUM})
_LINE = obj({
    "type": {"enum": [0, 1, 2], "description": "0 LINE_STRIP, 1 LINE_LOOP, 2 LINE_LIST"},
    "pose": obj({"position": _VEC3, "orientation": _QUAT}),
    "thickness": NUM, "scale_invariant": {"type": "boolean"}, "points": arr(_VEC3),
    "color": _COLOR, "colors": arr(_COLOR), "indices": arr(INT),
})
_ENTITY = obj({
    "timestamp": _TIME, "frame_id": STR, "id": STR, "lifetime": _TIME,
    "frame_locked": {"type": "boolean"}, "metadata": arr(obj({"key": STR, "value": STR})),
    "arrows": arr({}), "cubes": arr({}), "spheres": arr({}), "cylinders": arr({}),
    "lines": arr(_LINE), "triangles": arr({}), "texts": arr({}), "models": arr({}),
})
SCENE_UPDATE = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    **obj({"deletions": arr({}), "entities": arr(_ENTITY)}, "foxglove.SceneUpdate"),
}

# topic -> (schema name, schema)
CHANNELS: dict[str, tuple[str, dict[str, Any]]] = {
    "/scene": ("cosim.Scene", SCENE),
    "/scene/geometry": ("foxglove.SceneUpdate", SCENE_UPDATE),
    "/fluid/pressure": ("cosim.Pressure", PRESSURE),
    "/fluid/eta": ("cosim.Gauges", ETA),
    "/dda/pose": ("cosim.Pose", POSE),
    "/dda/contacts": ("cosim.Contacts", CONTACTS),
    "/dda/blocks": ("foxglove.SceneUpdate", SCENE_UPDATE),
    "/coupling/window": ("cosim.CouplingWindow", WINDOW),
    "/run/status": ("cosim.RunStatus", STATUS),
}
WINDOW_TOPICS = ("/fluid/pressure", "/fluid/eta", "/dda/pose", "/dda/contacts", "/dda/blocks",
                 "/coupling/window")
