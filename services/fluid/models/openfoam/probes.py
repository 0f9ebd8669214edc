"""Read OpenFOAM probe files while the solver writes them (one flushed line per sample), and
the forces function object's force.dat once written."""

from __future__ import annotations

from pathlib import Path

import numpy as np


class ProbeFile:
    """Incremental reader of postProcessing/<name>/<start>/<field>: time, then the values of
    every probe (scalars, or vectors written as "(x y z)")."""

    def __init__(self, path: Path, n_probes: int, vector: bool = False) -> None:
        self.path = path
        self.n = n_probes
        self.vector = vector
        self.times: list[float] = []
        self.rows: list[np.ndarray] = []
        self._offset = 0
        self._partial = ""

    def poll(self) -> int:
        """Read what has been written since the last poll; returns the number of rows."""
        if not self.path.exists():
            return len(self.times)
        with open(self.path) as fh:
            fh.seek(self._offset)
            chunk = fh.read()
            self._offset = fh.tell()
        text = self._partial + chunk
        lines = text.split("\n")
        self._partial = lines.pop()  # an unfinished line waits for the next poll
        for line in lines:
            line = line.strip()
            if not line or line.startswith("#"):
                continue
            vals = line.replace("(", " ").replace(")", " ").split()
            nums = np.array([float(v) for v in vals])
            width = 3 if self.vector else 1
            if len(nums) != 1 + width * self.n:
                continue
            self.times.append(float(nums[0]))
            row = nums[1:]
            self.rows.append(row.reshape(self.n, 3) if self.vector else row)
        return len(self.times)

    def at(self, t: float, tol: float) -> np.ndarray | None:
        """The row sampled at time t (within tol), or None if not written yet."""
        if not self.times or self.times[-1] < t - tol:
            return None
        i = int(np.searchsorted(self.times, t - tol))
        i = min(i, len(self.times) - 1)
        if abs(self.times[i] - t) <= tol:
            return self.rows[i]
        # Between two samples (a time the solver did not land on): linear interpolation.
        j = max(i - 1, 0)
        t0, t1 = self.times[j], self.times[i]
        w = 0.0 if t1 == t0 else (t - t0) / (t1 - t0)
        return (1 - w) * self.rows[j] + w * self.rows[i]


def read_force_dat(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """(times, pressure force (n, 3)) from a forces function object's force.dat, whose rows
    are time, then total, pressure and viscous forces as "(x y z)" each."""
    times, rows = [], []
    for line in Path(path).read_text().splitlines():
        if not line.strip() or line.startswith("#"):
            continue
        nums = [float(v) for v in line.replace("(", " ").replace(")", " ").split()]
        times.append(nums[0])
        rows.append(nums[4:7])
    return np.array(times), np.array(rows).reshape(-1, 3)
