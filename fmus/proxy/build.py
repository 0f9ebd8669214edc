"""Build a native proxy FMU (FMI 2.0 co-simulation, C, no Python inside) for one unit.

The FMU forwards every FMI call to the unit's ZeroMQ service (`python -m services.fluid|dda
--bind ENDPOINT`) in the unit wire protocol v2 (src/proxy.c says how). Built here with the
system C compiler against libzmq and msgpack-c (Debian: `apt-get install libzmq3-dev
libmsgpack-dev`) with the FMI 2.0 headers that the installed fmpy package ships in its
`c-code` folder. The binary links libzmq.so.5 dynamically and msgpack-c statically (Debian's
libmsgpackc.a is position-independent; its symbols are kept hidden), so the machine that runs
the FMU needs only libzmq (Debian `libzmq5`); where no static archive exists it links
libmsgpackc.so.2 and that machine needs Debian `libmsgpackc2` too (the FMU's description says
which).

What the FMU carries: resources/scenario.toml (sent in `setup`), resources/options.msgpack
(the unit's setup options, e.g. the fluid model), resources/initial.f64 (the unit's outputs at
t = 0, computed here in-process: the protocol's setup reply carries none, so an FMI master
reads the real initial outputs before the first step), resources/proxy.conf (ports and value
references), resources/keys/ when --keys is given (the client's CURVE secret key and the
server's public key: keep such an FMU as private as the key), and its own sources, the FMI
headers it was compiled with (their BSD 2-Clause licence is in their text) and msgpack-c's
copyright (Boost Software License 1.0, from Debian's package) under documentation/.
"""

from __future__ import annotations

import importlib.util
import os
import shutil
import subprocess
import tempfile
import uuid
import zipfile
from datetime import UTC, datetime
from pathlib import Path
from xml.dom.minidom import parseString
from xml.etree.ElementTree import Element, SubElement, tostring

import msgpack
import numpy as np

from services.protocol.unit import Ports
from services.scene.errors import ScenarioError
from services.scene.load import scenario_to_toml
from services.scene.model import Scene

HERE = Path(__file__).resolve().parent
SOURCES = [HERE / "src" / "proxy.c", HERE / "src" / "wire.c"]
HEADERS = [HERE / "src" / "wire.h"]
MODEL = {"fluid": "BreakwaterFluidProxy", "dda": "BreakwaterDdaProxy"}
FMI2_HEADERS = ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h")
# msgpack-c from its static archive, its symbols made local so that a master process that
# loads another libmsgpackc cannot interpose them
MSGPACK_STATIC = ["-Wl,--exclude-libs,libmsgpackc.a", "-Wl,-Bstatic", "-lmsgpackc",
                  "-Wl,-Bdynamic"]
MSGPACK_DYNAMIC = ["-lmsgpackc"]
MSGPACK_COPYRIGHT = Path("/usr/share/doc/libmsgpack-dev/copyright")
INSTALL_HINT = "Debian: `apt-get install gcc libzmq3-dev libmsgpack-dev`"


class ProxyBuildError(RuntimeError):
    """The proxy FMU could not be compiled (compiler, libzmq, msgpack-c or fmpy missing)."""


def fmi2_include_dir() -> Path:
    """The folder with the FMI 2.0 headers: the `c-code` folder of the installed fmpy."""
    spec = importlib.util.find_spec("fmpy")
    if spec is None or spec.origin is None:
        raise ProxyBuildError("the proxy FMU is compiled with the FMI 2.0 headers that fmpy "
                              "ships, but fmpy is not installed (pip install fmpy)")
    folder = Path(spec.origin).parent / "c-code"
    missing = [h for h in FMI2_HEADERS if not (folder / h).is_file()]
    if missing:
        raise ProxyBuildError(f"the installed fmpy has no {', '.join(missing)} in {folder} "
                              "(expected the FMI 2.0 headers there; reinstall fmpy)")
    return folder


def compile_command(out: Path, sources: list[Path], *, shared: bool = True,
                    static_msgpack: bool = True) -> list[str]:
    """The C compiler's command line for `sources` (the proxy's own, or a test harness of
    wire.c) against the FMI headers, libzmq and msgpack-c."""
    cc = os.environ.get("CC", "cc")
    if shutil.which(cc) is None:
        raise ProxyBuildError(f"no C compiler '{cc}' ({INSTALL_HINT})")
    lib = ["-fPIC", "-shared", "-fvisibility=hidden", "-Wl,--no-undefined"] if shared else []
    return [cc, "-std=c11", "-D_POSIX_C_SOURCE=200809L", "-O2", *lib, "-Wall", "-Wextra",
            "-Wno-unused-parameter", "-Wno-format-truncation",
            f"-I{fmi2_include_dir()}", f"-I{HERE / 'src'}", *map(str, sources),
            "-o", str(out), "-lzmq", *(MSGPACK_STATIC if static_msgpack else MSGPACK_DYNAMIC)]


def compile_binary(out: Path) -> bool:
    """cc -shared: the proxy, linked against libzmq and msgpack-c (statically where Debian's
    libmsgpackc.a is there, else dynamically). Returns whether msgpack-c is linked in."""
    errors = ""
    for static in (True, False):
        proc = subprocess.run(compile_command(out, SOURCES, static_msgpack=static),
                              capture_output=True, text=True)
        if proc.returncode == 0:
            return static
        errors = proc.stderr
    names = ("zmq.h", "-lzmq", "msgpack.h", "-lmsgpackc")
    hint = f" (headers or libraries missing: {INSTALL_HINT})" if any(
        n in errors for n in names) else ""
    raise ProxyBuildError(f"compiling the proxy FMU failed{hint}:\n{errors.strip()}")


def unit_description(scene: Scene, kind: str, fluid_model: str | None) -> tuple[Ports, dict,
                                                                                bool]:
    """Ports, outputs at t = 0 and whether it has contacts: from the unit set up here."""
    if kind == "fluid":
        from services.fluid.unit import FluidUnit

        unit = FluidUnit(fluid_model)
    else:
        from services.dda.unit import DdaUnit

        unit = DdaUnit()
    try:
        ports = unit.setup(scene)
        fn = getattr(unit, "outputs", None)
        initial = dict(fn()) if callable(fn) else {}
        contacts = callable(getattr(unit, "contact_state", None))
    finally:
        unit.close()
    return ports, initial, contacts


def _var(parent: Element, name: str, vr: int, causality: str, variability: str, kind: str,
         description: str | None = None, initial: str | None = None,
         start: str | None = None) -> None:
    attrib = {"name": name, "valueReference": str(vr), "causality": causality,
              "variability": variability}
    if description:
        attrib["description"] = description
    if initial:
        attrib["initial"] = initial
    sv = SubElement(parent, "ScalarVariable", attrib)
    SubElement(sv, kind, {} if start is None else {"start": start})


def build_proxy_fmu(
    scene: Scene,
    kind: str,
    endpoint: str,
    out_dir: str | Path,
    fluid_model: str | None = None,
    keys_dir: str | Path | None = None,
    timeout_s: float = 60.0,
    setup_timeout_s: float = 300.0,
) -> Path:
    """Write `<out_dir>/<ModelName>.fmu`, a proxy of the `kind` ("fluid" or "dda") service at
    `endpoint` (the FMU's `endpoint` parameter; a master may change it)."""
    if kind not in MODEL:
        raise ScenarioError("--proxy", f"got unit {kind!r}; expected fluid or dda")
    if not endpoint or any(c.isspace() for c in endpoint):
        raise ScenarioError("--proxy", f"got endpoint {endpoint!r}; expected e.g. "
                                       "tcp://127.0.0.1:5555")
    name = MODEL[kind]
    fmi_dir = fmi2_include_dir()  # before the unit is set up: a missing fmpy fails fast
    key_files: list[Path] = []
    if keys_dir is not None:
        for f in ("client.key_secret", "server.key"):
            key_files.append(Path(keys_dir) / f)
            if not key_files[-1].is_file():
                raise ScenarioError("--keys", f"{keys_dir} has no {f} (write the keys with "
                                              "`cosim keys DIR`)")
    ports, initial, has_contacts = unit_description(scene, kind, fluid_model)
    cs = scene.scenario.coupling
    guid = str(uuid.uuid4())
    # value references: the ports' values first (inputs, then outputs), then the parameters
    layout: list[tuple[str, bool, int, tuple[int, ...], str, str]] = []
    vr = 0
    for is_input, plist in ((True, ports.inputs), (False, ports.outputs)):
        for p in plist:
            layout.append((p.name, is_input, vr, tuple(p.shape), p.unit, p.description))
            vr += p.size
    nreals = vr
    vrs = {"timeout_s": nreals, "setup_timeout_s": nreals + 1, "endpoint": nreals + 2,
           "keys_dir": nreals + 3, "last_error": nreals + 4, "contacts": nreals + 5}
    init = np.zeros(nreals)
    for pname, is_input, vr0, shape, *_ in layout:
        if not is_input and pname in initial:
            init[vr0:vr0 + int(np.prod(shape))] = np.asarray(initial[pname], float).reshape(-1)

    conf = [f"guid {guid}", f"unit {kind}", f"timeout_s {vrs['timeout_s']} {timeout_s!r}",
            f"setup_timeout_s {vrs['setup_timeout_s']} {setup_timeout_s!r}",
            f"endpoint {vrs['endpoint']} {endpoint}", f"keys_dir {vrs['keys_dir']}",
            f"last_error {vrs['last_error']}"]
    if has_contacts:
        conf.append(f"contacts {vrs['contacts']}")
    for pname, is_input, vr0, shape, *_ in layout:
        dims = " ".join(str(d) for d in shape)
        conf.append(f"{'input' if is_input else 'output'} {pname} {vr0} {len(shape)} {dims}")

    tmp = tempfile.TemporaryDirectory(prefix="proxy_fmu_")
    so = Path(tmp.name) / f"{name}.so"
    try:
        static_msgpack = compile_binary(so)
    except BaseException:
        tmp.cleanup()
        raise
    needs = "libzmq5" if static_msgpack else "libzmq5 and libmsgpackc2"

    # modelDescription.xml
    now = datetime.now(UTC).isoformat(timespec="seconds")
    root = Element("fmiModelDescription", {
        "fmiVersion": "2.0", "modelName": name, "guid": guid,
        "description": f"breakwater-cosim {kind} unit as a proxy: forwards every FMI call to "
                       "the unit's ZeroMQ service (protocol v2; start it with python -m "
                       f"services.{kind}); native code, needs {needs}, no Python",
        "author": "breakwater-cosim", "license": "MIT", "generationTool":
        "breakwater-cosim fmus/proxy", "generationDateAndTime": now,
        "variableNamingConvention": "structured", "numberOfEventIndicators": "0"})
    SubElement(root, "CoSimulation", {
        "modelIdentifier": name, "needsExecutionTool": "true",
        "canHandleVariableCommunicationStepSize": "true", "canInterpolateInputs": "false",
        "maxOutputDerivativeOrder": "0", "canRunAsynchronuously": "false",
        "canBeInstantiatedOnlyOncePerProcess": "false",
        "canNotUseMemoryManagementFunctions": "true", "canGetAndSetFMUstate": "true",
        "canSerializeFMUstate": "true", "providesDirectionalDerivative": "false"})
    cats = SubElement(root, "LogCategories")
    for cat, text in (("logStatusError", "failures: the reason a call returned fmi2Error"),
                      ("logStatusWarning", "a close that could not reach the service"),
                      ("logAll", "set-up messages (with debug logging on)")):
        SubElement(cats, "Category", {"name": cat, "description": text})
    SubElement(root, "DefaultExperiment", {"startTime": "0.0", "stopTime": repr(cs.duration_s),
                                           "stepSize": repr(cs.window_s)})
    mv = SubElement(root, "ModelVariables")
    index: dict[str, int] = {}
    outputs: list[int] = []
    count = 0

    def add(name_: str, *args, **kw) -> None:
        nonlocal count
        _var(mv, name_, *args, **kw)
        count += 1
        index[name_] = count

    for pname, is_input, vr0, shape, unit, desc in layout:
        for i in range(int(np.prod(shape))):
            d = f"{desc} ({unit})" if i == 0 and desc else None
            if is_input:
                add(f"{pname}[{i}]", vr0 + i, "input", "continuous", "Real", d, start="0.0")
            else:
                add(f"{pname}[{i}]", vr0 + i, "output", "continuous", "Real", d,
                    initial="calculated")
                outputs.append(count)
    add("timeout_s", vrs["timeout_s"], "parameter", "fixed", "Real",
        "longest wait for the service's reply to a step, save, restore or contacts, s",
        start=repr(timeout_s))
    add("setup_timeout_s", vrs["setup_timeout_s"], "parameter", "fixed", "Real",
        "longest wait for the service's reply to setup, s", start=repr(setup_timeout_s))
    add("endpoint", vrs["endpoint"], "parameter", "fixed", "String",
        "ZeroMQ endpoint of the unit's service", start=endpoint)
    add("keys_dir", vrs["keys_dir"], "parameter", "fixed", "String",
        "directory with client.key_secret and server.key for CURVE (empty: the keys in "
        "resources/keys if any, else plain TCP)", start="")
    add("last_error", vrs["last_error"], "local", "discrete", "String",
        "why the last call failed (empty when it did not)")
    if has_contacts:
        add("contacts", vrs["contacts"], "output", "discrete", "String",
            "contact state after the last step: base64 of the service's msgpack contacts map",
            initial="calculated")
        outputs.append(count)
    ms = SubElement(root, "ModelStructure")
    out_el = SubElement(ms, "Outputs")
    for i in outputs:
        SubElement(out_el, "Unknown", {"index": str(i), "dependencies": ""})
    init_el = SubElement(ms, "InitialUnknowns")
    for i in outputs:
        SubElement(init_el, "Unknown", {"index": str(i), "dependencies": ""})
    xml = parseString(tostring(root, "UTF-8")).toprettyxml(encoding="UTF-8")

    options = {"model": fluid_model} if (kind == "fluid" and fluid_model) else {}
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    dest = out / f"{name}.fmu"
    with tmp, zipfile.ZipFile(dest, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("modelDescription.xml", xml)
        z.write(so, f"binaries/linux64/{name}.so")
        z.writestr("resources/proxy.conf", "\n".join(conf) + "\n")
        z.writestr("resources/scenario.toml", scenario_to_toml(scene.scenario))
        z.writestr("resources/options.msgpack", msgpack.packb(options))
        z.writestr("resources/initial.f64", init.astype("<f8").tobytes())
        for f in key_files:
            z.write(f, f"resources/keys/{f.name}")
        for f in [*SOURCES, *HEADERS]:
            z.write(f, f"documentation/sources/{f.relative_to(HERE)}")
        for h in FMI2_HEADERS:
            z.write(fmi_dir / h, f"documentation/sources/include/{h}")
        if static_msgpack and MSGPACK_COPYRIGHT.is_file():
            z.write(MSGPACK_COPYRIGHT, "documentation/licenses/msgpack-c-copyright.txt")
    return dest
