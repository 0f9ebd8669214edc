"""`cosim`: the command-line front end. Each subcommand lives in its own module that exposes
`add_arguments(parser)` and `run(args) -> int`; modules keep heavy imports inside `run` so
`cosim --help` stays fast. A user mistake (a bad scenario, a missing file) prints one clear
message and exits with status 2, never a traceback."""

from __future__ import annotations

import argparse
import importlib
import sys

from services.errors import UserError
from services.scene.errors import ScenarioError

# name -> (module, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "scene": ("services.scene.cli", "summarise and draw the 2D scene of a scenario"),
    "dda": ("services.dda.cli", "run the DDA solid unit alone (settling, static water)"),
    "fluid": ("services.fluid.cli", "run a fluid model alone against a fixed structure"),
    "run": ("orchestrator.commands.run", "run the coupled fluid-DDA co-simulation"),
    "advise": ("orchestrator.commands.advise", "which fluid model suits a scenario, and why"),
    "inspect": ("orchestrator.commands.inspect", "list the channels and summary of an MCAP run"),
    "replay": ("orchestrator.commands.replay", "drive a DDA unit from a recorded pressure stream"),
    "build-fmus": ("fmus.cli", "write the fluid and DDA units as FMI 2.0 co-simulation FMUs"),
    "report": ("orchestrator.commands.report", "draw the plots of an MCAP run"),
    "sweep": ("orchestrator.commands.sweep", "run every combination of varied keys (pool/Dask)"),
    "study": ("orchestrator.commands.study", "the paper's studies and stability maps"),
    "keys": ("orchestrator.commands.keys", "write CURVE keys for the ZeroMQ unit services"),
}


def _available() -> dict[str, object]:
    mods = {}
    for name, (module, _help) in COMMANDS.items():
        try:
            mods[name] = importlib.import_module(module)
        except ModuleNotFoundError as exc:
            if exc.name and module.startswith(exc.name):
                continue  # that command is not built yet
            raise
    return mods


def build_parser() -> tuple[argparse.ArgumentParser, dict[str, object]]:
    parser = argparse.ArgumentParser(
        prog="cosim", description="Fluid-DDA co-simulation of a caisson breakwater."
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    mods = _available()
    for name, mod in mods.items():
        p = sub.add_parser(name, help=COMMANDS[name][1], description=COMMANDS[name][1])
        mod.add_arguments(p)  # type: ignore[attr-defined]
    return parser, mods


def main(argv: list[str] | None = None) -> int:
    parser, mods = build_parser()
    args = parser.parse_args(argv)
    if not args.command:
        parser.print_help()
        return 2
    try:
        return int(mods[args.command].run(args) or 0)  # type: ignore[attr-defined]
    except (ScenarioError, UserError) as exc:
        print(f"cosim {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except FileNotFoundError as exc:
        print(f"cosim {args.command}: error: file not found: {exc.filename}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:  # Ctrl-C; SIGTERM/SIGHUP arrive as Terminated (runner)
        signum = getattr(exc, "signum", None)
        if not getattr(exc, "reported", False):
            how = f"terminated by {exc}" if signum else "interrupted"
            print(f"cosim {args.command}: {how}", file=sys.stderr)
        return 128 + signum if signum else 130
    except RecursionError:
        print(f"cosim {args.command}: error: the input is nested too deeply to read",
              file=sys.stderr)
        return 2
    except OSError as exc:  # a full disk, a folder that cannot be written
        where = f": {exc.filename}" if exc.filename else ""
        print(f"cosim {args.command}: error: {exc.strerror or exc}{where}", file=sys.stderr)
        return 1
    except BrokenPipeError:  # output piped into `head` and the like
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


if __name__ == "__main__":
    sys.exit(main())
