"""`cosim replay RUN.mcap`: drive a fresh DDA unit from the recorded pressure stream (one-way
runs) with the recorded scenario, changed by --set KEY=VALUE or replaced by --scenario;
writes DIR/replay.mcap (a run log of its own) and prints how far the poses moved from the
recording. Like `cosim run`, it refuses a folder that already holds a replay unless
--overwrite is given."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

REPLAY_FILES = ("replay.mcap", "replay.mcap.partial", "summary.json", "scenario.toml")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("run", metavar="RUN.mcap", help="run log written by cosim run")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--scenario", metavar="OTHER.toml", help="replay with this scenario instead")
    g.add_argument("--set", metavar="KEY=VALUE", action="append", default=[],
                   help="change a key of the recorded scenario, e.g. "
                   "contact.friction_coefficient=0.4 (repeatable)")
    p.add_argument("--out", metavar="DIR", help="output directory (default: RUN's dir/replay)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace the replay already in the output directory (default: refuse)")
    p.add_argument("--allow-two-way", action="store_true",
                   help="replay a two-way run anyway (the fluid's response to the new motion "
                   "is then missing)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    from orchestrator.cli import UserError
    from orchestrator.commands.run import check_output_dir
    from orchestrator.observers.mcap_log import McapLogger
    from orchestrator.observers.progress import ProgressBar
    from orchestrator.readback import read_run
    from orchestrator.replay import PlaybackFluid, pose_difference, probe_map, replay_overrides
    from orchestrator.runner import run_coupled
    from orchestrator.summary import summarise
    from orchestrator.transports import inproc
    from services.scene.builder import build_scene
    from services.scene.load import parse_scenario_text, read_scenario_text, scenario_to_toml

    data = read_run(args.run)
    if data.n_windows == 0:
        raise UserError(f"{data.path} holds no completed window to replay")
    if data.scene["mode"] != "one-way" and not args.allow_two_way:
        raise UserError(
            f"{data.path} is a two-way run: its pressures depend on the recorded motion, so a "
            "replay with other blocks is not valid (pass --allow-two-way to replay anyway)")
    if args.scenario:
        text, source = read_scenario_text(args.scenario), args.scenario
    else:
        text, source = data.scene["scenario_toml"], f"{data.path}:/scene"
    sc = parse_scenario_text(text, source, [*args.set, *replay_overrides(data)])
    if sc.coupling.window_s != data.scene["window_s"]:
        raise UserError(
            f"{source} asks for coupling.window_s = {sc.coupling.window_s:g} s, the recording "
            f"has {data.scene['window_s']:g} s; a replay needs the recorded windows")
    scene = build_scene(sc, text)
    mapping = probe_map(data, scene)
    out = Path(args.out) if args.out else data.path.parent / "replay"
    check_output_dir(out, "--out" if args.out else "replay folder", args.overwrite,
                     REPLAY_FILES)
    out.mkdir(parents=True, exist_ok=True)
    resolved = scenario_to_toml(sc)
    (out / "scenario.toml").write_text(resolved, encoding="utf-8")
    mcap_path = out / "replay.mcap"
    observers = [McapLogger(mcap_path)]
    if not args.no_progress:
        observers.append(ProgressBar())
    outcome = run_coupled(scene, PlaybackFluid(data, mapping), inproc.make_dda(), observers,
                          scenario_text=resolved)
    new = read_run(mcap_path)
    summary = summarise(new)
    n = new.n_windows
    diff = pose_difference(new, data)
    summary["replay"] = {"source": str(data.path), "max_pose_difference": diff, "windows": n,
                         "blocks_with_new_probes": list(mapping.changed)}
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    if outcome.failure is not None:
        print(f"cosim replay: failed: {outcome.failure}", file=sys.stderr)
        return 1
    if mapping.changed:
        print(f"new probes on {', '.join(mapping.changed)}: the recording shows still water "
              "there throughout, so they get still-water pressure")
    print(f"replayed {n} windows of {data.path}; largest pose difference from the recording "
          f"{diff:.3e} (m or rad)")
    print(f"wrote {mcap_path}, {out / 'scenario.toml'}, {out / 'summary.json'}")
    return 0
