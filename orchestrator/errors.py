"""Why a run stopped: a failing unit, a non-finite signal, or a coupling that did not converge.

The message always names the unit, the signal and the window, so a user knows where to look.
"""

from __future__ import annotations


class SignalError(RuntimeError):
    """Raised by a guard: `unit` produced (or choked on) `signal`. No window yet."""

    def __init__(self, unit: str, signal: str, message: str) -> None:
        self.unit = unit
        self.signal = signal
        self.message = message
        super().__init__(f"unit '{unit}', signal '{signal}': {message}")


class RunFailure(RuntimeError):
    """The run stopped in window `window` (t in [t, t + dt])."""

    def __init__(
        self, unit: str, signal: str, window: int, t: float, dt: float, message: str
    ) -> None:
        self.unit = unit
        self.signal = signal
        self.window = window
        self.t = t
        self.dt = dt
        self.message = message
        super().__init__(
            f"unit '{unit}', signal '{signal}', window {window} "
            f"(t = {t:.6g}..{t + dt:.6g} s): {message}"
        )
