"""Draw a scene like the paper's Fig. 5: seabed, mound, porous layer shaded, caisson, armour
units, still water level, gauges and probe points (matplotlib, equal axes)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from services.scene.model import Scene

_COLOURS = {
    "seabed": "#c8b48c", "beach": "#d8c49c", "mound": "#a89878",
    "caisson": "#9aa4b0", "armour": "#6f7f91",
}


def draw_scene(scene: Scene, path: str | Path, zoom: bool = True) -> Path:
    """Write a PNG of the scene: the whole domain above, the structure enlarged below."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Polygon as MplPolygon

    structure = [b for b in scene.blocks if b.kind in ("mound", "caisson", "armour", "beach")]
    panels = 2 if (zoom and structure) else 1
    ratios = [1.0, 2.6] if panels == 2 else [1.0]
    fig, axes = plt.subplots(panels, 1, figsize=(12, 2.6 + 4.4 * (panels - 1)), squeeze=False,
                             gridspec_kw={"height_ratios": ratios})
    x0, x1 = scene.domain
    swl = scene.water.still_level
    for k, ax in enumerate(axes[:, 0]):
        ax.fill_between([x0, x1], 0.0, swl, color="#dcecf8", zorder=0, label="still water")
        ax.axhline(swl, color="#3a7dc1", lw=1.0, zorder=1)
        for b in scene.blocks:
            ax.add_patch(MplPolygon(b.vertices, closed=True, fc=_COLOURS.get(b.kind, "#888"),
                                    ec="k", lw=0.6, zorder=2))
            if b.kind in ("caisson", "armour") and k == panels - 1:
                ax.text(*b.centroid, b.name.replace("unit", ""), ha="center", va="center",
                        fontsize=7, zorder=5)
        if scene.porous is not None:
            ax.add_patch(MplPolygon(scene.porous.polygon, closed=True, fc="#e3a857", ec="#9b6a1d",
                                    hatch="..", lw=0.6, alpha=0.9, zorder=3,
                                    label=f"porous layer n = {scene.porous.porosity:g}"))
        pr = scene.probes
        if pr.count and k == panels - 1:
            ax.plot(pr.points[:, 0], pr.points[:, 1], ".", ms=2.5, color="#c0392b", zorder=4,
                    label=f"{pr.count} pressure probes")
        top = max(swl + scene.wave.height, max(b.vertices[:, 1].max() for b in scene.blocks))
        for name, gx in zip(scene.gauges.names, scene.gauges.x, strict=True):
            ax.plot([gx, gx], [scene.bed_level(gx), top], "--", color="#2c7a3f", lw=0.8, zorder=4)
            ax.text(gx, top, name, ha="center", va="bottom", fontsize=8, color="#2c7a3f",
                    clip_on=True)
        ax.set_aspect("equal")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ybot = min(b.vertices[:, 1].min() for b in scene.blocks)
        if k == 0:
            ax.set_xlim(x0, x1)
            ax.set_ylim(ybot, top + 2)
            ax.set_title(f"{scene.name}: solitary wave H = {scene.wave.height:g} m on "
                         f"d = {scene.wave.depth:g} m")
        else:
            xs = np.concatenate([b.vertices[:, 0] for b in structure])
            pad = 0.08 * (xs.max() - xs.min()) + 2
            ax.set_xlim(xs.min() - pad, xs.max() + pad)
            ax.set_ylim(ybot, top + 2)
            ax.set_title("structure")
            ax.legend(loc="upper left", fontsize=8)
    fig.subplots_adjust(left=0.06, right=0.98, top=0.95, bottom=0.07, hspace=0.3)
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=130)
    plt.close(fig)
    return out
