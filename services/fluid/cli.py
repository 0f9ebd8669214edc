"""`cosim fluid SCENARIO [--model analytic|sgn|openfoam] [--plot FILE.png] [--set KEY=VALUE ...]`.

Runs the fluid unit alone against the fixed structure for coupling.duration_s, in windows of
coupling.window_s, and prints the peak wall pressure, the peak horizontal force per metre on
the caisson's seaward face (and its time), and the largest surface elevation at each gauge.
"""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scenario", help="scenario TOML file")
    parser.add_argument("--model", choices=["auto", "analytic", "sgn", "openfoam"], default=None,
                        help="fluid model (default: the scenario's fluid.model)")
    parser.add_argument("--plot", metavar="FILE.png", default=None,
                        help="draw the surface elevation at the gauges over time")
    parser.add_argument("--set", dest="overrides", action="append", default=[],
                        metavar="KEY=VALUE", help="override a scenario key (repeatable)")


def simulate(scene, model: str | None = None) -> dict:
    """Run the unit alone (fixed structure, zero poses); return the time series."""
    import numpy as np

    from services.fluid.unit import FluidUnit
    from services.protocol.unit import ETA, POSE, PRESSURE

    unit = FluidUnit(model)
    ports = unit.setup(scene)
    cp = scene.scenario.coupling
    n = max(1, round(cp.duration_s / cp.window_s))
    dt = cp.duration_s / n
    pose = np.zeros((scene.n_blocks, 3))
    face = unit.layout.face
    lengths = scene.probes.length
    # outward normal x component: the force on the block is -p n
    nx = scene.probes.normals[:, 0]
    times = np.empty(n)
    eta = np.empty((n, scene.gauges.count))
    force = np.zeros(n)
    p_peak = 0.0
    p_peak_y = float("nan")
    for k in range(n):
        out = unit.step(k * dt, dt, {POSE: pose})
        times[k] = (k + 1) * dt
        eta[k] = out[ETA]
        p = out[PRESSURE]
        if face.any():
            force[k] = float(np.sum(-p[face] * nx[face] * lengths[face]))
            i = int(np.argmax(p[face]))
            if p[face][i] > p_peak:
                p_peak = float(p[face][i])
                p_peak_y = float(scene.probes.points[face][i, 1])
    unit.close()
    return {"model": ports.info["model"], "warnings": ports.info.get("warnings", ""),
            "t": times, "eta": eta, "force": force, "p_peak": p_peak, "p_peak_y": p_peak_y}


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from services.scene.builder import load_scene

    scene = load_scene(args.scenario, args.overrides)
    res = simulate(scene, args.model)
    print(f"scenario {scene.name}: fluid model {res['model']}, "
          f"{scene.scenario.coupling.duration_s:g} s simulated")
    if res["warnings"]:
        print(f"warning: {res['warnings']}")
    if scene.wall is not None:
        k = int(np.argmax(res["force"]))
        print(f"peak wall pressure      {res['p_peak'] / 1e3:10.2f} kPa at y = "
              f"{res['p_peak_y']:.2f} m")
        print(f"peak horizontal force   {res['force'][k] / 1e3:10.2f} kN/m at t = "
              f"{res['t'][k]:.3f} s")
    else:
        print("no caisson in the scene: no wall pressure")
    for i, name in enumerate(scene.gauges.names):
        j = int(np.argmax(res["eta"][:, i]))
        print(f"gauge {name:>4s} x = {scene.gauges.x[i]:8.2f} m: max eta {res['eta'][j, i]:8.4f} m "
              f"at t = {res['t'][j]:.3f} s")
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(9, 4.5))
        for i, name in enumerate(scene.gauges.names):
            ax.plot(res["t"], res["eta"][:, i], label=f"{name} (x = {scene.gauges.x[i]:.1f} m)")
        ax.set_xlabel("t (s)")
        ax.set_ylabel("eta (m)")
        ax.set_title(f"{scene.name}: surface elevation at the gauges ({res['model']})")
        ax.grid(alpha=0.3)
        ax.legend()
        fig.tight_layout()
        fig.savefig(args.plot, dpi=120)
        plt.close(fig)
        print(f"wrote {args.plot}")
    return 0
