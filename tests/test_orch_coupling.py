"""Coupling algorithms on toy units with a known answer (orchestrator.testing).

The toy fluid's added-mass pressure against the toy caisson makes the staggered explicit
scheme amplify the wall's acceleration by -m_a/m each window (Causin, Gerbeau & Nobile 2005,
"Added-mass effect in the design of partitioned algorithms for fluid-structure problems"),
while the implicit scheme must reproduce the monolithic solution (m + m_a) a = F - k x."""

from __future__ import annotations

import math

import numpy as np
import pytest

from orchestrator.coupling.acceleration import Aitken, IqnIls
from orchestrator.observers.base import RunInfo, RunStatus
from orchestrator.runner import run_coupled
from orchestrator.testing import ToyFluid, ToySolid
from services.scene import load_scene

LIGHT = [
    "materials.light.density_kg_m3=100.0", "materials.light.young_modulus_Pa=5e10",
    "materials.light.poisson_ratio=0.3", 'caisson.material="light"', 'coupling.mode="two-way"',
    "coupling.duration_s=1.0", "coupling.window_s=0.01",
]


class Collect:
    """Observer keeping every window record."""

    def start(self, info: RunInfo) -> None:
        self.recs = []

    def window(self, rec) -> None:
        self.recs.append(rec)

    def finish(self, status: RunStatus) -> None:
        self.status = status


def light_scene(*extra: str):
    return load_scene("scenarios/paper-caisson.toml", [*LIGHT, *extra])


def monolithic(scene, fluid: ToyFluid, solid: ToySolid, n: int, dt: float) -> np.ndarray:
    """(m + m_a)(v_{n+1} - v_n)/dt = F0(t_{n+1}) - k x_n, x_{n+1} = x_n + dt v_{n+1}."""
    amp, t0, w = fluid.pulse
    m, m_a, k = solid.mass, fluid.m_a, solid.k
    x = v = 0.0
    xs = []
    for i in range(n):
        te = (i + 1) * dt
        f0 = fluid.L_face * amp * math.exp(-(((te - t0) / w) ** 2))
        v += dt * (f0 - k * x) / (m + m_a)
        x += dt * v
        xs.append(x)
    return np.array(xs)


def run_toy(scene):
    fluid, solid, obs = ToyFluid(), ToySolid(), Collect()
    out = run_coupled(scene, fluid, solid, [obs])
    x = np.array([r.pose[scene.wall.block, 0] for r in obs.recs])
    return out, obs, fluid, solid, x


def test_light_caisson_makes_the_added_mass_dominate() -> None:
    scene = light_scene()
    fluid, solid = ToyFluid(), ToySolid()
    fluid.setup(scene)
    solid.setup(scene)
    assert fluid.m_a > 1.5 * solid.mass  # the premise of the divergence tests


def test_explicit_serial_diverges_at_the_added_mass_ratio() -> None:
    scene = light_scene('coupling.scheme="serial"')
    out, _obs, fluid, solid, x = run_toy(scene)
    assert out.status.status == "completed"
    ref = monolithic(scene, fluid, solid, x.size, 0.01)
    assert np.abs(x).max() > 1e6 * np.abs(ref).max()
    a = np.diff(x, 2)
    growth = np.abs(a[-20:] / a[-21:-1])
    # the staggered scheme's amplification factor is m_a / m per window
    assert np.median(growth) == pytest.approx(fluid.m_a / solid.mass, rel=0.02)


def test_explicit_serial_is_stable_with_the_real_caisson_mass() -> None:
    scene = load_scene("scenarios/paper-caisson.toml",
                       ['coupling.mode="two-way"', "coupling.duration_s=1.0"])
    _out, _obs, fluid, solid, x = run_toy(scene)
    assert fluid.m_a < solid.mass
    ref = monolithic(scene, fluid, solid, x.size, 0.01)
    # lagged added mass: first-order error, but bounded and close to the monolithic answer
    assert np.abs(x - ref).max() < 0.2 * np.abs(ref).max()


@pytest.mark.parametrize("acc,max_it", [("aitken", 8), ("iqn-ils", 6)])
def test_implicit_converges_to_the_monolithic_solution(acc: str, max_it: int) -> None:
    scene = light_scene('coupling.scheme="implicit"', f'coupling.acceleration="{acc}"',
                        "coupling.tolerance=1e-9")
    out, obs, fluid, solid, x = run_toy(scene)
    assert out.status.status == "completed"
    its = [r.iterations for r in obs.recs]
    assert all(r.converged for r in obs.recs)
    assert max(its) <= max_it
    ref = monolithic(scene, fluid, solid, x.size, 0.01)
    assert np.abs(x - ref).max() < 1e-6 * np.abs(ref).max()
    assert all(r.residual_pose < 1e-9 for r in obs.recs)


def test_implicit_without_acceleration_hits_the_cap_with_a_clear_message() -> None:
    scene = light_scene('coupling.scheme="implicit"', 'coupling.acceleration="none"',
                        "coupling.initial_relaxation=1.0", "coupling.max_iterations=20")
    out, obs, *_ = run_toy(scene)
    assert out.status.status == "failed"
    msg = str(out.failure)
    assert "did not converge in 20 iterations" in msg
    assert "window 0" in msg and "unit 'coupling'" in msg
    assert obs.status.windows == 0


def test_parallel_lags_the_pressure_one_window() -> None:
    scene = load_scene("scenarios/paper-caisson.toml",
                       ['coupling.scheme="parallel"', "coupling.duration_s=0.5"])
    _out, obs, *_ = run_toy(scene)
    assert [r.pressure_from for r in obs.recs[:3]] == [0, 0, 1]
    serial = load_scene("scenarios/paper-caisson.toml", ["coupling.duration_s=0.5"])
    _, _, _, _, xs = run_toy(serial)
    _, _, _, _, xp = run_toy(scene)
    assert not np.allclose(xs, xp)  # the lag changes the answer ...
    assert np.abs(xs - xp).max() < 0.1 * np.abs(xs).max()  # ... by a window's worth


def test_aitken_finds_the_exact_relaxation_of_a_linear_map() -> None:
    """For x = H(x) = b + s x (scalar), Aitken's second update lands on the fixed point."""
    s, b = -1.75, 2.0
    acc = Aitken(0.5)
    x = np.array([0.0])
    for _ in range(3):
        x = acc.update(x, b + s * x)
    assert x[0] == pytest.approx(b / (1 - s), rel=1e-12)


def test_iqn_ils_solves_a_linear_system_in_n_plus_one_iterations() -> None:
    """IQN-ILS on x = H(x) = b + S x with S (3x3): exact after 3 secant updates."""
    rng = np.random.default_rng(1)
    S = rng.normal(size=(3, 3))
    b = rng.normal(size=3)
    acc = IqnIls(0.3)
    x = np.zeros(3)
    for _ in range(5):
        x = acc.update(x, b + S @ x)
    assert np.allclose(x, np.linalg.solve(np.eye(3) - S, b), rtol=1e-9, atol=1e-12)
