"""OpenFOAM dictionary and field files, written with foamlib: the one writer of the case's
dictionaries (case.py) and of its initial fields (case.py, turbulence.py)."""

from __future__ import annotations

from pathlib import Path

from foamlib import FoamFieldFile, FoamFile

HEADER = {"version": 2.0, "format": "ascii"}


def _words(value):
    """Multi-word entries ("Gauss linear") as the token sequences foamlib writes."""
    if isinstance(value, str) and " " in value:
        return tuple(value.split())
    if isinstance(value, dict):
        return {k: _words(v) for k, v in value.items()}
    return value


def write_dict(path: Path, cls: str, obj: str, entries: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    f = FoamFile(path)
    with f:
        f["FoamFile"] = {**HEADER, "class": cls, "object": obj}
        for k, v in entries.items():
            f[k] = _words(v)


def write_field(path: Path, cls: str, dims: list[int], internal, bcs: dict,
                empty: str = "frontAndBack") -> None:
    """One field file (0/<name>): its dimensions, internal value and a boundary condition
    per patch, the 2D front and back `empty`."""
    f = FoamFieldFile(path)
    with f:
        f["FoamFile"] = {**HEADER, "class": cls, "object": path.name}
        f.dimensions = dims
        f.internal_field = internal
        f.boundary_field = {**bcs, empty: {"type": "empty"}}
