"""Coupling algorithms: explicit serial (Gauss-Seidel), explicit parallel (Jacobi) and
implicit (per-window fixed point with Aitken or IQN-ILS acceleration)."""

from __future__ import annotations

from orchestrator.coupling.base import Coupled, CouplingAlgorithm, WindowResult
from orchestrator.coupling.explicit import ParallelScheme, SerialScheme
from orchestrator.coupling.implicit import ConvergenceError, ImplicitScheme
from services.scene.settings_coupling import CouplingSettings


def make_algorithm(settings: CouplingSettings) -> CouplingAlgorithm:
    """The algorithm the scenario's [coupling] section asks for."""
    if settings.scheme == "serial":
        return SerialScheme()
    if settings.scheme == "parallel":
        return ParallelScheme()
    return ImplicitScheme(
        acceleration=settings.acceleration,
        tolerance=settings.tolerance,
        max_iterations=settings.max_iterations,
        initial_relaxation=settings.initial_relaxation,
        two_way=settings.mode == "two-way",
    )


__all__ = [
    "ConvergenceError",
    "Coupled",
    "CouplingAlgorithm",
    "ImplicitScheme",
    "ParallelScheme",
    "SerialScheme",
    "WindowResult",
    "make_algorithm",
]
