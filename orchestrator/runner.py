"""The lockstep loop: set the units up, advance them window by window with a coupling
algorithm, hand every accepted window to the observers, and always tell the observers how
the run ended (completed, failed, interrupted), so the MCAP file is always finished.

SIGTERM and SIGHUP (what `docker stop`, `timeout`, schedulers and a closed terminal send) end
a run exactly as Ctrl-C does: they raise Terminated, a KeyboardInterrupt, at the next Python
instruction. While the observers finish, further signals are held back, so a second Ctrl-C
cannot leave the log unfinished. An observer that cannot write (a full disk: OSError) ends
the run as a failure, the log finished with the windows it holds."""

from __future__ import annotations

import contextlib
import signal
import threading
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np

from orchestrator.coupling import Coupled, CouplingAlgorithm, make_algorithm
from orchestrator.errors import RunFailure, SignalError
from orchestrator.guard import GuardedUnit
from orchestrator.observers.base import Observer, RunInfo, RunStatus
from orchestrator.record import WindowRecord
from services.protocol.unit import ETA, POSE, PRESSURE, VELOCITY, Ports, Unit
from services.scene.errors import ScenarioError
from services.scene.model import Scene

CONTACT_KEYS = ("points", "blocks", "normal_force", "shear_force", "state")
# Optional: each contact's bond id and the bonds made (blocks, length, time made, failure time
# or -1, failure mode 0 intact / 1 tension / 2 shear / 3 lost), from a DDA unit with bonds.
BOND_KEYS = ("bond", "bond_blocks", "bond_length", "bond_made_t", "bond_failed_t", "bond_mode")


@dataclass
class RunOutcome:
    status: RunStatus
    failure: RunFailure | None
    wall_s: float
    step_s: dict[str, float]  # total step wall time per unit


class Terminated(KeyboardInterrupt):
    """The run was ended by a signal other than Ctrl-C; `signum` says which."""

    def __init__(self, signum: int) -> None:
        self.signum = signum
        super().__init__(signal.Signals(signum).name)


TERMINATING = (signal.SIGTERM, signal.SIGHUP)
_HANDLED = (signal.SIGINT, *TERMINATING)


class _Signals:
    """Whether a signal may raise now, and the signals held back meanwhile."""

    defer = False
    pending: list[int] = []  # noqa: RUF012 (process-wide on purpose)


def _interrupt_for(signum: int) -> KeyboardInterrupt:
    return KeyboardInterrupt() if signum == signal.SIGINT else Terminated(signum)


def _on_signal(signum, _frame) -> None:
    if _Signals.defer:
        _Signals.pending.append(signum)
        return
    raise _interrupt_for(signum)


@contextlib.contextmanager
def terminate_as_interrupt() -> Iterator[None]:
    """Within: Ctrl-C raises KeyboardInterrupt and SIGTERM/SIGHUP raise Terminated, except
    inside `deferred_signals()`, where they wait (main thread only; elsewhere a no-op)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = {s: signal.signal(s, _on_signal) for s in _HANDLED}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)


@contextlib.contextmanager
def deferred_signals(raise_after: bool = True) -> Iterator[None]:
    """Within: Ctrl-C, SIGTERM and SIGHUP are held back, so code that must not be cut in the
    middle (handing a window to the MCAP writer: a frame half in the pipe would be written
    twice; finishing the log) runs to its end. On leaving, the first signal held is raised
    when `raise_after`, else dropped. Nested uses act as one."""
    if _Signals.defer:
        yield
        return
    _Signals.defer = True
    try:
        yield
    except BaseException:
        _Signals.defer = False
        _Signals.pending.clear()
        raise
    _Signals.defer = False
    held, _Signals.pending[:] = list(_Signals.pending), []
    if held and raise_after:
        raise _interrupt_for(held[0])


def window_count(duration_s: float, window_s: float) -> int:
    n = duration_s / window_s
    if abs(n - round(n)) > 1e-6 * max(1.0, n):
        raise ScenarioError(
            "coupling.window_s",
            f"duration {duration_s:g} s is not a whole number of windows of {window_s:g} s",
        )
    return round(n)


def _interruption(exc: BaseException) -> KeyboardInterrupt | None:
    """The Ctrl-C or Terminated behind `exc`, if any. A signal handler's exception raised while
    a compiled function (numba) is running surfaces as a SystemError caused by it, which a
    guard then reports as the unit's failure; the run must end as interrupted instead."""
    seen: set[int] = set()
    e: BaseException | None = exc
    while e is not None and id(e) not in seen:
        if isinstance(e, KeyboardInterrupt):
            return e
        seen.add(id(e))
        e = e.__cause__ or e.__context__
    return None


def _setup(name: str, unit: Unit, scene: Scene) -> Ports:
    try:
        return unit.setup(scene)
    except (KeyboardInterrupt, SystemExit, ScenarioError):
        raise  # a scenario the unit cannot run is the user's to fix: exit status 2
    except Exception as exc:
        ki = _interruption(exc)
        if ki is not None:
            raise ki from None
        if getattr(exc, "busy", False):  # a service serving another orchestrator: refused
            raise ScenarioError(f"coupling.{name}_endpoint", str(exc)) from None
        raise RunFailure(name, "setup", 0, 0.0, 0.0, f"{type(exc).__name__}: {exc}") from exc
    except BaseException as exc:
        raise RunFailure(name, "setup", 0, 0.0, 0.0, f"{type(exc).__name__}: {exc}") from exc


def _check_ports(scene: Scene, pf: Ports, pd: Ports) -> None:
    want = {PRESSURE: (scene.probes.count,), POSE: (scene.n_blocks, 3)}
    for unit, ports, sig in (("fluid", pf, PRESSURE), ("dda", pd, POSE)):
        try:
            shape = tuple(ports.output(sig).shape)
        except StopIteration:
            raise RunFailure(unit, sig, 0, 0.0, 0.0, "not among the unit's outputs") from None
        if shape != want[sig]:
            raise RunFailure(unit, sig, 0, 0.0, 0.0,
                             f"declares shape {shape}; the scene needs {want[sig]}")


def _contacts(dda: GuardedUnit) -> dict[str, np.ndarray] | None:
    fn = getattr(dda.unit, "contact_state", None)
    if fn is None:
        return None
    try:
        c = fn()
    except (KeyboardInterrupt, SystemExit):
        raise
    except BaseException as exc:
        raise SignalError(dda.name, "contacts", f"{type(exc).__name__}: {exc}") from exc
    out = {}
    for k in CONTACT_KEYS:
        a = np.asarray(c[k])
        if a.dtype.kind == "f" and not np.isfinite(a.sum()):
            raise SignalError(dda.name, f"contacts.{k}", "NaN or Inf in the contact state")
        out[k] = a
    if all(k in c for k in BOND_KEYS):
        out.update({k: np.asarray(c[k]) for k in BOND_KEYS})
    return out


def run_coupled(
    scene: Scene,
    fluid: Unit,
    dda: Unit,
    observers: Sequence[Observer] = (),
    algorithm: CouplingAlgorithm | None = None,
    scenario_text: str = "",
) -> RunOutcome:
    """Run the scene's [coupling] settings to the end or to the first failure.

    Raises KeyboardInterrupt (Terminated for SIGTERM/SIGHUP) after finishing the observers;
    returns the outcome otherwise."""
    with terminate_as_interrupt():
        return _run_coupled(scene, fluid, dda, observers, algorithm, scenario_text)


def _run_coupled(scene, fluid, dda, observers, algorithm, scenario_text) -> RunOutcome:
    cs = scene.scenario.coupling
    dt = cs.window_s
    t_run = time.perf_counter()
    failure: RunFailure | None = None
    units_info: dict[str, dict[str, str]] = {}
    gf = gd = None
    try:
        n = window_count(cs.duration_s, dt)
        alg = algorithm or make_algorithm(cs)
        pf = _setup("fluid", fluid, scene)
        units_info["fluid"] = dict(pf.info)
        pd = _setup("dda", dda, scene)
        units_info["dda"] = dict(pd.info)
        _check_ports(scene, pf, pd)
        gf, gd = GuardedUnit("fluid", fluid, pf), GuardedUnit("dda", dda, pd)
    except RunFailure as exc:
        failure = exc
    except BaseException:
        for obs in observers:  # nothing was started: let observers drop what they hold
            abort = getattr(obs, "abort", None)
            if abort is not None:
                abort()
        for unit in (fluid, dda):
            try:
                unit.close()
            except Exception:
                pass
        raise
    info = RunInfo(scene, scenario_text or scene.source_text, n, dt, cs.scheme, cs.mode,
                   units_info)
    started: list[Observer] = []
    done = 0
    status = "completed"
    step_s = {"fluid": 0.0, "dda": 0.0}
    import gc

    gc.freeze()  # the units' long-lived set-up objects leave the collector's rounds
    try:
        with deferred_signals():
            for obs in observers:
                obs.start(info)
                started.append(obs)
        if failure is None:
            assert gf is not None and gd is not None
            zero = np.zeros((scene.n_blocks, 3))
            c = Coupled(gf, gd, zero, zero.copy())
            obs_s = 0.0
            n_gauges = scene.gauges.count
            for k in range(n):
                t = k * dt
                t0 = time.perf_counter()
                try:
                    res = alg.advance(c, k, t, dt)
                    alg.accept(c, res)
                    contacts = _contacts(gd)
                except SignalError as exc:
                    ki = _interruption(exc)
                    if ki is not None:  # a signal landed inside a unit's compiled code
                        raise ki from None
                    raise RunFailure(exc.unit, exc.signal, k, t, dt, exc.message) from exc
                fs, fr = gf.take_times()
                ds, dr = gd.take_times()
                step_s["fluid"] += fs
                step_s["dda"] += ds
                orch = time.perf_counter() - t0 - fs - fr - ds - dr + res.overlap_s + obs_s
                fo = res.fluid_out
                rec = WindowRecord(
                    index=k, t=t, dt=dt, pressure=fo[PRESSURE],
                    eta=fo.get(ETA, np.zeros(n_gauges)),
                    velocity=fo.get(VELOCITY, np.zeros((n_gauges, 2))),
                    pose=res.dda_out[POSE], pose_in=res.pose_in, pressure_from=res.pressure_from,
                    iterations=res.iterations, residual_pose=res.residual_pose,
                    residual_pressure=res.residual_pressure, converged=res.converged,
                    contacts=contacts,
                    wall={"fluid": fs, "dda": ds, "save_restore": fr + dr, "orchestrator": orch},
                )
                t1 = time.perf_counter()
                try:
                    with deferred_signals():  # window k reaches every observer, whole
                        for obs in started:
                            obs.window(rec)
                        done = k + 1
                except OSError as exc:  # a full disk: the log holds windows 0 .. k-1
                    raise RunFailure("orchestrator", "log", k, t, dt, str(exc)) from exc
                obs_s = time.perf_counter() - t1
    except RunFailure as exc:
        failure = exc
    except KeyboardInterrupt as exc:
        status = "interrupted"
        how = (f"terminated by {signal.Signals(exc.signum).name}"
               if isinstance(exc, Terminated) else "interrupted")
        raise
    finally:
        with deferred_signals(raise_after=False):
            if failure is not None:
                status = "failed"
            st = RunStatus(status, done, str(failure) if failure else "",
                           failure.unit if failure else "", failure.signal if failure else "",
                           failure.window if failure else -1, time.perf_counter() - t_run)
            if status == "interrupted":
                st.message = f"{how} after {done} windows"
            finish_error: Exception | None = None
            for obs in observers:  # never started (one failed to start): drop what they hold
                abort = getattr(obs, "abort", None)
                if obs not in started and abort is not None:
                    abort()
            for obs in reversed(started):
                try:
                    obs.finish(st)
                except Exception as exc:  # finish the others first, then report it
                    finish_error = finish_error or exc
            for unit in (fluid, dda):
                try:
                    unit.close()
                except Exception:
                    pass
            gc.unfreeze()
    if finish_error is not None:
        raise finish_error
    return RunOutcome(st, failure, st.wall_s, step_s)


def n_windows(scene: Scene) -> int:
    cs = scene.scenario.coupling
    return window_count(cs.duration_s, cs.window_s)


__all__ = ["RunOutcome", "Terminated", "deferred_signals", "n_windows", "run_coupled",
           "terminate_as_interrupt", "window_count"]
