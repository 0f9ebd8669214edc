"""`cosim inspect RUN.mcap [--recover OUT.mcap]`: channels, message counts, simulated span,
and the summary; with --recover, a finished copy of a cut or damaged log holding every
complete window that passes its checksums (orchestrator.readback.recover)."""

from __future__ import annotations

import argparse
import json


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("run", metavar="RUN.mcap", help="run log written by cosim run")
    p.add_argument("--json", action="store_true", help="print the summary as JSON only")
    p.add_argument("--recover", metavar="OUT.mcap", default=None,
                   help="write a finished copy of the log's complete, intact windows to OUT "
                        "(a new file) and inspect that")


def run(args: argparse.Namespace) -> int:
    from orchestrator.readback import read_run, recover
    from orchestrator.summary import summarise

    path = args.run
    if args.recover:
        n, why = recover(args.run, args.recover)
        print(f"wrote {args.recover}: {n} complete windows of {args.run}"
              + (f" (the original: {why})" if why else " (the original was intact)"))
        path = args.recover
    data = read_run(path)
    summary = summarise(data)
    if args.json:
        print(json.dumps(summary, indent=2))
        return 0
    print(f"{data.path}: scenario {data.scene['name']!r}, {data.scene['scheme']} "
          f"{data.scene['mode']} coupling, window {data.scene['window_s']:g} s")
    print(f"{'topic':<20} {'schema':<24} {'messages':>9}")
    for topic in sorted(data.channels):
        print(f"{topic:<20} {data.channels[topic]:<24} {data.counts.get(topic, 0):>9}")
    lo, hi = data.span_ns
    print(f"simulated span {lo / 1e9:.4g}..{hi / 1e9:.4g} s, {data.n_windows} of "
          f"{data.scene['n_windows']} windows; status {summary['status']}"
          + (f": {summary['message']}" if summary["message"] else ""))
    print(json.dumps({k: v for k, v in summary.items() if k not in ("message",)}, indent=2))
    return 0
