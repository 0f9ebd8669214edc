"""Armour-unit loads of a finished OpenFOAM paper run: what the DDA received against
OpenFOAM's own patch forces, and against each unit's friction resistance.

Reads an existing case (no solver run): its mesh, the patchProbes samples that feed the
scene's probes and the `forces_<patch>` function objects. Rebuilds the probe sampling of
services.fluid.models.openfoam.sampling on that mesh, so the pressures are the ones the DDA
got. Prints, per armour unit: geometry, mass, submerged weight W', mu W', which edges are
wetted (a patch face runs along them), the peak dynamic (total minus still) horizontal and
vertical forces from the probes, and the probe force on the wetted edges against OpenFOAM's
forces on the unit's patch at a few times. Writes bench/results/armour_loads.json.

    .venv/bin/python bench/armour_loads.py CASE_DIR [--set key=value ...]

CASE_DIR: an openfoam-case folder of `cosim run scenarios/paper-caisson.toml`; --set: the
overrides that run used (e.g. fluid.resolution=coarse).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from services.fluid.models.openfoam.flume import build_flume, cell_sizes
from services.fluid.models.openfoam.mesh import read_polymesh
from services.fluid.models.openfoam.probes import ProbeFile, read_force_dat
from services.fluid.models.openfoam.sampling import ProbeSampling
from services.scene import load_scene


def _jet(case: Path, meta: dict, scene, samp, times, P, A) -> dict:
    """Where the overtopping jet lands: discharge q over the rear crest edge, the layer depth
    h on the crest 0.9 m seaward of that edge from its pressure (hydrostatic layer), u = q/h,
    and the ballistic landing abscissa of the lower nappe at the still level and at the top
    of the highest armour unit."""
    t, q = [], []
    for line in (case / "postProcessing" / "overtopping" / "0" /
                 "surfaceFieldValue.dat").read_text().splitlines():
        if line.strip() and not line.startswith("#"):
            v = line.split()
            t.append(float(v[0]))
            q.append(float(v[1]))
    t, q = np.array(t), np.array(q)
    vol = float(np.sum(0.5 * (q[1:] + q[:-1]) * np.diff(t)))
    k = int(np.argmax(q))
    g, rho, swl = scene.water.gravity, scene.water.density, scene.water.still_level
    x_crest, y_crest, _ = meta["overtopping_section"]
    cai = samp.faces["caisson"].centres
    start = 0
    for name, pf in samp.faces.items():
        if name == "caisson":
            break
        start += len(pf.centres)
    on_crest = np.flatnonzero(np.abs(cai[:, 1] - y_crest) < 1e-6)
    f = on_crest[np.argmin(np.abs(cai[on_crest, 0] - (x_crest - 0.9)))]
    top = max(b.vertices[:, 1].max() for b in scene.blocks if b.kind == "armour")
    print(f"overtopping: peak q {q[k]:.2f} m3/s per m at {t[k] + meta['t_offset_s']:.2f} s, "
          f"volume {vol:.2f} m3/m; crest edge at x {x_crest:.2f} m, y {y_crest:.2f} m")
    rows = []
    for tt in (17.75, 18.0, 18.25, 18.5, 18.75, 19.0, 19.5):
        i = int(np.argmin(np.abs(times + meta["t_offset_s"] - tt)))
        p_gauge = P[i, start + f] - 1.0 * g * (meta["y_top_m"] - y_crest)
        h = max(p_gauge, 1.0) / (rho * g)
        qq = float(np.interp(times[i], t, q))
        u = qq / h
        x_swl = x_crest + u * np.sqrt(2 * (y_crest - swl) / g)
        x_top = x_crest + u * np.sqrt(2 * (y_crest - top) / g)
        rows.append({"t_s": tt, "q": qq, "h_m": h, "u_m_s": u, "x_land_still_m": x_swl,
                     "x_land_unit_top_m": x_top})
        print(f"   t {tt:5.2f} s: q {qq:5.2f} m3/s/m, crest layer {h:.2f} m, u {u:4.1f} m/s, "
              f"lower nappe lands at x {x_swl:.1f} m (still level), {x_top:.1f} m (y {top:.2f})")
    return {"q_peak": float(q[k]), "t_peak_s": float(t[k] + meta["t_offset_s"]),
            "volume_m3_per_m": vol, "samples": rows}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("case", type=Path)
    ap.add_argument("--scenario", default="scenarios/paper-caisson.toml")
    ap.add_argument("--set", action="append", default=[])
    args = ap.parse_args()
    meta = json.loads((args.case / "cosim-case.json").read_text())
    scene = load_scene(args.scenario, args.set)
    sc = scene.scenario
    sizes = cell_sizes(scene)
    assert abs(sizes.near - meta["near_cell_m"]) < 1e-9, "overrides differ from the case's"
    flume = build_flume(scene, sizes, meta["end_time_s"], 0.0)
    mesh = read_polymesh(args.case)
    samp = ProbeSampling(scene, flume, mesh)
    pp = args.case / "postProcessing"
    p_rows, a_rows, times = [], [], None
    for name, pf in samp.faces.items():
        fp = ProbeFile(pp / f"wall_{name}" / "0" / "p", len(pf.centres))
        fa = ProbeFile(pp / f"wall_{name}" / "0" / "alpha.water", len(pf.centres))
        fp.poll()
        fa.poll()
        n = min(len(fp.times), len(fa.times))
        if times is None or n < len(times):
            times = np.array(fp.times[:n])
        p_rows.append(np.array(fp.rows))
        a_rows.append(np.array(fa.rows))
    nt = len(times)
    P = np.concatenate([r[:nt] for r in p_rows], axis=1)
    A = np.concatenate([r[:nt] for r in a_rows], axis=1)
    pr = scene.probes
    pressure = np.array([samp.pressure(P[k], A[k]) for k in range(nt)])  # (nt, n_probes)
    rho, g, swl = scene.water.density, scene.water.gravity, scene.water.still_level
    p_still = rho * g * np.clip(swl - pr.points[:, 1], 0, None)
    fvec = -(pr.length[:, None] * pr.normals)  # force per unit pressure, (n, 2)
    t_s = times + meta["t_offset_s"]
    mu = sc.contact.friction_coefficient
    out = {"case": str(args.case), "still_level_m": swl, "friction": mu, "units": []}
    print(f"still water level {swl:g} m, mu = {mu:g}, probes {pr.count}")
    for bi, b in enumerate(scene.blocks):
        if b.kind != "armour":
            continue
        sel = pr.block == bi
        Fx = pressure[:, sel] @ fvec[sel, 0]
        Fy = pressure[:, sel] @ fvec[sel, 1]
        Fx0 = p_still[sel] @ fvec[sel, 0]
        Fy0 = p_still[sel] @ fvec[sel, 1]
        dfx, dfy = Fx - Fx0, Fy - Fy0
        m = b.mass
        W = m * g
        Wsub = W - Fy0  # Fy0 > 0: the buoyancy of the still-water pressures
        lo, hi = b.vertices.min(axis=0), b.vertices.max(axis=0)
        wet = samp.sampled[sel]
        edges = sorted({int(e) for e in pr.edge[sel][wet]})
        ix, iy = int(np.argmax(np.abs(dfx))), int(np.argmax(dfy))
        iy2 = int(np.argmin(dfy))
        u = {"name": b.name, "x_m": [lo[0], hi[0]], "y_m": [lo[1], hi[1]],
             "depth_below_still_m": swl - hi[1], "mass_kg_per_m": m, "weight_kN": W / 1e3,
             "buoyancy_kN": Fy0 / 1e3, "submerged_weight_kN": Wsub / 1e3,
             "mu_Wsub_kN": mu * Wsub / 1e3, "wetted_probes": int(wet.sum()),
             "probes": int(sel.sum()), "wetted_edges": edges,
             "peak_dFx_kN": dfx[ix] / 1e3, "t_peak_dFx_s": t_s[ix],
             "peak_up_dFy_kN": dfy[iy] / 1e3, "t_peak_up_s": t_s[iy],
             "peak_down_dFy_kN": dfy[iy2] / 1e3, "t_peak_down_s": t_s[iy2],
             "max_ratio_dFx_over_mu_Weff": float(np.max(
                 np.abs(dfx) / np.maximum(mu * (Wsub - dfy), 1.0)))}
        # Newmark's rigid sliding block on a flat support: its own submerged weight, no
        # neighbours (an upper bound for a unit hemmed in by others)
        v = x = 0.0
        for k in range(1, nt):
            dt = times[k] - times[k - 1]
            n_force = max(Wsub - dfy[k], 0.0)
            f = dfx[k]
            if v == 0.0 and abs(f) <= mu * n_force:
                continue
            s_dir = np.sign(v) if v != 0.0 else np.sign(f)
            v_new = v + (f - s_dir * mu * n_force) / m * dt
            v = 0.0 if v_new * s_dir < 0 else v_new
            x += v * dt
        u["sliding_block_m"] = x
        print(f"{b.name}: x {lo[0]:.3f}-{hi[0]:.3f} y {lo[1]:.3f}-{hi[1]:.3f} (top "
              f"{swl - hi[1]:.2f} m below still water), m {m:.0f} kg/m, W {W / 1e3:.1f} "
              f"buoyancy {Fy0 / 1e3:.1f} W' {Wsub / 1e3:.1f} mu W' {mu * Wsub / 1e3:.1f} kN/m; "
              f"wetted probes {wet.sum()}/{sel.sum()} edges {edges}")
        print(f"   dynamic: |Fx| max {dfx[ix] / 1e3:+.1f} kN/m at {t_s[ix]:.2f} s, Fy up "
              f"{dfy[iy] / 1e3:+.1f} at {t_s[iy]:.2f} s, down {dfy[iy2] / 1e3:+.1f} at "
              f"{t_s[iy2]:.2f} s; max |dFx| / mu (W' - dFy) = "
              f"{u['max_ratio_dFx_over_mu_Weff']:.2f} (own weight only, no units above); "
              f"free sliding block {u['sliding_block_m'] * 100:+.1f} cm")
        fpath = pp / f"forces_{b.name}" / "0" / "force.dat"
        if fpath.exists():
            tf, ff = read_force_dat(fpath)
            ff = ff[:, :2]  # pressure force x, y
            # the wetted edges only, as OpenFOAM integrates the patch (air column kept)
            air = 1.0 * g * (flume.y_top - pr.points[sel, 1])
            cmp = []
            for tt in (u["t_peak_dFx_s"], u["t_peak_up_s"], 20.0, 22.0):
                k = int(np.argmin(np.abs(t_s - tt)))
                j = int(np.argmin(np.abs(tf + meta["t_offset_s"] - t_s[k])))
                pw = np.where(wet, pressure[k, sel] + air, 0.0)
                fp_ = pw @ fvec[sel]
                cmp.append({"t_s": t_s[k], "probe_wetted_kN": (fp_ / 1e3).tolist(),
                            "openfoam_kN": (ff[j] / 1e3).tolist()})
                print(f"   t {t_s[k]:.2f}: probes on wetted edges Fx {fp_[0] / 1e3:8.2f} Fy "
                      f"{fp_[1] / 1e3:8.2f} | OpenFOAM patch Fx {ff[j, 0] / 1e3:8.2f} Fy "
                      f"{ff[j, 1] / 1e3:8.2f} kN/m")
            u["compare"] = cmp
        else:
            print("   no OpenFOAM patch (no face of this unit is wetted in the mesh)")
        out["units"].append(u)
    out["jet"] = _jet(args.case, meta, scene, samp, times, P, A)
    res = Path(__file__).parent / "results"
    res.mkdir(exist_ok=True)
    (res / "armour_loads.json").write_text(json.dumps(out, indent=1, default=float))


if __name__ == "__main__":
    main()
