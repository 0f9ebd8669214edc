"""A Unit backed by an FMU, stepped through fmpy (the orchestrator's `fmu` transport).

Arrays cross as indexed scalars (`pressure[0]..`); save/restore use fmi2GetFMUstate plus
(de)serialisation, which the slaves implement with the unit's own full state; a `contacts`
String output (base64 msgpack) becomes `contact_state()`, so FMU runs fill /dda/contacts.
Works for the Python FMUs (fmus.build) and the native proxy FMUs (fmus.proxy) alike.
"""

from __future__ import annotations

import re
import shutil
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from services.protocol.unit import Port, Ports, UnitError
from services.scene.model import Scene

_INDEXED = re.compile(r"^(?P<name>[A-Za-z_]\w*)\[(?P<i>\d+)\]$")


class FmuUnit:
    """One FMU instance as a Unit; `name` is how errors name it.

    `parameters` sets the FMU's parameters (e.g. a proxy's `endpoint`) before initialisation.
    """

    def __init__(self, path: str | Path, name: str, shapes: Mapping[str, tuple] | None = None,
                 parameters: Mapping[str, float | str] | None = None):
        self.path = Path(path)
        self.name = name
        self.shapes = dict(shapes or {})
        self.parameters = dict(parameters or {})
        self._fmu = None
        self._dir: str | None = None
        self.log: list[str] = []  # messages the FMU logged (fmi2CallbackLogger)

    def setup(self, scene: Scene) -> Ports:
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave

        if not self.path.exists():
            raise UnitError(self.name, f"FMU not found: {self.path}")
        md = read_model_description(str(self.path))
        groups: dict[str, dict[str, list[tuple[int, int]]]] = {"input": {}, "output": {}}
        by_name = {v.name: v for v in md.modelVariables}
        self._error_vr = by_name["last_error"].valueReference if "last_error" in by_name else None
        self._contacts_vr = (by_name["contacts"].valueReference
                             if "contacts" in by_name else None)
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
        self._dir = extract(str(self.path))
        self._fmu = FMU2Slave(guid=md.guid, unzipDirectory=self._dir,
                              modelIdentifier=md.coSimulation.modelIdentifier,
                              instanceName=self.name)
        try:
            self._fmu.instantiate(callbacks=self._callbacks(), loggingOn=False)
            for key, value in self.parameters.items():
                if key not in by_name:
                    raise UnitError(self.name, f"FMU {self.path.name} has no parameter {key!r}")
                vr = [by_name[key].valueReference]
                if isinstance(value, str):
                    self._fmu.setString(vr, [value])
                else:
                    self._fmu.setReal(vr, [float(value)])
            self._fmu.setupExperiment(startTime=0.0)
            self._fmu.enterInitializationMode()
            self._fmu.exitInitializationMode()
        except UnitError:
            raise
        except Exception as exc:
            raise UnitError(self.name, f"FMU {self.path.name} failed to initialise: "
                                       f"{self._why(exc)}") from exc
        if self._contacts_vr is not None:
            self.contact_state = self._contact_state
        return self.ports

    def _callbacks(self):
        from fmpy import calloc, free
        from fmpy.fmi2 import (
            fmi2CallbackAllocateMemoryTYPE,
            fmi2CallbackFreeMemoryTYPE,
            fmi2CallbackFunctions,
            fmi2CallbackLoggerTYPE,
        )

        def logger(env, instance, status, category, message):
            text = message.decode(errors="replace") if message else ""
            self.log.append(text)

        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(logger)
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        try:  # fmpy's C shim formats the logger's printf-style message before our callback
            from ctypes import byref

            from fmpy.logging import addLoggerProxy

            addLoggerProxy(byref(cb))
        except Exception:
            pass
        self._cb = cb  # the callbacks must outlive the instance
        return cb

    def _why(self, exc: Exception) -> str:
        why = ""
        if self._fmu is not None and self._error_vr is not None:
            try:
                why = self._fmu.getString([self._error_vr])[0]
                why = why.decode() if isinstance(why, bytes) else why
            except Exception:
                why = ""
        return why or (self.log[-1] if self.log else "") or str(exc)

    def initial_outputs(self) -> dict[str, np.ndarray]:
        """The outputs after initialisation, before any step (what a Jacobi master reads)."""
        fmu = self._fmu
        return {p.name: np.array(fmu.getReal(self._vr[p.name])).reshape(p.shape)
                for p in self.ports.outputs}

    def step(self, t: float, dt: float, inputs: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        fmu = self._fmu
        for p in self.ports.inputs:
            if p.name in inputs:
                vals = np.asarray(inputs[p.name], dtype=float).reshape(-1)
                fmu.setReal(self._vr[p.name], vals.tolist())
        try:
            fmu.doStep(currentCommunicationPoint=t, communicationStepSize=dt)
        except Exception as exc:
            raise UnitError(self.name, f"doStep at t = {t:g} s failed: {self._why(exc)}") from exc
        return self.initial_outputs()

    def _contact_state(self) -> dict[str, np.ndarray]:
        from fmus.slave_base import decode_contacts

        text = self._fmu.getString([self._contacts_vr])[0]
        text = text.decode() if isinstance(text, bytes) else text
        c = decode_contacts(text)
        if c is None:
            return {"points": np.zeros((0, 2)), "blocks": np.zeros((0, 2), int),
                    "normal_force": np.zeros(0), "shear_force": np.zeros(0),
                    "state": np.zeros(0, int)}
        return c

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
        fmu, self._fmu = self._fmu, None
        if fmu is not None:
            try:
                fmu.terminate()
            finally:
                fmu.freeInstance()  # also unloads the FMU's shared library
        if self._dir is not None:
            shutil.rmtree(self._dir, ignore_errors=True)
            self._dir = None
