"""The plots of a run log a coastal engineer expects: free surface at the gauges, pressure
along the caisson face at the peak force (as the paper's Fig. 10), horizontal force on the
caisson over time, the overtopping discharge and volume (models that resolve it), armour unit
displacement and rotation over time, and the initial and final positions of all blocks (as
Fig. 16)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from orchestrator.readback import RunData
from orchestrator.summary import caisson_forces, caisson_index


def _placed(b: dict, pose: np.ndarray) -> np.ndarray:
    from orchestrator.observers.mcap_encode import placed

    return placed(np.asarray(b["vertices"], float), np.asarray(b["centroid"], float), pose)


def draw_all(run: RunData, out: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    sc = run.scene
    t = run.t
    files: list[Path] = []

    def save(fig, name: str) -> None:
        fig.tight_layout()
        path = out / name
        fig.savefig(path, dpi=120)
        plt.close(fig)
        files.append(path)

    names = sc["gauges"]["names"]
    if names:
        fig, axes = plt.subplots(len(names), 1, figsize=(8, 1.6 * len(names) + 0.6),
                                 sharex=True, squeeze=False)
        for i, (ax, name) in enumerate(zip(axes[:, 0], names, strict=True)):
            ax.plot(t, run.eta[:, i], lw=1.2)
            ax.set_ylabel(f"{name} eta (m)")
            ax.axhline(0.0, color="0.7", lw=0.6)
            ax.text(0.01, 0.8, f"x = {sc['gauges']['x'][i]:.1f} m", transform=ax.transAxes)
        axes[-1, 0].set_xlabel("t (s)")
        axes[0, 0].set_title(f"{sc['name']}: free surface at the gauges")
        save(fig, "eta_gauges.png")

    f = caisson_forces(run)
    ci = caisson_index(sc)
    if ci is not None and run.n_windows:
        k = int(np.argmax(f["fx"]))
        pr = sc["probes"]
        nrm = np.asarray(pr["normals"], float)
        pts = np.asarray(pr["points"], float)
        face = (np.asarray(pr["block"]) == ci) & (nrm[:, 0] < -0.9)
        y = pts[face, 1]
        order = np.argsort(y)
        fig, ax = plt.subplots(figsize=(5, 6))
        dt = float(sc["window_s"])
        for off, style in ((-0.5, ":"), (-0.25, "--")):
            j = k + round(off / dt)
            if 0 <= j < run.n_windows:
                ax.plot(run.pressure[j, face][order] / 1e3, y[order], style, lw=1,
                        label=f"t = {t[j]:.2f} s")
        ax.plot(run.pressure[k, face][order] / 1e3, y[order], "o-", ms=3,
                label=f"t = {t[k]:.2f} s (peak force)")
        import tomllib

        water = tomllib.loads(sc["scenario_toml"]).get("water", {})
        rho_g = water.get("density_kg_m3", 1025.0) * water.get("gravity_m_s2", 9.81)
        still = sc["still_level"]
        yy = np.linspace(y.min(), y.max(), 50)
        ax.plot(rho_g * np.maximum(still - yy, 0.0) / 1e3, yy, "--", color="0.5",
                label="hydrostatic, still water")
        ax.axhline(still, color="tab:blue", lw=0.6)
        ax.set_xlabel("pressure (kPa)")
        ax.set_ylabel("y (m)")
        ax.set_title("pressure along the caisson's seaward face")
        ax.legend(loc="upper right", fontsize=8)
        save(fig, "pressure_face_peak.png")

        fig, ax = plt.subplots(figsize=(8, 4))
        ax.plot(t, f["fx"] / 1e3, label="net horizontal force on the caisson")
        ax.plot(t, f["face_fx"] / 1e3, "--", label="seaward face only")
        ax.plot(t[k], f["fx"][k] / 1e3, "ro")
        ax.annotate(f"{f['fx'][k] / 1e3:.0f} kN/m at {t[k]:.2f} s", (t[k], f["fx"][k] / 1e3),
                    textcoords="offset points", xytext=(8, -4))
        ax.set_xlabel("t (s)")
        ax.set_ylabel("force (kN per m of breakwater)")
        ax.legend()
        save(fig, "force_caisson.png")

    n_ot = min(run.overtopping.shape[0], run.n_windows)
    if n_ot:
        fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
        a1.plot(t[:n_ot], run.overtopping[:n_ot, 0], lw=1.2)
        a1.axhline(0.0, color="0.7", lw=0.6)
        a1.set_ylabel("discharge (m$^3$/s per m)")
        a1.set_title("overtopping over the caisson's rear crest edge")
        a2.plot(t[:n_ot], run.overtopping[:n_ot, 1], lw=1.2, color="tab:green")
        a2.set_ylabel("overtopped volume (m$^3$ per m)")
        a2.set_xlabel("t (s)")
        save(fig, "overtopping.png")

    arm = [i for i, b in enumerate(sc["blocks"]) if b["kind"] == "armour"]
    if arm and run.n_windows:
        fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
        for i in arm:
            d = np.hypot(run.pose[:, i, 0], run.pose[:, i, 1])
            a1.plot(t, d, label=sc["blocks"][i]["name"])
            a2.plot(t, np.degrees(run.pose[:, i, 2]))
        a1.set_ylabel("displacement (m)")
        a1.legend(fontsize=8, ncol=3)
        a2.set_ylabel("rotation (deg)")
        a2.set_xlabel("t (s)")
        a1.set_title("armour units")
        save(fig, "armour_motion.png")

    if run.n_windows:
        movable = [i for i, b in enumerate(sc["blocks"]) if not b["fixed"]]
        allv = np.vstack([np.asarray(sc["blocks"][i]["vertices"]) for i in movable] or
                         [np.asarray(sc["bed"], float)])
        lo, hi = allv.min(axis=0), allv.max(axis=0)
        pad = 0.15 * float((hi - lo).max())
        lo, hi = lo - pad, hi + pad
        aspect = (hi[1] - lo[1]) / max(hi[0] - lo[0], 1e-9)
        fig, ax = plt.subplots(figsize=(9, float(np.clip(9 * aspect, 3, 9)) + 0.8))
        bed = np.asarray(sc["bed"], float)
        ax.plot(bed[:, 0], bed[:, 1], color="0.4", lw=0.8)
        ax.axhline(sc["still_level"], color="tab:blue", lw=0.6)
        for i in movable:
            b = sc["blocks"][i]
            v0 = np.asarray(b["vertices"], float)
            v1 = _placed(b, run.pose[-1, i])
            ax.fill(*np.vstack([v0, v0[:1]]).T, fill=False, ls="--", ec="0.5")
            ax.fill(*np.vstack([v1, v1[:1]]).T, alpha=0.6,
                    fc="tab:orange" if b["kind"] == "armour" else "0.7", ec="k")
            if b["kind"] == "armour":
                ax.text(*v1.mean(axis=0), b["name"].replace("unit", ""), ha="center",
                        va="center", fontsize=7)
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_aspect("equal")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.set_title(f"blocks at t = 0 (dashed) and t = {t[-1]:.2f} s")
        save(fig, "blocks_initial_final.png")
    return files
