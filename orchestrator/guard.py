"""A guard around a unit: times its calls, checks every signal it emits is finite and of the
declared shape, and turns any exception into a SignalError naming the unit and signal."""

from __future__ import annotations

import time
from collections.abc import Mapping

import numpy as np

from orchestrator.errors import SignalError
from services.protocol.unit import Ports, Unit, UnitError


class GuardedUnit:
    """Wraps a Unit after `setup`; `step_s` and `state_s` accumulate wall time."""

    def __init__(self, name: str, unit: Unit, ports: Ports) -> None:
        self.name = name
        self.unit = unit
        self.ports = ports
        self.shapes = {p.name: tuple(p.shape) for p in ports.outputs}
        self.input_names = tuple(p.name for p in ports.inputs)
        self.step_s = 0.0
        self.state_s = 0.0
        self.steps = 0

    def _fail(self, signal: str, exc: BaseException) -> SignalError:
        if isinstance(exc, SignalError):
            return exc
        msg = str(exc) if isinstance(exc, UnitError) else f"{type(exc).__name__}: {exc}"
        return SignalError(self.name, signal, msg)

    def step(self, t: float, dt: float, inputs: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        signal = ",".join(self.input_names) or "-"
        t0 = time.perf_counter()
        try:
            out = self.unit.step(t, dt, inputs)
        except (KeyboardInterrupt, SystemExit):
            raise
        except BaseException as exc:
            raise self._fail(f"step({signal})", exc) from exc
        finally:
            self.step_s += time.perf_counter() - t0
            self.steps += 1
        return self.check(out)

    @property
    def can_overlap(self) -> bool:
        """The unit can be stepped in the background (begin_step/end_step: a remote unit)."""
        return hasattr(self.unit, "begin_step") and hasattr(self.unit, "end_step")

    def begin_step(self, t: float, dt: float, inputs: Mapping[str, np.ndarray]) -> None:
        """Start a step without waiting for it (see can_overlap); end_step collects it."""
        self._t_begin = time.perf_counter()
        try:
            self.unit.begin_step(t, dt, inputs)  # type: ignore[attr-defined]
        except (KeyboardInterrupt, SystemExit):
            raise
        except BaseException as exc:
            raise self._fail(f"step({','.join(self.input_names)})", exc) from exc

    def end_step(self) -> dict[str, np.ndarray]:
        try:
            out = self.unit.end_step()  # type: ignore[attr-defined]
        except (KeyboardInterrupt, SystemExit):
            raise
        except BaseException as exc:
            raise self._fail(f"step({','.join(self.input_names)})", exc) from exc
        finally:
            self.last_interval = (self._t_begin, time.perf_counter())
            self.step_s += self.last_interval[1] - self._t_begin
            self.steps += 1
        return self.check(out)

    def check(self, out: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Every declared output present, of its shape, finite."""
        res: dict[str, np.ndarray] = {}
        for name, shape in self.shapes.items():
            if name not in out:
                raise SignalError(self.name, name, "declared output missing from step()")
            a = np.array(out[name], dtype=float)  # a copy: a unit may reuse its buffers
            if a.shape != shape:
                raise SignalError(
                    self.name, name, f"shape {a.shape}, expected {shape} (declared by setup)"
                )
            if not np.isfinite(a.sum()):  # one reduction; NaN and Inf propagate into it
                bad = np.flatnonzero(~np.isfinite(a.ravel()))
                if bad.size == 0:
                    raise SignalError(self.name, name, "values too large (their sum overflows)")
                kind = "NaN" if np.isnan(a.ravel()[bad[0]]) else "Inf"
                raise SignalError(
                    self.name, name,
                    f"{kind} in {bad.size} of {a.size} values (first at flat index {bad[0]})",
                )
            res[name] = a
        return res

    def save(self) -> bytes:
        t0 = time.perf_counter()
        try:
            return self.unit.save()
        except (KeyboardInterrupt, SystemExit):
            raise
        except BaseException as exc:
            raise self._fail("save", exc) from exc
        finally:
            self.state_s += time.perf_counter() - t0

    def restore(self, state: bytes) -> None:
        t0 = time.perf_counter()
        try:
            self.unit.restore(state)
        except (KeyboardInterrupt, SystemExit):
            raise
        except BaseException as exc:
            raise self._fail("restore", exc) from exc
        finally:
            self.state_s += time.perf_counter() - t0

    def take_times(self) -> tuple[float, float]:
        """(step seconds, save/restore seconds) since the last call; resets the counters."""
        s, r = self.step_s, self.state_s
        self.step_s = self.state_s = 0.0
        return s, r
