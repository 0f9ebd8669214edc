"""Orchestration overhead per coupling window: everything that is not a unit's own step
(guards, the coupling algorithm, building records, logging to MCAP), in microseconds and as a
share of the run's wall time, for the paper scenario with the SGN fluid and the DDA solid.

Two measures, both printed:
- accounted: run wall time minus the time spent inside the units' step() calls, per window
  (the runner times every step; setup and the writer's start are excluded: they are paid
  once, not per window);
- differential: the same run's wall time minus that of a bare loop that only calls
  fluid.step and dda.step (no guards, no records, no logging), per window. It also catches
  slow-downs inside the units caused by the orchestrator (cache, CPU shared with the MCAP
  writer process), but carries the run-to-run noise of the units' own cost.
The CPU time of the MCAP writer process is printed too. It runs at SCHED_IDLE: on an idle
core it costs the run nothing; when every core is busy it falls behind and drains its queue
after the last window (the end-of-run time, counted in the share "with finish").

Usage: .venv/bin/python bench/overhead.py [--duration S] [--repeats N] [--toy] [--inprocess-log]
(default: the whole 30 s paper run, serial one-way, 3 interleaved repeats of the run, of
the bare loop and of the `cosim run` command, the fastest of each kept: about two minutes)
Writes bench/results/overhead.json. Never fails on time."""

from __future__ import annotations

import argparse
import json
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from orchestrator.observers.base import RunInfo, RunStatus  # noqa: E402
from orchestrator.observers.mcap_log import McapLogger  # noqa: E402
from orchestrator.runner import run_coupled  # noqa: E402
from services.protocol.unit import POSE, PRESSURE  # noqa: E402
from services.scene import load_scene  # noqa: E402


class Windows:
    """Observer that keeps the per-window accounting of the runner."""

    def start(self, info: RunInfo) -> None:
        self.orch: list[float] = []
        self.steps: list[tuple[float, float]] = []
        self.t0 = time.perf_counter()

    def window(self, rec) -> None:
        if not self.orch:
            self.t0 = time.perf_counter()  # the loop's clock starts after window 0
        self.orch.append(rec.wall["orchestrator"])
        self.steps.append((rec.wall["fluid"], rec.wall["dda"]))
        self.t1 = time.perf_counter()

    def finish(self, status: RunStatus) -> None:
        pass


def units(toy: bool):
    if toy:
        from orchestrator.testing import ToyFluid, ToySolid

        return ToyFluid(), ToySolid()
    from services.dda.unit import DdaUnit
    from services.fluid.unit import FluidUnit

    return FluidUnit("sgn"), DdaUnit()


def bare_loop(scene, toy: bool) -> tuple[float, float, int]:
    """Wall time of windows 1.. of a loop that only steps the units; (wall, steps, n)."""
    fluid, dda = units(toy)
    fluid.setup(scene)
    dda.setup(scene)
    cs = scene.scenario.coupling
    n = round(cs.duration_s / cs.window_s)
    pose = np.zeros((scene.n_blocks, 3))
    t0 = 0.0
    steps = 0.0
    for k in range(n):
        if k == 1:
            t0 = time.perf_counter()
            steps = 0.0
        t = k * cs.window_s
        a = time.perf_counter()
        p = fluid.step(t, cs.window_s, {POSE: pose})[PRESSURE]
        b = time.perf_counter()
        pose = dda.step(t, cs.window_s, {PRESSURE: p})[POSE]
        steps += time.perf_counter() - b + (b - a)
    wall = time.perf_counter() - t0
    fluid.close()
    dda.close()
    return wall, steps, n - 1


def full_run(scene, args) -> dict:
    """The coupled run with the MCAP logger; the per-window accounting of the runner."""
    import gc
    import resource

    pauses = [0.0, 0.0]

    def on_gc(phase: str, _info: dict) -> None:
        if not getattr(win, "orch", None):  # only the window loop (after window 0)
            return
        if phase == "start":
            pauses[1] = time.perf_counter()
        else:
            pauses[0] += time.perf_counter() - pauses[1]

    win = Windows()
    gc.callbacks.append(on_gc)
    with tempfile.TemporaryDirectory() as tmp:
        fluid, dda = units(args.toy)
        log = McapLogger(Path(tmp) / "run.mcap", background=not args.inprocess_log)
        ch0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu0 = time.process_time()
        t_all = time.perf_counter()
        out = run_coupled(scene, fluid, dda, [log, win])
        t_end = time.perf_counter()
        cpu = time.process_time() - cpu0
        t_all = t_end - t_all
        ch1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        size = (Path(tmp) / "run.mcap").stat().st_size
    gc.callbacks.remove(on_gc)
    return {"gc_s": pauses[0], "out": out, "failure": out.failure, "win": win, "t_all": t_all,
            "size": size, "cpu_s": cpu,
            "writer_cpu": (ch1.ru_utime + ch1.ru_stime) - (ch0.ru_utime + ch0.ru_stime),
            "loop_wall": win.t1 - win.t0, "n_loop": len(win.orch) - 1,
            "finish_s": t_end - win.t1}


def command_run(duration: float | None) -> float:
    """Wall time of the reduced paper run as a user types it (a fresh `cosim run` process:
    imports, scene, units, settling, the windows, the MCAP and summary.json), warm caches."""
    import subprocess

    with tempfile.TemporaryDirectory() as tmp:
        argv = [sys.executable, "-m", "orchestrator.cli", "run",
                str(ROOT / "scenarios" / "paper-caisson.toml"), "--fluid", "sgn",
                "--set", "fluid.proceed_outside_validity=true", "--out", f"{tmp}/run",
                "--no-progress"]
        if duration is not None:
            argv += ["--set", f"coupling.duration_s={duration}"]
        t0 = time.perf_counter()
        subprocess.run(argv, cwd=ROOT, check=True, capture_output=True)
        return time.perf_counter() - t0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=None,
                    help="simulated seconds (default: the scenario's, 30 s)")
    ap.add_argument("--toy", action="store_true", help="toy units (orchestrator.testing)")
    ap.add_argument("--inprocess-log", action="store_true",
                    help="encode and write the MCAP in the orchestrator's process")
    ap.add_argument("--repeats", type=int, default=3,
                    help="interleaved repeats of run and bare loop; the fastest of each counts")
    ap.add_argument("--out", default=str(ROOT / "bench" / "results" / "overhead.json"))
    args = ap.parse_args()
    # the reduced paper run (`cosim run scenarios/paper-caisson.toml --fluid sgn --set
    # fluid.proceed_outside_validity=true`): the wave runs up above the crest, outside SGN's
    # stated validity, which this run accepts
    overrides = ['coupling.scheme="serial"', 'fluid.model="sgn"',
                 "fluid.proceed_outside_validity=true"]
    if args.duration is not None:
        overrides.append(f"coupling.duration_s={args.duration}")
    scene = load_scene(ROOT / "scenarios" / "paper-caisson.toml", overrides)
    cs = scene.scenario.coupling

    fulls, bares, commands = [], [], []
    for _ in range(args.repeats):  # interleaved, so both see the same machine load
        fulls.append(full_run(scene, args))
        if fulls[-1]["failure"] is not None:
            print(f"run failed: {fulls[-1]['failure']}", file=sys.stderr)
            return 1
        bares.append(bare_loop(scene, args.toy))
        if not args.toy:
            commands.append(command_run(args.duration))
    best = min(fulls, key=lambda r: r["loop_wall"])  # the least disturbed of the repeats
    win, loop_wall, n_loop = best["win"], best["loop_wall"], best["n_loop"]
    bare_wall, bare_steps, bare_n = min(bares)
    orch = np.array(win.orch[1:])
    t_all, writer_cpu, size = best["t_all"], best["writer_cpu"], best["size"]

    accounted_us = float(orch.mean() * 1e6)
    per_window_wall_us = loop_wall / n_loop * 1e6
    diff_us = (loop_wall - bare_wall * n_loop / bare_n) / n_loop * 1e6
    res = {
        "scenario": "paper-caisson", "fluid": "toy" if args.toy else "sgn",
        "dda": "toy" if args.toy else "dda", "scheme": cs.scheme, "mode": cs.mode,
        "window_s": cs.window_s, "duration_s": cs.duration_s, "windows": len(win.orch),
        "mcap_writer": "in-process" if args.inprocess_log else "child process",
        "mcap_bytes": size,
        "wall_per_window_us": per_window_wall_us,
        "unit_steps_per_window_us": {
            k: float(np.mean([s[i] for s in win.steps[1:]]) * 1e6)
            for i, k in enumerate(("fluid", "dda"))},
        "window0_steps_s": {"fluid": win.steps[0][0], "dda": win.steps[0][1]},
        "overhead_accounted_us_per_window": {
            "mean": accounted_us, "median": float(np.median(orch) * 1e6),
            "p95": float(np.percentile(orch, 95) * 1e6)},
        "overhead_accounted_share": accounted_us / per_window_wall_us,
        "bare_loop_wall_per_window_us": bare_wall / bare_n * 1e6,
        "bare_loop_steps_per_window_us": bare_steps / bare_n * 1e6,
        "overhead_differential_us_per_window": diff_us,
        "overhead_differential_share": diff_us / per_window_wall_us,
        "writer_process_cpu_us_per_window": writer_cpu / len(win.orch) * 1e6,
        "gc_pause_us_per_window": best["gc_s"] / n_loop * 1e6,
        "repeats": args.repeats,
        "loop_wall_s_each_repeat": [r["loop_wall"] for r in fulls],
        "bare_wall_s_each_repeat": [b[0] for b in bares],
        "run_wall_s": t_all,
        "run_wall_s_each_repeat": [r["t_all"] for r in fulls],
        "run_cpu_s": best["cpu_s"],
        "run_target_s": 5.0,
        "command_wall_s": min(commands) if commands else None,
        "command_wall_s_each_repeat": commands,
        "setup_and_start_s": t_all - loop_wall - best["finish_s"],
        "finish_s": best["finish_s"],
        "overhead_with_finish_share": (float(orch.sum()) + best["finish_s"]) / (
            loop_wall + best["finish_s"]),
        "aim": {"share": 0.10, "us_per_window": 100.0},
        "machine": {"python": platform.python_version(), "cpu": platform.processor() or
                    platform.machine(), "cores": __import__("os").cpu_count(),
                    "load_average_1min_after": __import__("os").getloadavg()[0]},
    }
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(res, indent=2) + "\n")
    each = ", ".join(f"{r['t_all']:.2f}" for r in fulls)
    print(f"the run (SGN + DDA, {cs.duration_s:g} s simulated, set-up and settling included): "
          f"{t_all:.2f} s wall, {best['cpu_s']:.2f} s CPU in this process (target: 5 s warm; "
          f"each repeat {each} s)")
    if commands:
        print(f"`cosim run` as a user types it (a fresh process: imports, scene, run, MCAP, "
              f"summary.json): {min(commands):.2f} s wall, fastest of "
              f"{', '.join(f'{c:.2f}' for c in commands)} s (target: 5 s warm)")
    print(f"{res['windows']} windows of {cs.window_s} s, {res['fluid']} + {res['dda']}, "
          f"MCAP writer {res['mcap_writer']} ({size / 1e6:.2f} MB)")
    print(f"wall per window       {per_window_wall_us:10.1f} us "
          f"(fluid {res['unit_steps_per_window_us']['fluid']:.1f}, "
          f"dda {res['unit_steps_per_window_us']['dda']:.1f})")
    print(f"overhead (accounted)  {accounted_us:10.1f} us/window mean, "
          f"median {res['overhead_accounted_us_per_window']['median']:.1f}, "
          f"{100 * res['overhead_accounted_share']:.2f}% of wall time")
    print(f"overhead (vs bare)    {diff_us:10.1f} us/window, "
          f"{100 * res['overhead_differential_share']:.2f}% of wall time")
    print(f"end of run            {res['finish_s']:10.3f} s (the writer drains its queue); "
          f"overhead with it {100 * res['overhead_with_finish_share']:.2f}% of wall time")
    print(f"garbage collection    {res['gc_pause_us_per_window']:10.1f} us/window (wherever it "
          "struck, mostly inside the units' steps)")
    print(f"MCAP writer process   {res['writer_process_cpu_us_per_window']:10.1f} us CPU/window "
          f"(on the other core when one is free); load average "
          f"{res['machine']['load_average_1min_after']:.2f}")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
