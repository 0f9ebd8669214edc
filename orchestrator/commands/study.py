"""`cosim study stability|paper`: studies built from many runs (through the sweep engine, so a
rerun reuses what is done).

- `stability`: maps of where the methods fail, each a PNG + JSON in --out: (a) DDA time step x
  penalty in still water and under a recorded SGN wave load, (b) serial / implicit coupling x
  mass ratio x window, (c) the coupling window against the wave's time scale.
- `paper`: the paper's section 4 beside our numbers, as a Markdown report with PNGs."""

from __future__ import annotations

import argparse


def _common(p: argparse.ArgumentParser, default_out: str) -> None:
    p.add_argument("--out", metavar="DIR", default=default_out,
                   help=f"where the figures, JSON and report go (default {default_out})")
    p.add_argument("--work", metavar="DIR",
                   help="where the runs go (default: DIR/runs); reused on a rerun")
    p.add_argument("--workers", type=int, metavar="N", help="cores to use (default: all)")
    p.add_argument("--dask", metavar="ADDRESS", help="run on this Dask scheduler instead")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")


def add_arguments(p: argparse.ArgumentParser) -> None:
    sub = p.add_subparsers(dest="study", metavar="STUDY", required=True)
    s = sub.add_parser("stability", help="maps of where the DDA and the coupling fail",
                       description="maps of where the DDA and the coupling fail")
    _common(s, "out/study-stability")
    s.add_argument("--only", metavar="PARTS", default=",".join(("dda", "coupling", "window")),
                   help="comma-separated parts to run: dda, coupling, window (default: all)")
    s.add_argument("--scenario", default="scenarios/paper-caisson.toml",
                   help="scene of the DDA map and the window study (default: the paper's)")
    q = sub.add_parser("paper", help="the paper's section 4 beside our numbers (Markdown)",
                       description="the paper's section 4 beside our numbers (Markdown)")
    _common(q, "out/study-paper")
    q.add_argument("--resolution", choices=("coarse", "medium"), default="coarse",
                   help="fluid resolution of the runs (default coarse)")
    q.add_argument("--fluid", metavar="MODEL", default="auto",
                   help="fluid model of every run (default auto)")
    q.add_argument("--scenario", default="scenarios/paper-caisson.toml",
                   help="the base scene (default: the paper's)")
    q.add_argument("--set", metavar="KEY=VALUE", action="append", default=[],
                   help="override a key in every run (e.g. coupling.duration_s=20)")
    q.add_argument("--only", metavar="SECTIONS", default="iwh,sd,cohesion,tke",
                   help="comma-separated sections: iwh, sd, cohesion, tke (default: all)")


def _pool(args: argparse.Namespace):
    from orchestrator.cli import UserError
    from orchestrator.studies.sweep import dask_pool, default_workers, local_pool

    if args.workers is not None and args.workers < 1:
        raise UserError(f"--workers: got {args.workers}; expected a whole number >= 1")
    if args.dask:
        return dask_pool(args.dask, args.workers)
    return local_pool(args.workers or default_workers())


def run(args: argparse.Namespace) -> int:
    import shlex
    import sys
    import time
    from pathlib import Path

    from orchestrator.cli import UserError

    out = Path(args.out)
    work = Path(args.work) if args.work else out / "runs"
    progress = False if args.no_progress else None
    command = "cosim " + " ".join(shlex.quote(a) for a in sys.argv[1:]) if sys.argv[1:] else ""
    if args.study == "stability":
        from orchestrator.studies import stability

        parts = [s.strip() for s in args.only.split(",") if s.strip()]
        bad = [s for s in parts if s not in stability.PARTS]
        if bad or not parts:
            raise UserError(f"--only: got {args.only!r}; expected some of "
                            f"{', '.join(stability.PARTS)}")
        fns = {"dda": stability.dda_maps, "coupling": stability.coupling,
               "window": stability.window}
        walls: dict[str, float] = {}
        pool = _pool(args)
        try:
            for part in parts:
                t1 = time.perf_counter()
                fns[part](args.scenario, out, work, pool, progress=progress)
                walls[part] = time.perf_counter() - t1
        finally:
            pool.close()
        stability.write_index(out, walls, command, pool.label)
        print(f"wrote {out}")
        return 0
    from orchestrator.studies import paper

    sections = tuple(x.strip() for x in args.only.split(",") if x.strip())
    bad = [x for x in sections if x not in paper.SECTIONS]
    if bad or not sections:
        raise UserError(f"--only: got {args.only!r}; expected some of "
                        f"{', '.join(paper.SECTIONS)}")
    pool = _pool(args)
    try:
        report = paper.make_report(args.scenario, out, work, pool, resolution=args.resolution,
                                   fluid=args.fluid, extra=list(args.set), progress=progress,
                                   command=command, sections=sections)
    finally:
        pool.close()
    print(f"wrote {report}")
    return 0
