"""A Unit backed by an FMU, stepped through fmpy (the orchestrator's `fmu` transport).

Arrays cross as indexed scalars (`pressure[0]..`); save/restore use fmi2GetFMUstate plus
(de)serialisation, which the slaves implement with the unit's own full state.
"""

from __future__ import annotations

import re
import shutil
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from services.protocol.unit import Port, Ports, UnitError
from services.scene.model import Scene

_TERMINATED: list = []
_INSTANTIATED: set[str] = set()
_INDEXED = re.compile(r"^(?P<name>[A-Za-z_]\w*)\[(?P<i>\d+)\]$")


class FmuUnit:
    """One FMU instance as a Unit; `name` is how errors name it.

    pythonfmu 0.7 cannot instantiate a model again in a process where an instance of it has
    already stepped (its second constructor fails to find the slave class; PythonFMU issue
    #228 reports the same), so each FMU model runs once per process: a second `setup` of the
    same model is refused with a clear error, and tests run FMUs in subprocesses.
    """

    def __init__(self, path: str | Path, name: str, shapes: Mapping[str, tuple] | None = None):
        self.path = Path(path)
        self.name = name
        self.shapes = dict(shapes or {})
        self._fmu = None
        self._dir: str | None = None

    def setup(self, scene: Scene) -> Ports:
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave

        if not self.path.exists():
            raise UnitError(self.name, f"FMU not found: {self.path}")
        md = read_model_description(str(self.path))
        groups: dict[str, dict[str, list[tuple[int, int]]]] = {"input": {}, "output": {}}
        self._error_vr = next(
            (v.valueReference for v in md.modelVariables if v.name == "last_error"), None)
        for v in md.modelVariables:
            m = _INDEXED.match(v.name)
            if m and v.causality in groups:
                pair = (int(m["i"]), v.valueReference)
                groups[v.causality].setdefault(m["name"], []).append(pair)
        self._vr: dict[str, np.ndarray] = {}
        ports: dict[str, list[Port]] = {"input": [], "output": []}
        for causality, sigs in groups.items():
            for sig, pairs in sigs.items():
                pairs.sort()
                self._vr[sig] = np.array([vr for _, vr in pairs], dtype=np.uint32)
                shape = self.shapes.get(sig, (len(pairs),))
                if int(np.prod(shape)) != len(pairs):
                    raise UnitError(self.name, f"FMU {self.path.name} has {len(pairs)} values of "
                                               f"'{sig}', the scene needs shape {shape}: the FMU "
                                               "was built for another scenario")
                ports[causality].append(Port(sig, tuple(shape), ""))
        self.ports = Ports(tuple(ports["input"]), tuple(ports["output"]),
                           {"model": md.modelName, "fmi": md.fmiVersion})
        key = md.modelName
        if key in _INSTANTIATED:
            raise UnitError(self.name, f"FMU model {key} was already instantiated in this "
                                       "process; pythonfmu 0.7 supports one instance per model "
                                       "and process (run each co-simulation in its own process)")
        _INSTANTIATED.add(key)
        self._dir = extract(str(self.path))
        self._fmu = FMU2Slave(guid=md.guid, unzipDirectory=self._dir,
                              modelIdentifier=md.coSimulation.modelIdentifier,
                              instanceName=self.name)
        try:
            self._fmu.instantiate()
            self._fmu.setupExperiment(startTime=0.0)
            self._fmu.enterInitializationMode()
            self._fmu.exitInitializationMode()
        except Exception as exc:
            raise UnitError(self.name, f"FMU {self.path.name} failed to initialise: {exc}") from exc
        return self.ports

    def step(self, t: float, dt: float, inputs: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        fmu = self._fmu
        for p in self.ports.inputs:
            if p.name in inputs:
                vals = np.asarray(inputs[p.name], dtype=float).reshape(-1)
                fmu.setReal(self._vr[p.name], vals.tolist())
        try:
            fmu.doStep(currentCommunicationPoint=t, communicationStepSize=dt)
        except Exception as exc:
            why = ""
            if self._error_vr is not None:
                try:
                    why = fmu.getString([self._error_vr])[0]
                    why = why.decode() if isinstance(why, bytes) else why
                except Exception:
                    why = ""
            raise UnitError(self.name, f"doStep at t = {t:g} s failed: {why or exc}") from exc
        return {p.name: np.array(fmu.getReal(self._vr[p.name])).reshape(p.shape)
                for p in self.ports.outputs}

    def save(self) -> bytes:
        fmu = self._fmu
        state = fmu.getFMUstate()
        try:
            return bytes(fmu.serializeFMUstate(state))
        finally:
            fmu.freeFMUstate(state)

    def restore(self, state: bytes) -> None:
        fmu = self._fmu
        s = fmu.deSerializeFMUstate(state)
        try:
            fmu.setFMUstate(s)
        finally:
            fmu.freeFMUstate(s)

    def close(self) -> None:
        if self._fmu is not None:
            try:
                self._fmu.terminate()
            finally:
                # Terminated, never freed: with pythonfmu 0.7 a new instance after the last one
                # was freed fails or crashes the process (seen here; PythonFMU issue #228), so
                # the terminated instance is kept until the process ends.
                _TERMINATED.append(self._fmu)
                self._fmu = None
        if self._dir is not None:
            shutil.rmtree(self._dir, ignore_errors=True)
            self._dir = None
