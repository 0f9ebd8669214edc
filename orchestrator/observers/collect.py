"""Run collector: the accepted windows kept in memory, as the RunData that reading the run's
MCAP back would give, so that `cosim run` writes its summary without decoding the log it has
just written (reading a 30 s paper run back costs about 0.9 s of JSON and array building, a
sixth of the whole SGN run).

The messages are built by the same functions the MCAP encoder uses (scene_message,
window_message, contacts_message, status_message, each through `finite`), so the summary is
the one `summarise(read_run(log))` gives; tests/test_collect.py checks that on runs with and
without bonds. Only the last window's contacts are kept (the summary reads the bonds from
it): a RunData from here holds `contacts` of length 1 at most.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from orchestrator.observers.base import RunInfo, RunStatus
from orchestrator.observers.mcap_encode import (
    contacts_message,
    finite,
    scene_message,
    status_message,
    window_message,
)
from orchestrator.readback import RunData, window_nans
from orchestrator.record import WindowRecord


class RunCollector:
    """Observer keeping every accepted window's signals (copies: a unit may reuse its
    buffers) for `run_data()`."""

    def __init__(self, path: str | Path = "") -> None:
        self.path = Path(path)
        self.scene: dict | None = None
        self.t: list[float] = []
        self.pressure: list[np.ndarray] = []
        self.eta: list[np.ndarray] = []
        self.velocity: list[np.ndarray] = []
        self.pose: list[np.ndarray] = []
        self.overtopping: list[np.ndarray] = []
        self.windows: list[dict] = []
        self.last_contacts: tuple[int, float, dict[str, np.ndarray]] | None = None
        self.status: dict | None = None

    def start(self, info: RunInfo) -> None:
        self.scene = finite(scene_message(info))

    def window(self, rec: WindowRecord) -> None:
        self.t.append(float(rec.t_end))
        self.pressure.append(np.array(rec.pressure, dtype=float))
        self.eta.append(np.array(rec.eta, dtype=float))
        self.velocity.append(np.array(rec.velocity, dtype=float))
        self.pose.append(np.array(rec.pose, dtype=float))
        if rec.overtopping is not None:
            self.overtopping.append(np.array(rec.overtopping, dtype=float))
        self.windows.append(window_nans(finite(window_message(rec))))
        if rec.contacts is not None:
            self.last_contacts = (rec.index, rec.t_end,
                                  {k: np.array(v) for k, v in rec.contacts.items()})

    def finish(self, status: RunStatus) -> None:
        self.status = finite(status_message(status))

    def run_data(self) -> RunData:
        """The windows accepted so far (None before `start`)."""
        if self.scene is None:
            raise RuntimeError("the run never started: no scene collected")
        n_probes = len(self.scene["probes"]["points"])
        n_gauges = len(self.scene["gauges"]["names"])
        n_blocks = len(self.scene["blocks"])

        def stack(rows: list[np.ndarray], shape: tuple[int, ...]) -> np.ndarray:
            return (np.array(rows, dtype=float).reshape(len(rows), *shape) if rows
                    else np.zeros((0, *shape)))

        contacts = ([] if self.last_contacts is None
                    else [finite(contacts_message(*self.last_contacts))])
        return RunData(
            path=self.path, scene=self.scene, t=np.array(self.t, dtype=float),
            pressure=stack(self.pressure, (n_probes,)), eta=stack(self.eta, (n_gauges,)),
            velocity=stack(self.velocity, (n_gauges, 2)), pose=stack(self.pose, (n_blocks, 3)),
            windows=self.windows, contacts=contacts, status=self.status,
            overtopping=stack(self.overtopping, (2,)))
