"""`cosim keys DIR`: write a CURVE key pair for the unit services and one for the orchestrator
(services.protocol.keys), for ZeroMQ services reached across machines or containers.

Start each service with `--keys DIR` (or COSIM_KEYS_DIR=DIR) and give the orchestrator the same
folder (coupling.keys_dir = "DIR" or COSIM_KEYS_DIR): the services then accept only clients
whose public key is in DIR/authorized_clients/, and the orchestrator only the server whose
public key is DIR/server.key. Secret files are written readable by their owner only."""

from __future__ import annotations

import argparse


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("dir", metavar="DIR", help="folder to write the key files into (created; "
                   "existing keys are never replaced)")


def run(args: argparse.Namespace) -> int:
    from orchestrator.cli import UserError
    from services.protocol.keys import KeysError, create_keys

    try:
        files = create_keys(args.dir)
    except KeysError as exc:
        raise UserError(str(exc)) from None
    for f in files:
        print(f"wrote {f}")
    print(f"services: python -m services.fluid --keys {args.dir} (and services.dda); "
          f"orchestrator: --set coupling.keys_dir=\"{args.dir}\" or COSIM_KEYS_DIR={args.dir}")
    return 0
