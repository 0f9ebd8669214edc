"""Study: where partitioned coupling fails, as a map over mass ratio and coupling window.

A thin wrapper: the map is part (b) of `cosim study stability` (orchestrator/studies/
coupling_map.py says what it runs and what "unstable" means). This writes it where it was
written before, bench/results/stability_map.json and stability_map.png, with its runs in a
temporary folder. Never fails on time.

    .venv/bin/python bench/stability_map.py        # = cosim study stability --only coupling
"""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

from orchestrator.studies import stability
from orchestrator.studies.sweep import default_workers, local_pool


def main() -> int:
    out = Path("bench/results")
    with tempfile.TemporaryDirectory() as tmp:
        pool = local_pool(default_workers())
        try:
            stability.coupling("scenarios/paper-caisson.toml", Path(tmp), Path(tmp) / "runs",
                               pool, progress=False)
        finally:
            pool.close()
        out.mkdir(parents=True, exist_ok=True)
        shutil.copy(Path(tmp) / "coupling_map.json", out / "stability_map.json")
        shutil.copy(Path(tmp) / "coupling_map.png", out / "stability_map.png")
    print(f"wrote {out / 'stability_map.json'} and {out / 'stability_map.png'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
