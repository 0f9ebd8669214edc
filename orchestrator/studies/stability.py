"""`cosim study stability`: the three maps of where the methods fail, each a PNG + JSON in the
output folder, the runs behind them in a work folder (reused on a rerun):
(a) DDA time step x penalty, still water and under a recorded SGN wave load
    (stability_dda.py);
(b) partitioned coupling: serial / implicit x mass ratio x window (coupling_map.py);
(c) the coupling window against the wave's time scale (window_study.py)."""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from orchestrator.studies import coupling_map, stability_dda, window_study
from orchestrator.studies.sweep import code_version

PAPER = "scenarios/paper-caisson.toml"
TIME_STEPS = (1e-4, 3e-4, 1e-3, 3e-3, 1e-2)
PENALTY_OVER_E = (10.0, 100.0, 1000.0)  # Shi's range
PAPER_PENALTY = 2e8  # Table 1
# ours: a tenth of the paper's, to show the soft side fail too (the caisson sinks through)
SOFT_PENALTY = PAPER_PENALTY / 10
STILL_S = 2.0


def recording(scenario: str | Path, work: Path, pool, extra: list[str] | None = None,
              progress: bool | None = None) -> Path:
    """The SGN run whose pressure stream the wave-load map replays (one-way, the scenario's
    own windows): a one-variant sweep, so a rerun reuses it."""
    from orchestrator.studies.sweep import run_sweep
    from orchestrator.studies.variants import expand

    # SGN knowingly outside its measured envelope where the scene is (the paper's wave): the
    # maps judge the DDA under a wave load, not the wave
    res = run_sweep(scenario, expand([], ['fluid.model="sgn"', 'coupling.mode="one-way"',
                                          "fluid.proceed_outside_validity=true",
                                          *(extra or [])]),
                    work, pool, progress=progress, meta={"study": "recording"})
    row = res.rows[0]
    if row["status"] != "completed":
        raise RuntimeError(f"the SGN recording failed: {row['error']}")
    return work / row["folder"] / "run.mcap"


def dda_maps(scenario: str | Path, out: Path, work: Path, pool, time_steps=TIME_STEPS,
             penalties: list[float] | None = None, still_s: float = STILL_S,
             rec_extra: list[str] | None = None, extra: list[str] | None = None,
             lead_s: float = 2.0, tail_s: float = 4.0, progress: bool | None = None,
             say: Callable[[str], None] = print) -> dict[str, Any]:
    """Map (a): both load cases; writes dda_map.json and dda_map.png into `out`."""
    from orchestrator.readback import read_run
    from services.scene.builder import load_scene

    scene = load_scene(scenario, extra)
    e = stability_dda.young_modulus(scene)
    if penalties is None:
        penalties = sorted([SOFT_PENALTY, PAPER_PENALTY, *(f * e for f in PENALTY_OVER_E)])
    t0 = time.perf_counter()
    mcap = recording(scenario, work / "recording", pool, rec_extra, progress)
    rec = read_run(mcap)
    a, b = stability_dda.wave_interval(rec, lead_s, tail_s)
    dt_rec = float(rec.scene["window_s"])
    say(f"wave load: {mcap}, windows {a}..{b} (t = {a * dt_rec:.2f}..{b * dt_rec:.2f} s)")
    still = stability_dda.run_map(scenario, work / "dda-still", pool, list(time_steps),
                                  penalties, "still", still_s, extra=extra, progress=progress)
    wave = stability_dda.run_map(scenario, work / "dda-wave", pool, list(time_steps),
                                 penalties, "wave", (b - a) * dt_rec, recording=mcap,
                                 start_window=a, extra=extra, progress=progress)
    wall = time.perf_counter() - t0
    doc = {"study": "DDA time step x penalty on the paper scene", "young_modulus_Pa": e,
           "classes_doc": stability_dda.__doc__, "recording": str(mcap),
           "wave_interval_s": [a * dt_rec, b * dt_rec], "still_water_s": still_s,
           "maps": [still.to_json(), wave.to_json()], "wall_s": wall}
    out.mkdir(parents=True, exist_ok=True)
    (out / "dda_map.json").write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")
    stability_dda.plot_maps([still, wave], out / "dda_map.png", e)
    for mp in (still, wave):
        for i, p in enumerate(mp.penalties):
            say(f"{mp.load:<5} P = {p / e:8.3g} E: "
                + "  ".join(f"dt {d:g}: {mp.classes[i][j]}"
                            for j, d in enumerate(mp.time_steps)))
    return doc


def coupling(scenario: str | Path, out: Path, work: Path, pool, progress: bool | None = None,
             say: Callable[[str], None] = print, **kw) -> dict[str, Any]:
    """Map (b); writes coupling_map.json and coupling_map.png into `out`."""
    cm = coupling_map.run_map(scenario, work / "coupling", pool, progress=progress, **kw)
    out.mkdir(parents=True, exist_ok=True)
    doc = cm.to_json()
    (out / "coupling_map.json").write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")
    coupling_map.plot_map(cm, out / "coupling_map.png", kw.get("ratios", coupling_map.RATIOS))
    coupling_map.print_map(cm, say)
    return doc


def window(scenario: str | Path, out: Path, work: Path, pool, progress: bool | None = None,
           say: Callable[[str], None] = print, **kw) -> dict[str, Any]:
    """Study (c); writes window.json and window.png into `out`."""
    ws = window_study.run_study(scenario, work / "window", pool, progress=progress, **kw)
    window_study.write(ws, out)
    rise = "not measured" if ws.rise_time_s is None else f"{ws.rise_time_s:.3g} s"
    say(f"solitary wave above half height for {ws.half_time_s:.3g} s; force rise time {rise}")
    for r in sorted(ws.rows, key=lambda r: (r["mode"], r["window_s"])):
        if r["status"] != "completed":
            say(f"{r['mode']:<8} window {r['window_s']:g} s: failed: {r['error']}")
            continue
        say(f"{r['mode']:<8} window {r['window_s']:6.3f} s: peak force "
            f"{r['peak_force_N_per_m'] / 1e3:8.1f} kN/m at {r['peak_time_s']:.2f} s, "
            f"sliding {r['max_sliding_m'] * 1e3:6.2f} mm")
    return ws.to_json()


PARTS = ("dda", "coupling", "window")
FILES = {"dda": ("dda_map.png", "dda_map.json"),
         "coupling": ("coupling_map.png", "coupling_map.json"),
         "window": ("window.png", "window.json")}
TITLES = {"dda": "(a) DDA time step x penalty, still water and recorded wave load",
          "coupling": "(b) partitioned coupling: scheme x mass ratio x window",
          "window": "(c) coupling window against the wave's time scale"}


def findings(part: str, doc: dict[str, Any]) -> list[str]:
    """A few lines of what a map shows, read from its JSON."""
    out: list[str] = []
    if part == "dda":
        e = doc["young_modulus_Pa"]
        for mp in doc["maps"]:
            where = "still water" if mp["load"] == "still" else (
                f"recorded wave load (t = {doc['wave_interval_s'][0]:.2f}.."
                f"{doc['wave_interval_s'][1]:.2f} s of the SGN run)")
            rows = []
            for i, pen in enumerate(mp["penalties_N_per_m"]):
                by: dict[str, list[str]] = {}
                for j, d in enumerate(mp["time_steps_s"]):
                    by.setdefault(mp["classes"][i][j], []).append(f"{d:g}")
                rows.append(f"P = {pen / e:.3g} E: " + ", ".join(
                    f"{c} at dt {'/'.join(ds)} s" for c, ds in by.items()))
            out.append(f"- {where}: " + "; ".join(rows) + ".")
    elif part == "coupling":
        for scheme in ("serial", "implicit"):
            rows = [r for r in doc["runs"] if r["scheme"] == scheme]
            bad = sorted({r["mass_ratio"] for r in rows if r["unstable"]})
            out.append(f"- {scheme}: unstable at m_s/m_a = {', '.join(f'{b:g}' for b in bad)}"
                       if bad else f"- {scheme}: stable at every point")
    elif part == "window":
        for mode in ("one-way", "two-way"):
            rows = sorted((r for r in doc["runs"] if r["mode"] == mode
                           and r["status"] == "completed"), key=lambda r: r["window_s"])
            if rows:
                f0, f1 = rows[0]["peak_force_N_per_m"], rows[-1]["peak_force_N_per_m"]
                s0, s1 = rows[0]["max_sliding_m"], rows[-1]["max_sliding_m"]
                out.append(f"- {mode}: peak force {f0 / 1e3:.0f} kN/m at a "
                           f"{rows[0]['window_s']:g} s window, {f1 / 1e3:.0f} kN/m at "
                           f"{rows[-1]['window_s']:g} s ({100 * (f1 / f0 - 1):+.1f}%); "
                           f"sliding {s0 * 1e3:.1f} mm to {s1 * 1e3:.1f} mm.")
        rise = doc.get("force_rise_time_s")
        out.append(f"- time scales: the solitary wave stays above half height for "
                   f"{doc['solitary_half_height_time_s']:.2f} s; the force on the caisson "
                   "rises (10% to 90%) in " + (f"{rise:.2f} s." if rise else "(not measured)."))
    return out


def write_index(out: Path, walls: dict[str, float], command: str, executor: str) -> Path:
    """index.json (per part: the command that made it, its wall time, when, on what) and a
    README.md listing the figures; parts run separately keep their own entries."""
    import datetime
    import platform

    idx_path = out / "index.json"
    idx: dict[str, Any] = {}
    if idx_path.is_file():
        idx = json.loads(idx_path.read_text(encoding="utf-8"))
    for part, wall in walls.items():
        js = out / FILES[part][1]
        doc = json.loads(js.read_text(encoding="utf-8")) if js.is_file() else {}
        costs = [doc.get("cost")] if "cost" in doc else [m.get("cost") for m in doc.get("maps", [])]
        costs = [c for c in costs if c]
        total = ({"runs": sum(c["runs"] for c in costs), "reused": sum(c["reused"] for c in costs),
                  "runs_wall_s": sum(c["runs_wall_s"] for c in costs)} if costs else {})
        idx[part] = {"command": command or f"cosim study stability --only {part}",
                     "wall_s": round(wall, 1), "executor": executor, "cost": total,
                     "load": round(os.getloadavg()[0], 1), "commit": code_version(),
                     "machine": f"{platform.machine()}, {os.cpu_count()} cores",
                     "date": datetime.date.today().isoformat()}
    out.mkdir(parents=True, exist_ok=True)
    idx_path.write_text(json.dumps(idx, indent=1) + "\n", encoding="utf-8")
    lines = ["# Stability maps", "",
             "Made by `cosim study stability` (orchestrator/studies/): where the DDA and the "
             "partitioned coupling fail. Each map is a PNG and a JSON with every point's "
             "measured numbers.", ""]
    for part in PARTS:
        if part not in idx:
            continue
        png, js = FILES[part]
        e = idx[part]
        lines += [f"## {TITLES[part]}", "", f"![{part}]({png})", ""]
        if (out / js).is_file():
            lines += [*findings(part, json.loads((out / js).read_text(encoding="utf-8"))), ""]
        c = e.get("cost") or {}
        ran = (f" The runs behind it took {c['runs_wall_s']:.0f} s of wall time summed over "
               f"{c['runs']} runs, each on one core (load average {e.get('load', '?')} when "
               "written)." if c else "")
        lines += [f"Data: [{js}]({js}). Command: `{e['command']}`; this invocation took "
                  f"{e['wall_s']} s wall, {c.get('reused', 0)} of its runs reused from an "
                  f"earlier one ({e['executor']}, {e['machine']}, {e['date']}, commit "
                  f"{e.get('commit') or 'unknown'}).{ran}", ""]
    readme = out / "README.md"
    readme.write_text("\n".join(lines), encoding="utf-8")
    return readme
