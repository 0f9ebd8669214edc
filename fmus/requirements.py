"""The third-party packages the Python FMUs' code imports (what a host Python needs).

Found by reading the import statements of every module the FMU ships (ast, not running it),
dropping the standard library and the packages that travel inside the FMU (the project's own
and pythonfmu's), and naming each remaining top-level module's distribution and the version
installed here (the one the FMU was built and tested with).
"""

from __future__ import annotations

import ast
import sys
from collections.abc import Iterable
from importlib import metadata
from pathlib import Path

SHIPPED = frozenset({"services", "fmus", "pythonfmu"})


def imported_modules(files: Iterable[Path], root: Path | None = None) -> dict[str, list[str]]:
    """Top-level names of the absolute imports in these Python files -> the files (relative
    to `root`) that import them."""
    names: dict[str, list[str]] = {}
    for f in files:
        f = Path(f)
        rel = f.relative_to(root).as_posix() if root is not None else f.as_posix()
        tree = ast.parse(f.read_text(encoding="utf-8"), str(f))
        for node in ast.walk(tree):
            found: list[str] = []
            if isinstance(node, ast.Import):
                found = [a.name.partition(".")[0] for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                found = [node.module.partition(".")[0]]
            for m in found:
                users = names.setdefault(m, [])
                if rel not in users:
                    users.append(rel)
    return names


def requirements(files: Iterable[Path], root: Path | None = None) -> list[str]:
    """`distribution==version  # imported by ...` lines for the third-party imports of
    `files`, sorted by name."""
    mods = imported_modules(files, root)
    skip = SHIPPED | set(sys.stdlib_module_names) | {"__future__"}
    dists = metadata.packages_distributions()
    lines: dict[str, str] = {}
    for m, users in mods.items():
        if m in skip:
            continue
        for dist in dists.get(m, [m]):
            try:
                req = f"{dist}=={metadata.version(dist)}"
            except metadata.PackageNotFoundError:
                req = dist  # imported but not installed here (e.g. an optional model's)
            more = f" and {len(users) - 1} more" if len(users) > 1 else ""
            lines[dist.lower()] = f"{req}  # imported by {users[0]}{more}"
    return [lines[k] for k in sorted(lines)]
