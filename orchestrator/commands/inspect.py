"""`cosim inspect RUN.mcap`: channels, message counts, simulated span, and the summary."""

from __future__ import annotations

import argparse
import json


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("run", metavar="RUN.mcap", help="run log written by cosim run")
    p.add_argument("--json", action="store_true", help="print the summary as JSON only")


def run(args: argparse.Namespace) -> int:
    from mcap.reader import make_reader

    from orchestrator.readback import read_run
    from orchestrator.summary import summarise

    data = read_run(args.run)
    summary = summarise(data)
    if args.json:
        print(json.dumps(summary, indent=2))
        return 0
    with open(data.path, "rb") as f:
        s = make_reader(f).get_summary()
    chans = sorted(s.channels.values(), key=lambda c: c.topic) if s else []
    print(f"{data.path}: scenario {data.scene['name']!r}, {data.scene['scheme']} "
          f"{data.scene['mode']} coupling, window {data.scene['window_s']:g} s")
    print(f"{'topic':<20} {'schema':<24} {'messages':>9}")
    for c in chans:
        name = s.schemas[c.schema_id].name if c.schema_id in s.schemas else "-"
        print(f"{c.topic:<20} {name:<24} {data.counts.get(c.topic, 0):>9}")
    lo, hi = data.span_ns
    print(f"simulated span {lo / 1e9:.4g}..{hi / 1e9:.4g} s, {data.n_windows} of "
          f"{data.scene['n_windows']} windows; status {summary['status']}"
          + (f": {summary['message']}" if summary["message"] else ""))
    print(json.dumps({k: v for k, v in summary.items() if k not in ("message",)}, indent=2))
    return 0
