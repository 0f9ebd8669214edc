"""Progress bar (rich): simulated time, windows per second, ETA. Silent when stdout is not a
terminal, so logs and CI output stay clean."""

from __future__ import annotations

import sys
import time

from orchestrator.observers.base import RunInfo, RunStatus
from orchestrator.record import WindowRecord


class ProgressBar:
    def __init__(self, enabled: bool | None = None, refresh_s: float = 0.1) -> None:
        self.enabled = sys.stdout.isatty() if enabled is None else enabled
        self.refresh_s = refresh_s
        self._p = None

    def start(self, info: RunInfo) -> None:
        if not self.enabled:
            return
        from rich.progress import (
            BarColumn,
            Progress,
            TextColumn,
            TimeElapsedColumn,
            TimeRemainingColumn,
        )

        self._p = Progress(
            TextColumn("[bold]{task.description}"), BarColumn(),
            TextColumn("t = {task.fields[sim]:.2f}/{task.fields[end]:.2f} s"),
            TextColumn("{task.fields[rate]:.0f} windows/s"), TimeElapsedColumn(),
            TextColumn("ETA"), TimeRemainingColumn(), transient=False,
        )
        self._p.start()
        self._task = self._p.add_task(info.scene.name, total=info.n_windows, sim=0.0,
                                      end=info.n_windows * info.window_s, rate=0.0)
        self._t0 = time.perf_counter()
        self._last = 0.0
        self._dt = info.window_s

    def window(self, rec: WindowRecord) -> None:
        if self._p is None:
            return
        now = time.perf_counter()
        if now - self._last < self.refresh_s:
            return
        self._last = now
        done = rec.index + 1
        self._p.update(self._task, completed=done, sim=rec.t_end,
                       rate=done / max(now - self._t0, 1e-9))

    def finish(self, status: RunStatus) -> None:
        if self._p is None:
            return
        now = time.perf_counter()
        self._p.update(self._task, completed=status.windows, sim=status.windows * self._dt,
                       rate=status.windows / max(now - self._t0, 1e-9))
        self._p.stop()
        self._p = None
