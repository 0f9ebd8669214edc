"""A minimal FMI 2 co-simulation master over fmpy's FMU2Slave (importable as `fmu_master`
from the tests folder): what an independent master does with the units' FMUs, written against
the FMI API only (no project code steps anything), so its results check the FMUs themselves.

Schemes:
- "parallel": the project's parallel scheme (orchestrator/coupling/explicit.py): window 0
  serial (fluid, then the DDA with the fluid's new pressure), then Jacobi (both units step
  from the outputs of the previous window);
- "jacobi": a standard fixed-step Jacobi master (OMSimulator's): every window, both units
  step with the other's outputs at the window's start, the first window with the outputs
  read after initialisation.
"""

from __future__ import annotations

import re
import shutil
from dataclasses import dataclass, field

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

_INDEXED = re.compile(r"^(?P<name>[A-Za-z_]\w*)\[(?P<i>\d+)\]$")


@dataclass
class Slave:
    """One FMU instance with its indexed-scalar ports."""

    path: str
    name: str
    parameters: dict = field(default_factory=dict)
    log: list = field(default_factory=list)

    def __post_init__(self) -> None:
        md = read_model_description(self.path)
        self.md = md
        self.dir = extract(self.path)
        self.vr: dict[str, dict[str, np.ndarray]] = {"input": {}, "output": {}}
        groups: dict[str, dict[str, list]] = {"input": {}, "output": {}}
        self.by_name = {v.name: v for v in md.modelVariables}
        for v in md.modelVariables:
            m = _INDEXED.match(v.name)
            if m and v.causality in groups:
                groups[v.causality].setdefault(m["name"], []).append((int(m["i"]),
                                                                      v.valueReference))
        for c, sigs in groups.items():
            for sig, pairs in sigs.items():
                self.vr[c][sig] = np.array([vr for _, vr in sorted(pairs)], dtype=np.uint32)
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=self.dir,
                             modelIdentifier=md.coSimulation.modelIdentifier,
                             instanceName=self.name)

    def start(self) -> None:
        from ctypes import byref

        from fmpy import calloc, free
        from fmpy.fmi2 import (
            fmi2CallbackAllocateMemoryTYPE,
            fmi2CallbackFreeMemoryTYPE,
            fmi2CallbackFunctions,
            fmi2CallbackLoggerTYPE,
        )
        from fmpy.logging import addLoggerProxy

        def logger(env, instance, status, category, message):
            self.log.append((status, message.decode(errors="replace")))

        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(logger)
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        addLoggerProxy(byref(cb))
        self._cb = cb
        self.fmu.instantiate(callbacks=cb)
        for key, value in self.parameters.items():
            vr = [self.by_name[key].valueReference]
            if isinstance(value, str):
                self.fmu.setString(vr, [value])
            else:
                self.fmu.setReal(vr, [float(value)])
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()

    def get(self, sig: str) -> np.ndarray:
        return np.array(self.fmu.getReal(self.vr["output"][sig]))

    def set(self, sig: str, values: np.ndarray) -> None:
        self.fmu.setReal(self.vr["input"][sig], np.asarray(values, float).reshape(-1).tolist())

    def step(self, t: float, dt: float) -> None:
        self.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=dt)

    def contacts(self) -> str:
        s = self.fmu.getString([self.by_name["contacts"].valueReference])[0]
        return s.decode() if isinstance(s, bytes) else s

    def stop(self) -> None:
        self.fmu.terminate()
        self.fmu.freeInstance()
        shutil.rmtree(self.dir, ignore_errors=True)


def co_simulate(fluid: Slave, dda: Slave, windows: int, dt: float,
                scheme: str = "parallel") -> dict[str, np.ndarray]:
    """Run `windows` windows; returns the poses (windows, n) after each window, the
    pressures that drove the DDA, and the contact strings."""
    fluid.start()
    dda.start()
    poses, drove, contacts = [], [], []
    pose = dda.get("pose")
    pressure = fluid.get("pressure")  # the initial outputs: what a Jacobi master starts from
    try:
        for k in range(windows):
            t = k * dt
            fluid.set("pose", pose)
            if scheme == "parallel" and k == 0:
                fluid.step(t, dt)
                p_in = fluid.get("pressure")
                dda.set("pressure", p_in)
                dda.step(t, dt)
            elif scheme in ("parallel", "jacobi"):
                p_in = pressure
                dda.set("pressure", p_in)
                fluid.step(t, dt)
                dda.step(t, dt)
            else:
                raise ValueError(scheme)
            pressure = fluid.get("pressure")
            pose = dda.get("pose")
            poses.append(pose)
            drove.append(p_in)
            if "contacts" in dda.by_name:
                contacts.append(dda.contacts())
    finally:
        fluid.stop()
        dda.stop()
    return {"pose": np.array(poses), "pressure_in": np.array(drove), "contacts": contacts}
