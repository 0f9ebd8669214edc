"""`cosim run SCENARIO`: the coupled fluid-DDA co-simulation, logged to DIR/run.mcap, with the
resolved scenario (DIR/scenario.toml) and the headline figures (DIR/summary.json).

Outputs are never lost: a folder that already holds a run is refused unless --overwrite is
given, and a refused run (a bad scenario, a unit or service that refuses it, a busy service)
leaves the folder as it found it. The log is written as run.mcap.partial and renamed when
finished, so an older run.mcap stays until the new one is complete. Ctrl-C, SIGTERM, SIGHUP
and a full disk all end the run the same way: one line on stderr, a non-zero exit status, the
log finished with every accepted window and the summary written."""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

RUN_FILES = ("run.mcap", "run.mcap.partial", "summary.json", "scenario.toml")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", help="scenario TOML file")
    p.add_argument("--out", metavar="DIR", help="output directory (default: output.dir of the "
                   "scenario, else out/<meta.name>)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace the run already in the output directory (default: refuse)")
    p.add_argument("--fluid", metavar="MODEL", help="fluid model: auto, analytic, sgn, openfoam")
    p.add_argument("--coupling", metavar="SCHEME", choices=("serial", "parallel", "implicit"),
                   help="coupling scheme: serial, parallel or implicit")
    p.add_argument("--set", metavar="KEY=VALUE", action="append", default=[],
                   help="override a scenario key, e.g. coupling.duration_s=2 (repeatable)")
    p.add_argument("--blocks-every", type=int, default=1, metavar="N",
                   help="write the Foxglove block scene every N windows (default 1)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def output_dir(args_out: str | None, scenario) -> Path:
    from services.scene.paths import default_output_dir

    if args_out:
        return Path(args_out)
    return default_output_dir(scenario.output.dir, scenario.meta.name)


def check_output_dir(out: Path, key: str, overwrite: bool,
                     files: tuple[str, ...] = RUN_FILES) -> None:
    """Refuse, before anything is written, an output folder that is a file, that cannot be
    written, or that already holds a run's `files` (unless `overwrite`)."""
    from orchestrator.cli import UserError

    if out.exists() and not out.is_dir():
        raise UserError(f"[{key}] {out} exists and is not a folder")
    if out.is_dir():
        there = [f for f in files if (out / f).exists()]
        if there and not overwrite:
            raise UserError(f"[{key}] {out} already holds a run ({', '.join(there)}); pass "
                            "--overwrite to replace it, or choose another --out")
        if not os.access(out, os.W_OK | os.X_OK):
            raise UserError(f"[{key}] cannot write into {out}: permission denied")
        return
    parent = out.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        raise UserError(f"[{key}] cannot create {out}: {parent} is not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise UserError(f"[{key}] cannot create {out}: {parent} is not writable")


class RunFiles:
    """Observer that writes scenario.toml once the units have accepted the scenario (so a run
    refused at setup writes nothing) and removes the replaced run's summary.json (so the folder
    never mixes two runs' files)."""

    def __init__(self, out: Path, text: str) -> None:
        self.out = out
        self.text = text
        self.started = False

    def start(self, info) -> None:
        self.started = True
        (self.out / "summary.json").unlink(missing_ok=True)
        (self.out / "scenario.toml").write_text(self.text, encoding="utf-8")

    def window(self, rec) -> None:
        pass

    def finish(self, status) -> None:
        pass


def _oserror_line(exc: OSError) -> str:
    where = f" ({exc.filename})" if getattr(exc, "filename", None) else ""
    return f"{exc.strerror or exc}{where}"


def run(args: argparse.Namespace) -> int:
    from orchestrator.cli import UserError
    from orchestrator.runner import terminate_as_interrupt
    from services.scene.builder import load_scene
    from services.scene.load import scenario_to_toml

    overrides = list(args.set)
    if args.fluid:
        overrides.append(f"fluid.model={json.dumps(args.fluid)}")
    if args.coupling:
        overrides.append(f'coupling.scheme="{args.coupling}"')
    if args.out:  # recorded in the resolved scenario; units that write files use it too
        overrides.append(f"output.dir={json.dumps(str(args.out))}")
    with terminate_as_interrupt():
        scene = load_scene(args.scenario, overrides)
        sc = scene.scenario
        out = output_dir(args.out, sc)
        key = "--out" if args.out else "output.dir" if sc.output.dir else "meta.name"
        check_output_dir(out, key, args.overwrite)
        created = not out.exists()
        try:
            return _run(args, scene, out, scenario_to_toml(sc))
        except OSError as exc:  # a full disk or a folder that vanished: one line, exit 1
            print(f"cosim run: error: {_oserror_line(exc)}", file=sys.stderr)
            return 1
        except UserError:
            raise
        except BaseException:
            if created:  # a refused run leaves no empty folder behind
                try:
                    out.rmdir()
                except OSError:
                    pass
            raise


def _run(args: argparse.Namespace, scene, out: Path, text: str) -> int:
    from orchestrator.commands.advise import one_line
    from orchestrator.observers.collect import RunCollector
    from orchestrator.observers.mcap_log import McapLogger
    from orchestrator.observers.progress import ProgressBar
    from orchestrator.runner import deferred_signals, run_coupled
    from orchestrator.summary import summarise
    from orchestrator.transports import open_units

    sc = scene.scenario
    print(one_line(scene), flush=True)
    fluid, dda = open_units(sc.coupling.transport, None, settings=sc.coupling, scene=scene)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        for u in (fluid, dda):
            u.close()
        from orchestrator.cli import UserError

        raise UserError(f"cannot create the output folder {out}: {_oserror_line(exc)}") from None
    mcap_path = out / "run.mcap"
    files = RunFiles(out, text)
    # the summary comes from the windows kept in memory (the same RunData as reading the
    # log back, without decoding it again)
    collected = RunCollector(mcap_path)
    observers = [files, McapLogger(mcap_path, blocks_every=args.blocks_every), collected]
    if not args.no_progress:
        observers.append(ProgressBar())

    def write_summary(wall_s: float | None) -> dict | None:
        with deferred_signals(raise_after=False):  # a second Ctrl-C cannot cut it short
            return _write_summary(wall_s)

    def _write_summary(wall_s: float | None) -> dict | None:
        try:
            summary = summarise(collected.run_data())
            if wall_s is not None:
                summary["wall_s"] = wall_s
            (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n",
                                              encoding="utf-8")
        except OSError as exc:
            print(f"cosim run: error: cannot write {out / 'summary.json'}: "
                  f"{_oserror_line(exc)}", file=sys.stderr)
            return None
        return summary

    try:
        outcome = run_coupled(scene, fluid, dda, observers, scenario_text=text)
    except KeyboardInterrupt as exc:
        if files.started and mcap_path.exists():
            write_summary(None)  # the log is finished: sum up the windows done
            how = "terminated by " + str(exc) if getattr(exc, "signum", None) else "interrupted"
            print(f"cosim run: {how}: {mcap_path} and summary.json hold the completed windows",
                  file=sys.stderr)
            exc.reported = True  # type: ignore[attr-defined]
        raise
    summary = write_summary(outcome.wall_s)
    st = outcome.status
    if outcome.failure is not None:  # one line (a DDA failure carries its penalty advice)
        print(f"cosim run: failed: {outcome.failure}; {mcap_path} holds the {st.windows} "
              "completed windows", file=sys.stderr)
        return 1
    if summary is None:
        return 1
    for name, info in summary.get("units", {}).items():  # also kept in summary.json
        if isinstance(info, dict) and info.get("warnings"):
            print(f"cosim run: warning ({name}): {info['warnings']}", file=sys.stderr)
    pk = summary.get("peak_force", {})
    print(f"{sc.meta.name}: {st.windows} windows ({summary['simulated_s']:.3g} s simulated) "
          f"in {outcome.wall_s:.2f} s wall, {sc.coupling.scheme} {sc.coupling.mode} coupling")
    if pk:
        print(f"peak horizontal force on the caisson {pk['horizontal_N_per_m'] / 1e3:.1f} kN/m "
              f"at t = {pk['time_s']:.2f} s")
    print(f"wrote {mcap_path}, {out / 'scenario.toml'}, {out / 'summary.json'}")
    return 0
