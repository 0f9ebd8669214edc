"""The fluid unit (services/fluid/unit.py): ports, model choice and validity envelopes, probe
pressure assumptions, bit-for-bit save/restore, two-way wall, and the `cosim fluid` CLI."""

from __future__ import annotations

import numpy as np
import pytest

from orchestrator.cli import main as cosim
from services.fluid.models.validity import choose_model
from services.fluid.unit import FluidUnit
from services.scene import ScenarioError, load_scene


def _scene(name: str, *overrides: str):
    return load_scene(f"scenarios/{name}.toml", list(overrides))


def _pose(scene, dx: float = 0.0) -> np.ndarray:
    p = np.zeros((scene.n_blocks, 3))
    if scene.wall is not None:
        p[scene.wall.block, 0] = dx
    return p


@pytest.mark.parametrize("model", ["analytic", "sgn"])
def test_ports_and_outputs(model):
    sc = _scene("wall-flat", "fluid.cell_size_m=0.1")
    unit = FluidUnit(model)
    ports = unit.setup(sc)
    assert ports.info["model"] == model and unit.model_name == model
    assert ports.input("pose").shape == (sc.n_blocks, 3)
    assert ports.output("pressure").shape == (sc.probes.count,)
    assert ports.output("eta").shape == (sc.gauges.count,)
    assert ports.output("velocity").shape == (sc.gauges.count, 2)
    out = unit.step(0.0, 0.05, {"pose": _pose(sc)})
    assert out["pressure"].shape == (sc.probes.count,)
    assert out["velocity"].shape == (sc.gauges.count, 2)
    assert np.all(np.isfinite(out["pressure"]))
    # at t ~ 0 the wave is far from the wall: still-water hydrostatic everywhere
    y = sc.probes.points[:, 1]
    still = 1025.0 * 9.81 * np.clip(1.0 - y, 0.0, None)
    assert np.allclose(out["pressure"], still, atol=2.0)
    unit.close()


def test_model_none_uses_scenario_and_auto_choice(monkeypatch):
    """`auto` picks the cheapest model valid by the measured envelopes (validity.py): analytic
    for a non-breaking wave on a wall, SGN when the wall must move (two-way), OpenFOAM for
    the paper scene (H/d_w = 0.86 at the wall: beyond every measured wall point), for the
    non-breaking run-up of sloping-beach.toml at the default 5 % budget (SGN is 16 % above
    Synolakis's laboratory run-up there; the scenario itself accepts 20 %, so SGN) and for a
    wave breaking on a beach."""
    assert choose_model(_scene("wall-flat")) == "analytic"
    assert choose_model(_scene("paper-caisson")) == "openfoam"
    assert choose_model(_scene("sloping-beach", "fluid.error_budget=0.05")) == "openfoam"
    assert choose_model(_scene("sloping-beach")) == "sgn"
    assert choose_model(_scene("sloping-beach", "wave.height_m=0.01",
                               "fluid.error_budget=0.05")) == "sgn"
    assert choose_model(_scene("wall-flat", 'coupling.mode="two-way"')) == "sgn"
    plunging = _scene("sloping-beach", "wave.height_m=0.3", "fluid.error_budget=0.05")
    assert choose_model(plunging) == "openfoam"
    unit = FluidUnit()
    assert unit.setup(_scene("wall-flat", 'fluid.model="auto"')).info["model"] == "analytic"
    assert FluidUnit(None).setup(_scene("flat-channel")).info["model"] == "sgn"
    # Where OpenFOAM is not installed, the unit says so naming fluid.model.
    import services.fluid.models.openfoam.run as foam_run

    monkeypatch.setattr(foam_run, "unavailable_reason", lambda: "interFoam not found")
    with pytest.raises(ScenarioError) as err:
        FluidUnit("auto").setup(plunging)
    assert err.value.key == "fluid.model" and "interFoam not found" in str(err.value)


def test_outside_validity_refused_unless_proceed():
    sc = _scene("paper-caisson")
    with pytest.raises(ScenarioError) as err:
        FluidUnit("analytic").setup(sc)
    assert err.value.key == "fluid.model" and "breaks at the wall" in str(err.value)
    with pytest.raises(ScenarioError, match="sloping beach"):
        FluidUnit("analytic").setup(_scene("sloping-beach"))
    with pytest.raises(ScenarioError, match="above the measured range"):
        FluidUnit("sgn").setup(sc)
    ok = _scene("paper-caisson", "fluid.proceed_outside_validity=true")
    assert FluidUnit("analytic").setup(ok).info["model"] == "analytic"
    # the paper scene overtops the crest onto the armour units and P6: SGN refuses it ...
    with pytest.raises(ScenarioError) as err:
        FluidUnit("sgn").setup(sc)
    msg = str(err.value)
    assert err.value.key == "fluid.model" and "overtops the caisson" in msg
    assert "unit6" in msg and "P6" in msg
    # ... and runs it when told to, with the neglect stated in its info
    info = FluidUnit("sgn").setup(ok).info
    assert "overtopping neglected" in info["warnings"]
    # without units and gauges behind the wall the overtopping loads nothing the run reports:
    # no overtopping refusal (the measured envelope still refuses it), the neglect a warning
    from services.fluid.models.validity import assess

    bare = _scene("paper-caisson", "armour.count=0", 'gauges.names=["P1", "P2", "P3", "P4", "P5"]',
                  "gauges.x_over_caisson_height=[2.0, 11.0, 13.0, 14.0, 15.5]",
                  "fluid.proceed_outside_validity=true")
    assert not any("stand behind" in r for r in assess("sgn", bare).reasons)
    assert "overtopping neglected" in FluidUnit("sgn").setup(bare).info["warnings"]


def test_probe_pressure_layout():
    """Rear face, crest and armour units: still-water hydrostatic; the base: linear from the
    seaward-face pressure at the front heel to the rear hydrostatic (pressure.py)."""
    sc = _scene("paper-caisson", "fluid.cell_size_m=1.0", "fluid.proceed_outside_validity=true")
    unit = FluidUnit("sgn")
    unit.setup(sc)
    t = 0.0
    for _ in range(170):  # the wave reaches the wall at about 16.5 s
        out = unit.step(t, 0.1, {"pose": _pose(sc)})
        t += 0.1
    p = out["pressure"]
    pr, wall, lay = sc.probes, sc.wall, unit.layout
    y = pr.points[:, 1]
    other = ~(lay.face | lay.base)
    assert np.allclose(p[other], 1025 * 9.81 * np.clip(10.0 - y[other], 0, None))
    front = unit.impl.wall_pressure(np.array([wall.y_base]))[0]
    rear = 1025 * 9.81 * (10.0 - wall.y_base)
    assert front > rear * 1.2  # the wave is on the wall
    xi = (pr.points[lay.base, 0] - wall.x) / wall.width
    assert np.allclose(p[lay.base], front + (rear - front) * xi)
    face_y = y[lay.face]
    zw = unit.impl.wall_surface()[0]
    assert np.all(p[lay.face][face_y > zw] == 0.0)


@pytest.mark.parametrize("model", ["analytic", "sgn"])
def test_save_restore_bit_for_bit(model):
    sc = _scene("wall-flat", "fluid.cell_size_m=0.05", 'coupling.mode="two-way"',
                "fluid.proceed_outside_validity=true")
    unit = FluidUnit(model)
    unit.setup(sc)
    t, dt = 0.0, 0.05
    for k in range(100):
        unit.step(t, dt, {"pose": _pose(sc, 1e-4 * k)})
        t += dt
    state = unit.save()

    def run():
        tt, outs = t, []
        for k in range(40):
            outs.append(unit.step(tt, dt, {"pose": _pose(sc, 1e-2 + 2e-4 * k)}))
            tt += dt
        return outs

    a = run()
    unit.restore(state)
    b = run()
    for oa, ob in zip(a, b, strict=True):
        for key in oa:
            assert np.array_equal(oa[key], ob[key])


def test_two_way_wall_follows_pose_one_way_ignores_it():
    """One-way: the pose is ignored. Two-way: the wall moving shoreward with the caisson
    lowers the wall pressure (the wave is partly absorbed, the water is accelerated)."""
    res = {}
    for mode in ("one-way", "two-way"):
        sc = _scene("wall-flat", "fluid.cell_size_m=0.05", f'coupling.mode="{mode}"',
                    'fluid.model="sgn"')
        for moving in (False, True):
            unit = FluidUnit()
            unit.setup(sc)
            t, dt, peak = 0.0, 0.02, 0.0
            for _ in range(400):
                dx = 0.3 * (t - 4.0) if moving and t > 4.0 else 0.0
                out = unit.step(t, dt, {"pose": _pose(sc, dx)})
                t += dt
                peak = max(peak, float(out["pressure"][unit.layout.face].max()))
            res[mode, moving] = peak
    assert res["one-way", True] == res["one-way", False]
    assert res["two-way", True] < 0.97 * res["two-way", False]


def test_cli_runs_and_plots(tmp_path, capsys):
    png = tmp_path / "eta.png"
    rc = cosim(["fluid", "scenarios/wall-flat.toml", "--model", "analytic", "--plot", str(png),
                "--set", "coupling.duration_s=8"])
    out = capsys.readouterr().out
    assert rc == 0 and png.exists() and png.stat().st_size > 1000
    assert "peak wall pressure" in out and "peak horizontal force" in out
    assert "gauge   G1" in out
    rc = cosim(["fluid", "scenarios/sloping-beach.toml", "--model", "analytic"])
    assert rc == 2
    assert "fluid.model" in capsys.readouterr().err


def _explicit_slide(mass_ratio: float) -> float:
    """Explicit (Gauss-Seidel, one pass per window) coupling of the SGN unit with a caisson
    free to slide on a frictionless base, kicked at 1 mm/s in still water; returns |dx| at 2 s."""
    import math

    sc = _scene("wall-flat", "wave.height_m=1e-6", 'coupling.mode="two-way"',
                'fluid.model="sgn"', "fluid.cell_size_m=0.05")
    mass = mass_ratio * 1025.0 / math.sqrt(3.0)  # m_a = rho h^2 / sqrt(3), h = 1 m
    unit = FluidUnit()
    unit.setup(sc)
    pr = sc.probes
    own = pr.block == sc.wall.block
    weight = -pr.normals[own, 0] * pr.length[own]
    pose = np.zeros((sc.n_blocks, 3))
    dt = 0.01
    out = unit.step(0.0, dt, {"pose": pose})
    f0 = float(np.sum(out["pressure"][own] * weight))
    x, v, t = 0.0, 1e-3, dt
    for _ in range(200):
        f = float(np.sum(out["pressure"][own] * weight)) - f0
        v += f / mass * dt
        x += v * dt
        pose[sc.wall.block, 0] = x
        out = unit.step(t, dt, {"pose": pose})
        t += dt
    return abs(x)


def test_light_caisson_makes_explicit_coupling_unstable():
    """Added-mass instability of explicit partitioned coupling (Causin, Gerbeau & Nobile
    2005): the two-way SGN wall pressure reacts to the wall acceleration with the added mass
    m_a = rho h^2 / sqrt(3); a caisson lighter than m_a diverges under explicit coupling, a
    heavier one stays at the scale of its 1 mm/s kick."""
    assert _explicit_slide(0.5) > 0.1
    assert _explicit_slide(3.0) < 5e-3
