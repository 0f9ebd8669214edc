"""`cosim report RUN.mcap`: PNG plots of a run (gauges, face pressure at peak force, force
history, overtopping, armour motion, initial and final blocks)."""

from __future__ import annotations

import argparse
from pathlib import Path


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("run", metavar="RUN.mcap", help="run log written by cosim run")
    p.add_argument("--out", metavar="DIR", help="output directory (default: RUN's dir/report)")


def run(args: argparse.Namespace) -> int:
    from orchestrator.cli import UserError
    from orchestrator.plots import draw_all
    from orchestrator.readback import read_run

    data = read_run(args.run)
    if data.n_windows == 0:
        raise UserError(f"{data.path} holds no completed window to plot")
    out = Path(args.out) if args.out else data.path.parent / "report"
    files = draw_all(data, out)
    for f in files:
        print(f)
    return 0
