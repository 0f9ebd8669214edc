"""`cosim dda SCENARIO`: the DDA solid alone, settling under gravity (optionally with the
hydrostatic pressure of the still water on the probe points), then a table of per-block
displacement and rotation."""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scenario", help="scenario TOML file")
    parser.add_argument("--water", choices=("static", "none"), default="static",
                        help="hydrostatic pressure p = rho g (still level - y) on the probes")
    parser.add_argument("--duration", type=float, default=5.0, help="simulated time, s")
    parser.add_argument("--window", type=float, default=0.01,
                        help="interval at which the pressure is refreshed, s")
    parser.add_argument("--set", dest="overrides", action="append", default=[],
                        metavar="KEY=VALUE", help="override a scenario key (repeatable)")


def run(args: argparse.Namespace) -> int:
    import math
    import sys
    import time

    import numpy as np
    from rich.console import Console
    from rich.table import Table

    from services.dda.loads import hydrostatic_pressure
    from services.dda.unit import DdaUnit
    from services.errors import UserError
    from services.protocol.unit import UnitError
    from services.scene.builder import load_scene

    if not args.duration > 0:
        raise UserError(f"--duration must be positive, got {args.duration}")
    if not args.window > 0:
        raise UserError(f"--window must be positive, got {args.window}")
    scene = load_scene(args.scenario, args.overrides)
    unit = DdaUnit()
    try:
        ports = unit.setup(scene)
    except UnitError as exc:
        print(f"cosim dda: failed at set-up: {exc}", file=sys.stderr)
        return 1
    if ports.info.get("warnings"):
        print(f"cosim dda: warning: {ports.info['warnings']}", file=sys.stderr)
    w = scene.water
    n = max(1, round(args.duration / args.window))
    dt = args.duration / n
    t = 0.0
    wall = time.perf_counter()
    pose = np.zeros((scene.n_blocks, 3))
    for _ in range(n):
        if args.water == "static":
            p = hydrostatic_pressure(unit.probe_points(), w.still_level, w.density, w.gravity)
        else:
            p = np.zeros(scene.probes.count)
        try:
            pose = unit.step(t, dt, {"pressure": p})["pose"]
        except UnitError as exc:
            print(f"cosim dda: failed at t = {t:.3f} s: {exc}", file=sys.stderr)
            unit.close()
            return 1
        t += dt
    wall = time.perf_counter() - wall
    stats = unit.model.stats if unit.model is not None else {}
    table = Table(title=f"DDA settling: {scene.name}, {args.duration:g} s, water={args.water}")
    for col in ("block", "kind", "fixed", "dx (m)", "dy (m)", "rotation (deg)"):
        table.add_column(col, justify="right" if col.startswith(("d", "r")) else "left")
    for i, b in enumerate(scene.blocks):
        table.add_row(b.name, b.kind, "yes" if b.fixed else "no", f"{pose[i, 0]:+.3e}",
                      f"{pose[i, 1]:+.3e}", f"{math.degrees(pose[i, 2]):+.3e}")
    console = Console()
    console.print(table)
    cs = unit.contact_state()
    states = np.bincount(cs["state"], minlength=3) if cs["state"].size else np.zeros(3, int)
    console.print(
        f"wall {wall:.2f} s for {args.duration:g} s simulated; sub-steps {stats.get('substeps')}, "
        f"cuts {stats.get('cuts')}, open-close iterations {stats.get('iterations')}; contacts "
        f"open/sliding/locked = {states[0]}/{states[1]}/{states[2]}")
    unit.close()
    return 0
