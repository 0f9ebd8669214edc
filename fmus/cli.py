"""`cosim build-fmus SCENARIO`: write the units' FMUs.

    cosim build-fmus SCENARIO [--out DIR] [--fluid MODEL] [--requirements]
        the Python FMUs (pythonfmu): BreakwaterFluid.fmu, BreakwaterDda.fmu
    cosim build-fmus SCENARIO --proxy fluid=tcp://HOST:5555 --proxy dda=tcp://HOST:5556
        native proxy FMUs (C, libzmq) that forward to the units' ZeroMQ services
        (`--proxy fluid` alone takes coupling.fluid_endpoint of the scenario)
"""

from __future__ import annotations

import argparse
from pathlib import Path


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", help="scenario TOML file (the FMUs' ports are sized by it)")
    p.add_argument("--out", default="out/fmus", help="output directory (default out/fmus)")
    p.add_argument("--fluid", default=None, help="fluid model inside the fluid FMU")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--requirements", action="store_true",
                   help="also write OUT/requirements.txt: the Python packages a host needs to "
                        "run the Python FMUs")
    p.add_argument("--proxy", action="append", default=[], metavar="UNIT[=ENDPOINT]",
                   help="build a native proxy FMU of the unit's ZeroMQ service instead "
                        "(repeatable: fluid=tcp://127.0.0.1:5555, dda=tcp://127.0.0.1:5556)")
    p.add_argument("--keys", metavar="DIR", default=None,
                   help="proxy: put DIR/client.key_secret and DIR/server.key (CURVE, from "
                        "`cosim keys DIR`) into the FMU")
    p.add_argument("--timeout", type=float, default=60.0, metavar="S",
                   help="proxy: default timeout_s parameter (reply to a step), s")


def run(args: argparse.Namespace) -> int:
    from services.scene.builder import load_scene
    from services.scene.errors import ScenarioError

    scene = load_scene(args.scenario, args.overrides)
    if args.requirements:
        from fmus.build import fmu_requirements

        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        lines = fmu_requirements()
        (out / "requirements.txt").write_text("\n".join(lines) + "\n")
        print(f"requirements: {out / 'requirements.txt'} ({len(lines)} packages)")
    if args.proxy:
        from fmus.proxy.build import ProxyBuildError, build_proxy_fmu

        cs = scene.scenario.coupling
        for item in args.proxy:
            kind, _, endpoint = item.partition("=")
            if kind not in ("fluid", "dda"):
                raise ScenarioError("--proxy", f"got {item!r}; expected fluid=ENDPOINT or "
                                               "dda=ENDPOINT")
            endpoint = endpoint or (cs.fluid_endpoint if kind == "fluid" else cs.dda_endpoint)
            try:
                path = build_proxy_fmu(scene, kind, endpoint, args.out, args.fluid,
                                       args.keys, timeout_s=args.timeout)
            except ProxyBuildError as exc:
                from services.errors import UserError

                raise UserError(str(exc)) from None
            print(f"{kind} proxy: {path} -> {endpoint}")
        return 0
    from fmus.build import build_fmus

    paths = build_fmus(scene, args.out, args.fluid)
    for kind, path in paths.items():
        print(f"{kind}: {path}")
    return 0
