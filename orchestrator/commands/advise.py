"""`cosim advise SCENARIO [--set KEY=VALUE ...]`: which fluid model suits the scene, and why.

For each model: valid or not, feature by feature (propagation, wall reflection, beach run-up,
breaking, what it cannot represent), the error expected from the measured table
(services/fluid/models/envelope_table.py, bench/envelopes.py), the expected wall time of the
fluid unit alone for this scene (the measured cost per cell-step times the scene's cells and
Courant-limited steps), and the model `auto` picks (services/fluid/models/validity.py).
`cosim run` prints the one-line form (`one_line`).
"""

from __future__ import annotations

import argparse


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", help="scenario TOML file")
    p.add_argument("--set", metavar="KEY=VALUE", action="append", default=[],
                   help="override a scenario key, e.g. fluid.error_budget=0.2 (repeatable)")


def _pct(v: float | None) -> str:
    return "not measured" if v is None else f"{100 * v:.1f} %"


def _expected(a) -> str:
    """The expected error of an assessment, saying which features no measurement covers."""
    gaps = a.unmeasured
    if not gaps:
        return _pct(a.expected_error)
    known = "" if a.expected_error is None else f"at least {_pct(a.expected_error)}, "
    return f"{known}not measured for {', '.join(dict.fromkeys(gaps))}"


def _duration(s: float) -> str:
    if s < 60:
        return f"{s:.2g} s"
    if s < 3600:
        return f"{s / 60:.1f} min"
    return f"{s / 3600:.1f} h"


def _cost_text(model: str, scene) -> str:
    from services.fluid.models.validity import expected_cost

    try:
        est = expected_cost(model, scene)
    except Exception as exc:  # a model that cannot even lay out its grid for the scene
        return f"no estimate ({type(exc).__name__}: {exc})"
    if est is None:
        return "no estimate (no measured cost)"
    grid = f"{est.cells} cells, " if est.cells else ""
    return f"about {_duration(est.wall_s)} ({grid}{est.steps} steps, {est.basis})"


def one_line(scene, chosen: str | None = None) -> str:
    """The model about to run (`chosen`, else the scenario's fluid.model, auto resolved),
    whether its envelope holds the scene, its expected error and wall time, and auto's
    choice: one line for `cosim run`."""
    from services.fluid.models.validity import assess, choose_model

    auto = choose_model(scene)
    chosen = chosen or scene.scenario.fluid.model
    if chosen == "auto":
        chosen = auto
    a = assess(chosen, scene)
    verdict = "valid" if a.valid else "outside its envelope"
    budget = 100 * a.budget
    return (f"fluid model {chosen}: {verdict} (expected error {_expected(a)}, "
            f"budget {budget:g} %), {_cost_text(chosen, scene)}; auto picks {auto} "
            "(cosim advise for why)")


def run(args: argparse.Namespace) -> int:
    from services.fluid.models.validity import MODELS_BY_COST, assess, choose_model, features
    from services.scene.builder import load_scene

    scene = load_scene(args.scenario, list(args.set))
    f = features(scene)
    sc = scene.scenario
    budget = sc.fluid.error_budget
    where = [f"incident H/d = {f.steepness:.3f} on d = {scene.wave.depth:g} m"]
    if f.wall:
        where.append(f"wall: H/d at the caisson base = {f.wall_steepness:.3f}")
    if f.beach:
        where.append(f"beach 1:{f.beach_slope:g}")
    print(f"scenario {scene.name}: {'; '.join(where)}")
    print(f"error budget {100 * budget:g} % on run-up and peak force (fluid.error_budget)")
    for model in MODELS_BY_COST:
        a = assess(model, scene)
        head = "valid" if a.valid else "not valid"
        grid = f"errors of {a.config} ({a.grid_note})" if a.config else a.grid_note
        print(f"\n{model}: {head}; expected error {_expected(a)}; {grid}")
        for x in a.findings:
            mark = "ok " if x.ok else "NO "
            print(f"  {mark} {x.feature}: {x.detail}")
        print(f"  expected wall time (fluid alone, {sc.coupling.duration_s:g} s simulated): "
              f"{_cost_text(model, scene)}")
    auto = choose_model(scene)
    why = ("the cheapest model valid for every feature" if assess(auto, scene).valid else
           "no model is valid within the budget; openfoam is the model of highest order")
    print(f"\nauto picks {auto}: {why}")
    if sc.fluid.model != "auto":
        print(f"this scenario asks for fluid.model = {sc.fluid.model!r}")
    return 0
