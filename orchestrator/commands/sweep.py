"""`cosim sweep SCENARIO --vary KEY=V1,V2,...`: every combination of the varied keys as a normal
run in its own folder (DIR/<variant>/run.mcap, scenario.toml, summary.json), on a local process
pool or a Dask cluster, and one table of all of them (DIR/sweep.csv, sweep.json, sweep.parquet
when pyarrow is installed). Rerunning the same sweep reuses the variants already completed."""

from __future__ import annotations

import argparse


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", help="scenario TOML file")
    p.add_argument("--vary", metavar="KEY=V1,V2,...", action="append", default=[],
                   help="a key and its values, e.g. mound.seaward_slope=1,2,3,4 (repeatable: "
                   "every combination runs; values are TOML, commas inside [...] or quotes "
                   "do not split)")
    p.add_argument("--set", metavar="KEY=VALUE", action="append", default=[],
                   help="override a key in every variant, e.g. coupling.duration_s=5")
    p.add_argument("--fluid", metavar="MODEL", help="fluid model of every variant")
    p.add_argument("--workers", type=int, metavar="N",
                   help="cores to use (default: this machine's cores, or the Dask cluster's "
                   "threads); an OpenFOAM variant takes the fluid.processes it runs")
    p.add_argument("--dask", metavar="ADDRESS",
                   help="run on the Dask cluster whose scheduler listens at ADDRESS "
                   "(e.g. tcp://10.0.0.5:8786); workers must see the same file paths")
    p.add_argument("--out", metavar="DIR", help="sweep folder (default: out/<meta.name>-sweep)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from rich.console import Console
    from rich.markup import escape
    from rich.table import Table

    from orchestrator.cli import UserError
    from orchestrator.studies.sweep import dask_pool, default_workers, local_pool, run_sweep
    from orchestrator.studies.variants import expand, parse_axis
    from services.scene.load import load_scenario

    if not args.vary:
        raise UserError("nothing to sweep: give at least one --vary KEY=V1,V2,...")
    if args.workers is not None and args.workers < 1:
        raise UserError(f"--workers: got {args.workers}; expected a whole number >= 1")
    extra = list(args.set)
    if args.fluid:
        extra.append(f'fluid.model="{args.fluid}"')
    sc = load_scenario(args.scenario, extra)  # the shared part must be valid on its own
    axes = [parse_axis(v) for v in args.vary]
    variants = expand(axes, extra)
    out = Path(args.out) if args.out else Path("out") / f"{sc.meta.name}-sweep"
    pool = (dask_pool(args.dask, args.workers) if args.dask
            else local_pool(args.workers or default_workers()))
    try:
        res = run_sweep(args.scenario, variants, out, pool,
                        progress=False if args.no_progress else None,
                        meta={"vary": list(args.vary), "set": extra})
    finally:
        pool.close()
    console = Console()
    table = Table(title=f"{len(res.rows)} variants, {res.wall_s:.1f} s wall")
    keys = [a.key for a in axes]
    cols = [*keys, "status", "peak_force.horizontal_N_per_m", "caisson.max_sliding_m", "error"]
    for c in cols:
        table.add_column(c.replace("peak_force.horizontal_N_per_m", "peak Fx (kN/m)")
                         .replace("caisson.max_sliding_m", "sliding (m)"))
    for row in res.rows:
        cells = []
        for c in cols:
            v = row.get(c)
            if c == "peak_force.horizontal_N_per_m" and isinstance(v, float):
                v = f"{v / 1e3:.1f}"
            elif isinstance(v, float):
                v = f"{v:.4g}"
            cells.append("" if v is None else escape(str(v)))
        table.add_row(*cells)
    console.print(table)
    console.print(f"wrote {', '.join(str(p) for p in res.tables)}", highlight=False)
    return 1 if res.failed else 0
