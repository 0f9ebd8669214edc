"""`cosim run SCENARIO`: the coupled fluid-DDA co-simulation, logged to DIR/run.mcap, with the
resolved scenario (DIR/scenario.toml) and the headline figures (DIR/summary.json)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", help="scenario TOML file")
    p.add_argument("--out", metavar="DIR", help="output directory (default: output.dir of the "
                   "scenario, else out/<meta.name>)")
    p.add_argument("--fluid", metavar="MODEL", help="fluid model: auto, analytic, sgn, openfoam")
    p.add_argument("--coupling", metavar="SCHEME", choices=("serial", "parallel", "implicit"),
                   help="coupling scheme: serial, parallel or implicit")
    p.add_argument("--set", metavar="KEY=VALUE", action="append", default=[],
                   help="override a scenario key, e.g. coupling.duration_s=2 (repeatable)")
    p.add_argument("--blocks-every", type=int, default=1, metavar="N",
                   help="write the Foxglove block scene every N windows (default 1)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def output_dir(args_out: str | None, scenario) -> Path:
    if args_out:
        return Path(args_out)
    if scenario.output.dir:
        return Path(scenario.output.dir)
    return Path("out") / scenario.meta.name


def run(args: argparse.Namespace) -> int:
    from orchestrator.observers.mcap_log import McapLogger
    from orchestrator.observers.progress import ProgressBar
    from orchestrator.readback import read_run
    from orchestrator.runner import run_coupled
    from orchestrator.summary import summarise
    from orchestrator.transports import open_units
    from services.scene.builder import load_scene
    from services.scene.load import scenario_to_toml

    overrides = list(args.set)
    if args.fluid:
        overrides.append(f'fluid.model="{args.fluid}"')
    if args.coupling:
        overrides.append(f'coupling.scheme="{args.coupling}"')
    if args.out:  # recorded in the resolved scenario; units that write files use it too
        overrides.append(f"output.dir={json.dumps(str(args.out))}")
    scene = load_scene(args.scenario, overrides)
    sc = scene.scenario
    out = output_dir(args.out, sc)
    out.mkdir(parents=True, exist_ok=True)
    text = scenario_to_toml(sc)
    (out / "scenario.toml").write_text(text, encoding="utf-8")
    fluid, dda = open_units(sc.coupling.transport, None, settings=sc.coupling, scene=scene)
    mcap_path = out / "run.mcap"
    observers = [McapLogger(mcap_path, blocks_every=args.blocks_every)]
    if not args.no_progress:
        observers.append(ProgressBar())
    def write_summary(wall_s: float | None) -> dict:
        summary = summarise(read_run(mcap_path))
        if wall_s is not None:
            summary["wall_s"] = wall_s
        (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n",
                                          encoding="utf-8")
        return summary

    try:
        outcome = run_coupled(scene, fluid, dda, observers, scenario_text=text)
    except KeyboardInterrupt:
        if mcap_path.exists():
            write_summary(None)  # the log is finished: sum up the windows done
            print(f"cosim run: {mcap_path} and summary.json hold the completed windows",
                  file=sys.stderr)
        raise
    summary = write_summary(outcome.wall_s)
    for name, info in summary.get("units", {}).items():
        if isinstance(info, dict) and info.get("warnings"):
            print(f"cosim run: warning ({name}): {info['warnings']}", file=sys.stderr)
    st = outcome.status
    if outcome.failure is not None:
        print(f"cosim run: failed: {outcome.failure}", file=sys.stderr)
        print(f"cosim run: {mcap_path} holds the {st.windows} completed windows", file=sys.stderr)
        return 1
    pk = summary.get("peak_force", {})
    print(f"{sc.meta.name}: {st.windows} windows ({summary['simulated_s']:.3g} s simulated) "
          f"in {outcome.wall_s:.2f} s wall, {sc.coupling.scheme} {sc.coupling.mode} coupling")
    if pk:
        print(f"peak horizontal force on the caisson {pk['horizontal_N_per_m'] / 1e3:.1f} kN/m "
              f"at t = {pk['time_s']:.2f} s")
    print(f"wrote {mcap_path}, {out / 'scenario.toml'}, {out / 'summary.json'}")
    return 0
