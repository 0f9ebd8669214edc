"""Where OpenFOAM is and how to call it: Debian's `openfoam` package (v1912, ESI).

Every OpenFOAM tool needs WM_PROJECT_DIR (else "Could not find mandatory etc entry
'controlDict'", FACTS.md); the binaries are in /usr/bin.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

PROJECT_DIR = Path(os.environ.get("BREAKWATER_OPENFOAM_DIR", "/usr/share/openfoam"))


def foam_env() -> dict[str, str]:
    """The process environment for OpenFOAM tools."""
    env = dict(os.environ)
    env["WM_PROJECT_DIR"] = str(PROJECT_DIR)
    env.setdefault("OMPI_ALLOW_RUN_AS_ROOT", "1")
    env.setdefault("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1")
    env.setdefault("OMPI_MCA_btl_vader_single_copy_mechanism", "none")
    return env


def unavailable_reason() -> str | None:
    """None when interFoam can run here, else why not (for a clear error)."""
    missing = [t for t in ("blockMesh", "interFoam", "postProcess") if shutil.which(t) is None]
    if missing:
        return (f"OpenFOAM tools not found ({', '.join(missing)}): install Debian's package "
                "with `apt-get install -y openfoam`")
    if not (PROJECT_DIR / "etc" / "controlDict").exists():
        return f"OpenFOAM's etc/controlDict not found under {PROJECT_DIR} (WM_PROJECT_DIR)"
    return None


def run_tool(args: list[str], case: Path, log_name: str, timeout_s: float = 600.0) -> None:
    """Run one OpenFOAM utility in `case`, logging to case/log.<name>; raise on failure."""
    log = case / f"log.{log_name}"
    with open(log, "w") as fh:
        proc = subprocess.run(args, cwd=case, env=foam_env(), stdout=fh,
                              stderr=subprocess.STDOUT, timeout=timeout_s, check=False)
    if proc.returncode != 0:
        tail = "\n".join(log.read_text(errors="replace").splitlines()[-15:])
        raise RuntimeError(f"{args[0]} failed (exit {proc.returncode}) in {case}:\n{tail}")
