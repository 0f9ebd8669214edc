"""`cosim scene SCENARIO [--plot FILE.png] [--set KEY=VALUE ...]`: summary and drawing."""

from __future__ import annotations

import argparse


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", help="scenario TOML file")
    p.add_argument("--plot", metavar="FILE.png", help="draw the scene to a PNG file")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario key, e.g. armour.shape=tetrapod (repeatable)")


def summary_lines(scene) -> list[str]:
    """The scene as a few lines of text: blocks, areas, masses, probes, gauges."""
    lines = [f"scene {scene.name}: domain x = {scene.domain[0]:g}..{scene.domain[1]:g} m, "
             f"still water y = {scene.water.still_level:g} m, wave {scene.wave.kind} "
             f"H = {scene.wave.height:g} m ({scene.wave.theory})"]
    lines.append(f"{'block':<9} {'kind':<8} {'fixed':<5} {'vertices':>8} {'area m2':>10} "
                 f"{'mass t/m':>10} {'centroid x, y (m)':>22} {'probes':>6}")
    counts = {i: 0 for i in range(len(scene.blocks))}
    for bi in scene.probes.block:
        counts[int(bi)] += 1
    for i, b in enumerate(scene.blocks):
        lines.append(f"{b.name:<9} {b.kind:<8} {'yes' if b.fixed else 'no':<5} "
                     f"{len(b.vertices):>8} {b.area:>10.3f} {b.mass / 1000:>10.2f} "
                     f"{b.centroid[0]:>11.3f},{b.centroid[1]:>9.3f} {counts[i]:>6}")
    lines.append(f"probes: {scene.probes.count} at spacing <= "
                 f"{scene.scenario.probes.spacing_m:g} m on the caisson and armour edges")
    if scene.porous is not None:
        p = scene.porous
        lines.append(f"porous layer ({p.law.law} law): n = {p.porosity:g}, D50 = {p.d50:g} m, KC = "
                     f"{p.keulegan_carpenter:.1f}, A = {p.A:.4g} kg/m3/s, B = {p.B:.4g} kg/m4, "
                     f"C_A = {p.added_mass:g}, area {abs(_area(p.polygon)):.2f} m2")
    if scene.wall is not None:
        w = scene.wall
        lines.append(f"wall: seaward face x = {w.x:.2f} m, base y = {w.y_base:g} m, crest "
                     f"y = {w.y_top:g} m, width {w.width:g} m")
    g = ", ".join(f"{n} x = {x:.1f} m" for n, x in zip(scene.gauges.names, scene.gauges.x,
                                                      strict=True))
    lines.append(f"gauges: {g or 'none'}")
    return lines


def _area(poly) -> float:
    from services.scene.geometry import signed_area

    return signed_area(poly)


def run(args: argparse.Namespace) -> int:
    from services.scene.builder import load_scene

    scene = load_scene(args.scenario, args.overrides)
    print("\n".join(summary_lines(scene)))
    if args.plot:
        from services.scene.plot import draw_scene

        out = draw_scene(scene, args.plot)
        print(f"drawing: {out}")
    return 0
