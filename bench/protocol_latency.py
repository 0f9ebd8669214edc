"""Latency of the ZeroMQ unit service (wire protocol v2, services/protocol/server.py).

A request answered by the service process alone (ping) against one that crosses to the unit's
worker process and back (save, and the step of a unit that does nothing), so the cost of
running the unit in its own process is measured apart from any solver. Prints the medians
and writes bench/results/protocol_latency.json; never fails on time. No reference is run.

    .venv/bin/python bench/protocol_latency.py [--n 2000]
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from services.protocol.state import pack_state, unpack_state  # noqa: E402
from services.protocol.unit import Port, Ports  # noqa: E402


class Noop:
    """A unit whose step copies its input: only the protocol's own cost remains."""

    def setup(self, scene) -> Ports:
        self.x = np.zeros(224)
        return Ports((Port("u", (224,), "1"),), (Port("x", (224,), "1"),), {"model": "noop"})

    def step(self, t, dt, inputs):
        self.x = np.array(inputs["u"], dtype=float)
        return {"x": self.x}

    def save(self) -> bytes:
        return pack_state("noop", {"x": self.x})

    def restore(self, state: bytes) -> None:
        self.x = unpack_state(state, "noop")["x"]

    def close(self) -> None:
        pass


def main() -> int:
    from services.protocol.client import ZmqUnit
    from services.scene import load_scene

    p = argparse.ArgumentParser()
    p.add_argument("--n", type=int, default=2000, help="requests of each kind")
    args = p.parse_args()
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        endpoint = f"tcp://127.0.0.1:{s.getsockname()[1]}"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), str(ROOT / "bench")])}
    code = ("import sys; from services.protocol.server import main; "
            "sys.exit(main('protocol_latency:Noop', 'noop', sys.argv[1:]))")
    proc = subprocess.Popen([sys.executable, "-c", code, "--bind", endpoint], env=env,
                            stderr=subprocess.PIPE)
    proc.stderr.readline()  # "serving on ..."
    unit = ZmqUnit(endpoint, "noop", timeout_s=30)
    unit.setup(load_scene(str(ROOT / "scenarios" / "wall-flat.toml")))
    u = {"u": np.ones(224)}
    calls = {"ping (service process only)": unit.ping,
             "save (through the worker)": unit.save,
             "step, 224 values each way (through the worker)": lambda: unit.step(0.0, 0.01, u)}
    res = {}
    for name, f in calls.items():
        for _ in range(50):
            f()
        times = []
        for _ in range(args.n):
            t0 = time.perf_counter()
            f()
            times.append(time.perf_counter() - t0)
        res[name] = {"median_us": 1e6 * statistics.median(times),
                     "p90_us": 1e6 * sorted(times)[int(0.9 * len(times))]}
        print(f"{name:<48} median {res[name]['median_us']:8.0f} us   "
              f"p90 {res[name]['p90_us']:8.0f} us")
    unit.close()
    unit.shutdown()
    proc.wait(30)
    load = os.getloadavg()
    print(f"load average {load[0]:.2f} on {os.cpu_count()} cores")
    out = ROOT / "bench" / "results" / "protocol_latency.json"
    out.write_text(json.dumps({"requests": args.n, "results": res, "load_average": load[0],
                               "cores": os.cpu_count()}, indent=2) + "\n")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
