"""Where a run may write, and what it may delete.

Names from a scenario that become paths (meta.name) are sanitised; relative paths from a
scenario (fluid.openfoam_case_dir) stay inside the run's output folder; and a directory is
deleted only when it carries the marker file the tool wrote when it made it, so a scenario can
never make the tool remove a folder it did not create."""

from __future__ import annotations

import re
import shutil
from pathlib import Path, PurePath

from services.scene.errors import ScenarioError

MARKER = ".cosim-made"
_MARKER_TEXT = ("made by breakwater-cosim; the tool deletes this folder (and only folders "
                "holding this file) when it writes a new one in its place\n")
_UNSAFE = re.compile(r"[^A-Za-z0-9._-]+")


def safe_name(name: str) -> str:
    """`name` as one path component: letters, digits, '.', '_' and '-' only, no leading dot
    (so no '..', no hidden file, no separator); 'run' when nothing is left."""
    s = _UNSAFE.sub("_", name).lstrip(".")
    return s[:120] or "run"


def default_output_dir(output_dir: str, name: str) -> Path:
    """The run's output folder: output.dir when given, else out/<sanitised meta.name>."""
    return Path(output_dir) if output_dir else Path("out") / safe_name(name)


def inside(base: Path, rel: str, key: str) -> Path:
    """`base / rel` for a relative path `rel` that stays inside `base` (no absolute path, no
    '..'); ScenarioError naming `key` otherwise."""
    p = PurePath(rel)
    if p.is_absolute() or rel.startswith("~") or ".." in p.parts or not p.parts:
        raise ScenarioError(key, f"got {rel!r}; expected a relative path inside the run's "
                            f"output folder {str(base)!r} (no absolute path, no '..')")
    out = Path(base) / p
    try:
        out.resolve().relative_to(Path(base).resolve())
    except ValueError:
        raise ScenarioError(key, f"got {rel!r}, which leads outside the run's output folder "
                            f"{str(base)!r} (through a symbolic link)") from None
    return out


def is_marked(path: Path) -> bool:
    """`path` is a real directory (not a link) that holds the tool's marker file."""
    return path.is_dir() and not path.is_symlink() and (path / MARKER).is_file()


def fresh_dir(path: Path, key: str) -> Path:
    """An empty directory at `path` carrying the marker. What exists there is removed only if
    the tool made it (marked) or it is an empty directory; anything else is refused with a
    ScenarioError naming `key`, and left as it is."""
    path = Path(path)
    if path.is_symlink() or (path.exists() and not path.is_dir()):
        raise ScenarioError(key, f"{str(path)!r} exists and is not a folder the tool made; "
                            "refusing to replace it (choose another path)")
    if path.exists():
        if is_marked(path):
            shutil.rmtree(path)
        elif any(path.iterdir()):
            raise ScenarioError(
                key, f"{str(path)!r} exists, is not empty and was not made by cosim (it holds "
                f"no {MARKER} file): refusing to delete it; choose another folder or empty it "
                "yourself")
    try:
        path.mkdir(parents=True, exist_ok=True)
        (path / MARKER).write_text(_MARKER_TEXT, encoding="utf-8")
    except OSError as exc:
        raise ScenarioError(key, f"cannot create {str(path)!r}: {exc.strerror or exc}") from None
    return path
