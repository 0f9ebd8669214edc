"""The figures a coastal engineer reads first, from a run log: peak wave force on the caisson
and its time, the caisson's sliding and rotation, each armour unit's final displacement and
rotation, the standard deviations of Eq. 29 over the armour units, and (from models that
resolve it) the overtopping: the volume that crossed the caisson's rear crest edge and the
peak discharge.

Forces come from the probe pressures on the caisson, F = sum_i p_i L_i (-n_i) per metre of
breakwater (the trapezoidal integral of Eq. 22-23), on the initial geometry (the caisson's
rotation is small enough that the normals' change is neglected)."""

from __future__ import annotations

from typing import Any

import numpy as np

from orchestrator.readback import RunData


def caisson_index(scene: dict[str, Any]) -> int | None:
    if scene.get("wall"):
        return int(scene["wall"]["block"])
    for i, b in enumerate(scene["blocks"]):
        if b["kind"] == "caisson":
            return i
    return None


def caisson_forces(run: RunData) -> dict[str, np.ndarray]:
    """Per window: net force on the caisson (fx, fy) and on its seaward face (face_fx), N/m."""
    pr = run.scene["probes"]
    ci = caisson_index(run.scene)
    n_w = run.n_windows
    if ci is None or run.pressure.shape[0] == 0:
        z = np.zeros(run.pressure.shape[0])
        return {"fx": z, "fy": z, "face_fx": z}
    block = np.asarray(pr["block"])
    normals = np.asarray(pr["normals"], float)
    length = np.asarray(pr["length"], float)
    on = block == ci
    w = -normals * length[:, None]  # (n, 2) force per pascal
    p = run.pressure[:n_w] if n_w else run.pressure
    fx = p[:, on] @ w[on, 0]
    fy = p[:, on] @ w[on, 1]
    face = on & (normals[:, 0] < -0.9)
    return {"fx": fx, "fy": fy, "face_fx": p[:, face] @ w[face, 0]}


def eq29_sd(values: np.ndarray) -> float:
    """Eq. 29: SD = sqrt(sum (phi_i - mean)^2 / N) over the N armour units."""
    return float(np.sqrt(np.mean((values - values.mean()) ** 2))) if values.size else 0.0


def summarise(run: RunData) -> dict[str, Any]:
    sc = run.scene
    out: dict[str, Any] = {
        "scenario": sc["name"], "scheme": sc["scheme"], "mode": sc["mode"],
        "units": sc.get("units", {}),
        "status": (run.status or {}).get("status", "unknown"),
        "message": (run.status or {}).get("message", ""),
        "windows": run.n_windows, "windows_planned": sc["n_windows"],
        "simulated_s": round(float(run.t[-1]), 9) if run.n_windows else 0.0,
        "wall_s": (run.status or {}).get("wall_s"),
    }
    if run.windows:
        ws = run.windows
        out["wall_s_units"] = {k: float(sum(w["wall_s"][k] for w in ws))
                               for k in ("fluid", "dda", "save_restore", "orchestrator")}
        its = np.array([w["iterations"] for w in ws])
        out["iterations"] = {"mean": float(its.mean()), "max": int(its.max())}
    if not run.n_windows:
        return out
    if caisson_index(run.scene) is not None:  # a plain beach has no caisson to load
        f = caisson_forces(run)
        k = int(np.argmax(f["fx"]))
        kf = int(np.argmax(f["face_fx"]))
        out["peak_force"] = {
            "horizontal_N_per_m": float(f["fx"][k]), "time_s": float(run.t[k]),
            "vertical_at_peak_N_per_m": float(f["fy"][k]),
            "seaward_face_N_per_m": float(f["face_fx"][kf]),
            "seaward_face_time_s": float(run.t[kf]),
        }
    if run.overtopping.shape[0]:
        q, v = run.overtopping[:, 0], run.overtopping[:, 1]
        kq = int(np.argmax(q))
        out["overtopping"] = {
            "volume_m3_per_m": float(v[-1]), "peak_discharge_m3_s_per_m": float(q[kq]),
            "peak_discharge_time_s": float(run.t[kq]) if kq < run.n_windows else None,
        }
    ci = caisson_index(sc)
    if ci is not None:
        pc = run.pose[:, ci]
        out["caisson"] = {
            "final_dx_m": float(pc[-1, 0]), "final_dy_m": float(pc[-1, 1]),
            "final_rotation_deg": float(np.degrees(pc[-1, 2])),
            "max_sliding_m": float(np.abs(pc[:, 0]).max()),
            "max_rotation_deg": float(np.degrees(np.abs(pc[:, 2]).max())),
        }
    arm = [i for i, b in enumerate(sc["blocks"]) if b["kind"] == "armour"]
    if arm:
        fin = run.pose[-1, arm]
        out["armour"] = [
            {"name": sc["blocks"][i]["name"], "dx_m": float(d[0]), "dy_m": float(d[1]),
             "displacement_m": float(np.hypot(d[0], d[1])), "rotation_deg": float(np.degrees(d[2]))}
            for i, d in zip(arm, fin, strict=True)]
        out["armour_sd_eq29"] = {
            "dx_m": eq29_sd(fin[:, 0]), "dy_m": eq29_sd(fin[:, 1]),
            "rotation_deg": eq29_sd(np.degrees(fin[:, 2])),
        }
    bonds = bond_summary(run)
    if bonds is not None:
        out["bonds"] = bonds
    return out


BOND_MODES = ("intact", "tension", "shear", "lost")


def bond_summary(run: RunData) -> dict[str, Any] | None:
    """Bonded joints (concrete between units) and each failed bond, from the last
    /dda/contacts message; None when the run has no bonds."""
    last = run.contacts[-1] if run.contacts else None
    if not last or "bonds" not in last or not last["bonds"]["blocks"]:
        return None
    names = [b["name"] for b in run.scene["blocks"]]
    b = last["bonds"]
    joint = [f"{names[i]}/{names[j]}" for i, j in b["blocks"]]
    failed = [{"joint": joint[k], "t_s": b["failed_t"][k], "mode": BOND_MODES[b["mode"][k]]}
              for k in range(len(joint)) if b["mode"][k] != 0]
    return {"bonds": len(joint), "intact": len(joint) - len(failed),
            "joints": sorted(set(joint)), "failed": sorted(failed, key=lambda f: f["t_s"])}
