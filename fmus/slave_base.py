"""The FMI 2.0 co-simulation slave that wraps any Unit (pythonfmu).

The FMU carries the resolved scenario (resources/scenario.toml), the project's own packages
(resources/services, resources/fmus: the host needs only Python and the third-party packages
of resources/requirements.txt) and resources/unit.json: which unit to build ("factory" =
"module:Class", "kwargs"), its ports (written at build time, so that instantiating the FMU to
describe it builds no solver), whether it has contacts, and the default experiment.

FMI semantics (FMI 2.0.4 standard, sections 2.2.7-2.2.8 and 4.2):
- each array port is a set of indexed scalars `pressure[0]..` (FMI 2 has no arrays);
- outputs are `initial = "calculated"`: exitInitializationMode sets them to the unit's real
  outputs at the start time (the fluid's hydrostatic pressures, the DDA's zero displacement),
  so a master that reads them before the first doStep gets the true initial state;
- no output depends on an input at the same communication point (a step's outputs come from
  the inputs set before that step): ModelStructure lists every output with
  `dependencies=""`, so a master sees no algebraic loop;
- state get/set/serialise is the unit's own save/restore, so a rollback restores the whole
  solver, not only the registered variables;
- the DDA's contact state (variable in size) is the String output `contacts`: base64 of the
  msgpack map services.protocol.codec writes (points, blocks, normal_force, shear_force,
  state), the same bytes a ZeroMQ `contacts` reply carries.

No method but the constructor lets an exception escape: pythonfmu 0.7's native layer, on a
Python exception, releases the instance's objects and releases them again at
fmi2FreeInstance (a double free). A failure is kept as `last_error`, logged, and makes the
next doStep return fmi2Discard (pythonfmu's status for a step that returns False).

Exit: pythonfmu 0.7's native library keeps a static std::shared_ptr (its interpreter state)
that it also resets from an ELF destructor (onLibraryUnload -> finalizePythonInterpreter).
When the library is still loaded at process exit (the first copy loaded in a process stays:
glibc never unloads it, it defines STB_GNU_UNIQUE symbols), exit() runs the shared_ptr's
destructor first (a __cxa_atexit handler) and _dl_fini the ELF destructor afterwards, which
then releases the already freed control block: a write into a freed 128-byte heap chunk
(valgrind: "Invalid read ... in finalizePythonInterpreter, inside a block of size 128
free'd by __run_exit_handlers"), seen as glibc's "corrupted double-linked list" abort at
exit. In a Python host the slave calls finalizePythonInterpreter itself from Python's
atexit, while the shared_ptr is alive: the later calls then find it empty (release_at_exit).
"""

from __future__ import annotations

import atexit
import base64
import contextlib
import ctypes
import importlib
import json
import os
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any
from xml.etree.ElementTree import Element, SubElement

import numpy as np
from pythonfmu import (
    DefaultExperiment,
    Fmi2Causality,
    Fmi2Initial,
    Fmi2Slave,
    Fmi2Variability,
    Real,
    String,
)
from pythonfmu.enums import Fmi2Status

from services.protocol.codec import decode, encode

_DESCRIBING = False  # True while fmus.build has pythonfmu describe the model (no unit built)


@contextlib.contextmanager
def describing() -> Iterator[None]:
    """While pythonfmu instantiates the slave to write modelDescription.xml, build no unit."""
    global _DESCRIBING
    _DESCRIBING = True
    try:
        yield
    finally:
        _DESCRIBING = False


_RTLD_DI_LINKMAP = 2
_AT_EXIT: set[bytes] = set()  # the dynamic loader's names of the pythonfmu libraries seen


class _LinkMap(ctypes.Structure):
    _fields_ = [("l_addr", ctypes.c_void_p), ("l_name", ctypes.c_char_p)]


def _libdl() -> ctypes.CDLL:
    libdl = ctypes.CDLL(None)
    libdl.dlopen.argtypes, libdl.dlopen.restype = [ctypes.c_char_p, ctypes.c_int], ctypes.c_void_p
    libdl.dlclose.argtypes, libdl.dlclose.restype = [ctypes.c_void_p], ctypes.c_int
    libdl.dlsym.argtypes, libdl.dlsym.restype = [ctypes.c_void_p, ctypes.c_char_p], ctypes.c_void_p
    libdl.dlinfo.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_void_p]
    return libdl


def _loaded(libdl: ctypes.CDLL, name: bytes) -> int | None:
    """A handle (one more reference) on `name` if it is loaded, without loading it."""
    return libdl.dlopen(name, os.RTLD_NOW | os.RTLD_NOLOAD) or None


def _release_at_exit() -> None:
    """Reset each still-loaded pythonfmu library's interpreter state while Python runs, so
    its exit-time destructors find it empty (the double release the module docstring
    describes). Libraries unloaded earlier (fmi2FreeInstance + dlclose) ran it themselves."""
    libdl = _libdl()
    for name in sorted(_AT_EXIT):
        handle = _loaded(libdl, name)
        if handle is None:
            continue
        fn = libdl.dlsym(handle, b"finalizePythonInterpreter")
        if fn:
            ctypes.CFUNCTYPE(None)(fn)()
        libdl.dlclose(handle)


def release_at_exit(resources: str | os.PathLike) -> None:
    """Have `_release_at_exit` handle the FMU library beside `resources` (its binaries/).

    Only in a Python host (sys.orig_argv set by python's own main): there the interpreter
    was not started by pythonfmu, so finalizePythonInterpreter only joins an idle thread.
    In a host where pythonfmu called Py_Initialize, resetting the state would finalise
    Python, so nothing is done there."""
    if not sys.platform.startswith("linux") or not sys.orig_argv:
        return
    binaries = Path(resources).resolve().parent / "binaries"
    if not binaries.is_dir():
        return
    libdl = _libdl()
    for so in sorted(binaries.rglob("*.so")):
        handle = _loaded(libdl, str(so).encode())
        if handle is None:
            continue
        lm = ctypes.POINTER(_LinkMap)()
        if libdl.dlinfo(ctypes.c_void_p(handle), _RTLD_DI_LINKMAP, ctypes.byref(lm)) == 0:
            if not _AT_EXIT:
                atexit.register(_release_at_exit)
            _AT_EXIT.add(lm.contents.l_name)  # the name it was loaded by: found after rmtree
        libdl.dlclose(handle)


def make_unit(spec: dict[str, Any]):
    """Build the unit named by a {"factory": "module:Class", "kwargs": {...}} spec."""
    module, _, cls = spec["factory"].partition(":")
    return getattr(importlib.import_module(module), cls)(**spec.get("kwargs", {}))


def encode_contacts(contacts: dict[str, np.ndarray] | None) -> str:
    """The `contacts` String: base64 of the codec's msgpack (empty string: no contacts)."""
    if contacts is None:
        return ""
    return base64.b64encode(encode(dict(contacts))).decode("ascii")


def decode_contacts(text: str) -> dict[str, np.ndarray] | None:
    """Inverse of encode_contacts (data only: msgpack maps of arrays, never pickle)."""
    if not text:
        return None
    data = decode(base64.b64decode(text, validate=True))
    if not isinstance(data, dict):
        raise ValueError("contacts: not a msgpack map")
    return data


class UnitSlave(Fmi2Slave):
    """Base of the generated slaves; subclasses only give the class (model) name."""

    author = "breakwater-cosim"
    license = "MIT"

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        res = Path(self.resources)
        spec = json.loads((res / "unit.json").read_text())
        self.spec = spec
        self.description = spec.get("description", "breakwater-cosim unit")
        ex = spec["experiment"]
        self.default_experiment = DefaultExperiment(
            start_time=ex["start_s"], stop_time=ex["stop_s"], step_size=ex["step_s"])
        self.shapes_in = {p["name"]: tuple(p["shape"]) for p in spec["ports"]["inputs"]}
        self.shapes_out = {p["name"]: tuple(p["shape"]) for p in spec["ports"]["outputs"]}
        self.inputs = {k: np.zeros(s) for k, s in self.shapes_in.items()}
        self.outputs = {k: np.zeros(s) for k, s in self.shapes_out.items()}
        self.error = ""
        self.has_contacts = bool(spec.get("contacts"))
        self._contacts: str | None = ""
        self.register_variable(String(
            "last_error", causality=Fmi2Causality.local, variability=Fmi2Variability.discrete,
            description="why the last call failed (empty when it did not)",
            getter=lambda: self.error,
        ))
        if self.has_contacts:
            self.register_variable(String(
                "contacts", causality=Fmi2Causality.output,
                variability=Fmi2Variability.discrete, initial=Fmi2Initial.calculated,
                description="contact state after the last step: base64 of msgpack {points, "
                            "blocks, normal_force, shear_force, state} (arrays as "
                            "{__nd__, dtype, shape, data})",
                getter=self._contacts_text,
            ))
        for p in spec["ports"]["inputs"]:
            flat = self.inputs[p["name"]].reshape(-1)
            for i in range(flat.size):
                self.register_variable(Real(
                    f"{p['name']}[{i}]", causality=Fmi2Causality.input,
                    variability=Fmi2Variability.continuous, start=0.0,
                    description=(f"{p['description']} ({p['unit']})" if i == 0 else None),
                    getter=lambda f=flat, i=i: float(f[i]),
                    setter=lambda v, f=flat, i=i: f.__setitem__(i, v),
                ))
        for p in spec["ports"]["outputs"]:
            name = p["name"]
            for i in range(int(np.prod(p["shape"]))):
                self.register_variable(Real(
                    f"{name}[{i}]", causality=Fmi2Causality.output,
                    variability=Fmi2Variability.continuous, initial=Fmi2Initial.calculated,
                    description=(f"{p['description']} ({p['unit']})" if i == 0 else None),
                    getter=lambda n=name, i=i: float(self.outputs[n].reshape(-1)[i]),
                ))
        self.unit = None
        if not _DESCRIBING:
            release_at_exit(res)
            self._build_unit(res)

    def _build_unit(self, res: Path) -> None:
        """The scene and the unit, set up (at fmi2Instantiate: a failure here makes
        fmi2Instantiate return NULL with the reason logged, which pythonfmu handles safely)."""
        from services.scene.builder import build_scene
        from services.scene.load import parse_scenario_text

        text = (res / "scenario.toml").read_text()
        self.scene = build_scene(parse_scenario_text(text, "<fmu scenario>"), text)
        self.unit = make_unit(self.spec)
        ports = self.unit.setup(self.scene)
        got = ({p.name: tuple(p.shape) for p in ports.inputs},
               {p.name: tuple(p.shape) for p in ports.outputs})
        if got != (self.shapes_in, self.shapes_out):
            self.unit.close()
            raise ValueError(f"the unit's ports {got} differ from the FMU's "
                             f"{(self.shapes_in, self.shapes_out)}: rebuild the FMU")

    # FMI description ----------------------------------------------------------------------
    def to_xml(self, model_options: dict[str, str] | None = None) -> Element:
        """pythonfmu's description plus the true ModelStructure: every output (and initial
        unknown) with no direct dependency on an input."""
        root = super().to_xml(model_options or {})
        structure = root.find("ModelStructure")
        assert structure is not None
        outputs = structure.find("Outputs")
        if outputs is not None:
            for u in outputs:
                u.set("dependencies", "")
            initial = SubElement(structure, "InitialUnknowns")
            for u in outputs:
                SubElement(initial, "Unknown", attrib={"index": u.get("index", ""),
                                                       "dependencies": ""})
        return root

    # Life cycle ---------------------------------------------------------------------------
    def _fail(self, message: str) -> None:
        self.error = message
        self.log(message, status=Fmi2Status.error, category="logStatusError")

    def exit_initialization_mode(self) -> None:
        """Outputs at the start time: the unit's own `outputs()` where it has one (the fluid
        unit's pressures on the probes), zeros otherwise (the DDA's pose is the displacement
        from the start, zero by definition)."""
        if self.unit is None:
            return self._fail("the unit was not built (terminated?)")
        fn = getattr(self.unit, "outputs", None)
        if callable(fn):
            try:
                self._take(fn())
            except Exception as exc:
                self._fail(f"initial outputs: {type(exc).__name__}: {exc}")
        self._contacts = None

    def _take(self, out: dict[str, np.ndarray]) -> None:
        for name, value in out.items():
            if name in self.outputs:
                self.outputs[name] = np.asarray(value, dtype=float).reshape(
                    self.shapes_out[name]).copy()

    def do_step(self, current_time: float, step_size: float) -> bool:
        if self.unit is None:
            self._fail("doStep on a unit that was not built or was terminated")
            return False
        if self.error:  # a failure kept from a call that could not report it
            self.log(self.error, status=Fmi2Status.error, category="logStatusError")
            return False
        try:
            out = self.unit.step(current_time, step_size, self.inputs)
        except Exception as exc:
            self._fail(f"{type(exc).__name__}: {exc}")
            return False
        self._take(out)
        self._contacts = None
        return True

    def _contacts_text(self) -> str:
        if self._contacts is None:
            try:
                fn = getattr(self.unit, "contact_state", None)
                self._contacts = encode_contacts(fn() if fn is not None else None)
            except Exception as exc:
                self._fail(f"contacts: {type(exc).__name__}: {exc}")
                self._contacts = ""
        return self._contacts

    def terminate(self) -> None:
        unit, self.unit = self.unit, None
        if unit is not None:
            try:
                unit.close()
            except Exception as exc:
                self._fail(f"close: {type(exc).__name__}: {exc}")

    # Whole-solver state for fmi2GetFMUstate / fmi2SetFMUstate / (de)serialisation.
    def _get_fmu_state(self) -> dict[str, Any]:
        try:
            if self.unit is None:
                raise RuntimeError("no unit (terminated?)")
            return {"unit": self.unit.save(),
                    "inputs": {k: v.copy() for k, v in self.inputs.items()},
                    "outputs": {k: v.copy() for k, v in self.outputs.items()}}
        except Exception as exc:
            self._fail(f"getFMUstate: {type(exc).__name__}: {exc}")
            return {"error": self.error}

    def _set_fmu_state(self, state: dict[str, Any]) -> None:
        try:
            if "error" in state:
                raise ValueError(state["error"])
            if self.unit is None:
                raise RuntimeError("no unit (terminated?)")
            self.unit.restore(state["unit"])
            for k, v in state["inputs"].items():
                self.inputs[k][...] = np.asarray(v, dtype=float).reshape(self.shapes_in[k])
            for k, v in state["outputs"].items():
                self.outputs[k] = np.asarray(v, dtype=float).reshape(self.shapes_out[k]).copy()
            self.error = ""
            self._contacts = None
        except Exception as exc:
            self._fail(f"setFMUstate: {type(exc).__name__}: {exc}")

    @staticmethod
    def _fmu_state_to_bytes(state: dict[str, Any]) -> bytes:
        try:
            return encode(state)
        except Exception as exc:
            return encode({"error": f"serializeFMUstate: {type(exc).__name__}: {exc}"})

    @staticmethod
    def _fmu_state_from_bytes(state: bytes) -> dict[str, Any]:
        try:
            data = decode(bytes(state))
            if not (isinstance(data, dict) and ("error" in data or {"unit", "inputs",
                                                                    "outputs"} <= set(data))):
                raise ValueError("not a breakwater-cosim FMU state")
            return data
        except Exception as exc:
            return {"error": f"deSerializeFMUstate: {type(exc).__name__}: {exc}"}
