"""The native proxy FMU (fmus/proxy: C, libzmq, no Python inside): a valid FMI 2.0
co-simulation FMU that forwards every call to the units' ZeroMQ services.

References: fmpy's validator for the model description (FMI 2.0.4 schema and rules); the
`cosim run --set coupling.transport=zmq` run against the same services for the values (the
same requests cross the same sockets, so the poses agree to round-off: 1e-12 m); the unit
wire protocol v2 (leases, CURVE) of the real services.
"""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from ports import free_port

from fmus.proxy.build import build_proxy_fmu
from services.scene import load_scene

ROOT = Path(__file__).resolve().parents[1]
SCEN = str(ROOT / "scenarios/paper-caisson.toml")
# SGN on the paper scene for speed: outside its measured envelope, so it must be asked for
SETS = ["coupling.duration_s=0.1", "fluid.proceed_outside_validity=true"]
WINDOWS = 10

pytestmark = pytest.mark.skipif(
    subprocess.run(["sh", "-c", "command -v cc"], capture_output=True).returncode != 0,
    reason="no C compiler")


def _wait_up(endpoint: str) -> None:
    """Until the service answers a ping (it imports its solver first)."""
    from services.protocol.client import ZmqUnit
    from services.protocol.unit import UnitError

    for _ in range(60):
        client = ZmqUnit(endpoint, "svc", timeout_s=5.0)
        try:
            client.ping(5.0)
            return
        except UnitError:
            continue
        finally:
            client._sock.close(0)
    raise AssertionError(f"{endpoint} never answered")


@pytest.fixture(scope="module")
def services():
    """The fluid and DDA services in their own processes, as `python -m services.X`."""
    ports = {"fluid": free_port(), "dda": free_port()}
    procs = [subprocess.Popen([sys.executable, "-m", f"services.{name}", "--bind",
                               f"tcp://127.0.0.1:{port}"], cwd=ROOT, stderr=subprocess.DEVNULL)
             for name, port in ports.items()]
    endpoints = {k: f"tcp://127.0.0.1:{p}" for k, p in ports.items()}
    for e in endpoints.values():
        _wait_up(e)
    yield endpoints
    for p in procs:
        p.terminate()
        p.wait(10)


@pytest.fixture(scope="module")
def proxies(services, tmp_path_factory) -> dict[str, Path]:
    scene = load_scene(SCEN, SETS)
    out = tmp_path_factory.mktemp("proxy")
    return {kind: build_proxy_fmu(scene, kind, services[kind], out, "sgn" if kind == "fluid"
                                  else None, timeout_s=300.0) for kind in ("fluid", "dda")}


def test_proxy_fmus_pass_fmpy_validate_and_hold_no_python(proxies) -> None:
    import zipfile

    from fmpy import read_model_description
    from fmpy.validation import validate_fmu

    for kind, path in proxies.items():
        assert validate_fmu(str(path)) == [], kind
        md = read_model_description(str(path))
        assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
        assert all(u.dependencies == [] for u in md.outputs)
        with zipfile.ZipFile(path) as z:
            names = z.namelist()
            so = z.read(f"binaries/linux64/{md.coSimulation.modelIdentifier}.so")
        assert not any(n.endswith(".py") for n in names)
        assert b"libzmq.so" in so and b"libpython" not in so and b"Py_Initialize" not in so
        # msgpack-c linked in from Debian's static archive, or else the description says so
        assert (b"libmsgpackc.so" in so) == ("libmsgpackc2" in md.description), kind
        assert "documentation/sources/include/fmi2Functions.h" in names


MASTER = """
    import json, sys, numpy as np
    sys.path.insert(0, sys.argv[1])
    from fmu_master import Slave, co_simulate
    res = co_simulate(Slave(sys.argv[2], "fluid"), Slave(sys.argv[3], "dda"), int(sys.argv[4]),
                      0.01, sys.argv[5])
    np.save(sys.argv[6], res["pose"])
    json.dump(res["contacts"], open(sys.argv[6] + ".json", "w"))
"""


def _master(fluid: Path, dda: Path, scheme: str, out: Path) -> tuple[np.ndarray, list[str]]:
    import json

    proc = subprocess.run([sys.executable, "-c", textwrap.dedent(MASTER), str(ROOT / "tests"),
                           str(fluid), str(dda), str(WINDOWS), scheme, str(out)],
                          capture_output=True, text=True, timeout=900, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return np.load(out), json.loads(Path(str(out) + ".json").read_text())


def test_proxies_stepped_by_fmpy_give_the_zmq_transport_poses(services, proxies,
                                                              tmp_path) -> None:
    """fmpy loads the native binaries and steps them as the project's parallel scheme does;
    `cosim run --coupling parallel` over the zmq transport on the same services gives the
    same poses, and the proxy's contacts String carries the /dda/contacts of that run."""
    from fmus.slave_base import decode_contacts
    from orchestrator.cli import main
    from orchestrator.readback import read_run

    pose, contacts = _master(proxies["fluid"], proxies["dda"], "parallel", tmp_path / "p.npy")
    out = tmp_path / "zmq"
    sets = [*SETS, 'coupling.transport="zmq"', f'coupling.fluid_endpoint="{services["fluid"]}"',
            f'coupling.dda_endpoint="{services["dda"]}"']
    assert main(["run", SCEN, "--out", str(out), "--fluid", "sgn", "--coupling", "parallel",
                 "--no-progress", *[a for s in sets for a in ("--set", s)]]) == 0
    run = read_run(out / "run.mcap")
    assert run.n_windows == WINDOWS
    ref = run.pose.reshape(WINDOWS, -1)
    assert np.abs(pose - ref).max() <= 1e-12
    assert np.abs(ref).max() > 1e-6  # the blocks moved: the comparison is not of zeros
    last = decode_contacts(contacts[-1])
    logged = run.contacts[-1]
    assert np.allclose(np.asarray(last["points"]), np.asarray(logged["points"]), rtol=0,
                       atol=1e-12)
    assert np.allclose(np.asarray(last["normal_force"]), np.asarray(logged["normal_force"]),
                       rtol=0, atol=1e-6)


DEAD = """
    import sys, time
    sys.path.insert(0, sys.argv[1])
    from fmu_master import Slave
    s = Slave(sys.argv[2], "dda", parameters={"endpoint": sys.argv[3], "timeout_s": 1.0})
    try:
        s.start()
    except Exception as exc:
        print("INIT", exc, s.log[-1] if s.log else "", flush=True)
    else:
        raise SystemExit("initialisation against a dead service must fail")
    print("DONE", flush=True)
"""

DIES = """
    import os, signal, sys, numpy as np
    sys.path.insert(0, sys.argv[1])
    from fmu_master import Slave
    s = Slave(sys.argv[2], "dda", parameters={"endpoint": sys.argv[3], "timeout_s": 20.0})
    s.start()
    n = len(s.vr["input"]["pressure"])
    s.set("pressure", np.zeros(n)); s.step(0.0, 0.01)
    os.kill(int(sys.argv[4]), signal.SIGKILL)
    try:
        s.step(0.01, 0.01)
    except Exception as exc:
        print("STEP", exc, "|", s.log[-1][1], flush=True)
    else:
        raise SystemExit("a step against a dead service must fail")
    s.stop()
    print("DONE", flush=True)
"""


def test_a_dead_service_is_an_error_not_a_hang(proxies, tmp_path) -> None:
    port = free_port()  # nothing listens here
    proc = subprocess.run([sys.executable, "-c", textwrap.dedent(DEAD), str(ROOT / "tests"),
                           str(proxies["dda"]), f"tcp://127.0.0.1:{port}"],
                          capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert proc.returncode == 0 and "DONE" in proc.stdout, proc.stderr[-2000:]
    assert "status 3" in proc.stdout  # fmi2Error
    assert "no reply to 'ping' within 1 s" in proc.stdout

    # a service that dies between two steps: doStep returns fmi2Error with the reason logged
    port = free_port()
    svc = subprocess.Popen([sys.executable, "-m", "services.dda", "--bind",
                            f"tcp://127.0.0.1:{port}"], cwd=ROOT, stderr=subprocess.DEVNULL)
    try:
        _wait_up(f"tcp://127.0.0.1:{port}")
        proc = subprocess.run([sys.executable, "-c", textwrap.dedent(DIES),
                               str(ROOT / "tests"), str(proxies["dda"]),
                               f"tcp://127.0.0.1:{port}", str(svc.pid)],
                              capture_output=True, text=True, timeout=600, cwd=ROOT)
    finally:
        svc.kill()
        svc.wait(10)
    assert proc.returncode == 0 and "DONE" in proc.stdout, proc.stderr[-2000:]
    assert "fmi2DoStep failed with status 3" in proc.stdout
    assert "no reply to 'step' within 20 s" in proc.stdout.partition("|")[2]


def test_proxy_speaks_curve_and_carries_the_lease(tmp_path) -> None:
    """The real DDA service with CURVE keys from `cosim keys`: it serves only authorised
    clients and every request after setup must carry the lease setup gave. The proxy with the
    client's keys in its resources steps, rolls back bit for bit and reads the contacts; the
    same proxy built without keys gets no answer (an error within its timeout, no hang)."""
    from fmus.host import FmuUnit
    from orchestrator.cli import main

    keys = tmp_path / "keys"
    assert main(["keys", str(keys)]) == 0
    port = free_port()
    endpoint = f"tcp://127.0.0.1:{port}"
    svc = subprocess.Popen([sys.executable, "-m", "services.dda", "--bind", endpoint,
                            "--keys", str(keys)], cwd=ROOT, stderr=subprocess.DEVNULL)
    try:
        scene = load_scene(SCEN, SETS)
        fmu = build_proxy_fmu(scene, "dda", endpoint, tmp_path / "fmu", keys_dir=keys,
                              timeout_s=300.0)
        unit = FmuUnit(fmu, "dda", {"pose": (scene.n_blocks, 3)})
        for _ in range(60):  # until the service is up (it imports its solver first)
            try:
                unit.setup(scene)
                break
            except Exception:
                unit = FmuUnit(fmu, "dda", {"pose": (scene.n_blocks, 3)})
        p = np.full(scene.probes.count, 1e4)
        a = unit.step(0.0, 0.01, {"pressure": p})
        state = unit.save()
        b = unit.step(0.01, 0.01, {"pressure": p})
        unit.restore(state)
        c = unit.step(0.01, 0.01, {"pressure": p})
        assert np.array_equal(b["pose"], c["pose"]) and not np.array_equal(a["pose"], b["pose"])
        assert unit.contact_state()["points"].shape[1] == 2
        unit.close()

        plain = build_proxy_fmu(scene, "dda", endpoint, tmp_path / "plain", timeout_s=1.0)
        other = FmuUnit(plain, "dda", {"pose": (scene.n_blocks, 3)})
        with pytest.raises(Exception, match="no reply to 'ping'"):
            other.setup(scene)
    finally:
        svc.terminate()
        svc.wait(20)
