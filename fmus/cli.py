"""`cosim build-fmus SCENARIO [--out DIR] [--fluid MODEL]`: write the units' FMUs."""

from __future__ import annotations

import argparse


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", help="scenario TOML file (the FMUs' ports are sized by it)")
    p.add_argument("--out", default="out/fmus", help="output directory (default out/fmus)")
    p.add_argument("--fluid", default=None, help="fluid model inside the fluid FMU")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")


def run(args: argparse.Namespace) -> int:
    from fmus.build import build_fmus
    from services.scene.builder import load_scene

    scene = load_scene(args.scenario, args.overrides)
    paths = build_fmus(scene, args.out, args.fluid)
    for kind, path in paths.items():
        print(f"{kind}: {path}")
    return 0
