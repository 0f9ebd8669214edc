"""A unit service that cannot be taken over or crashed by a message (services/protocol/server.py,
wire protocol v2), tested on the real services started as `python -m services.dda|fluid`.

Each defect of the issue is shown: non-map and multi-frame messages killed the service (now:
error replies, and the next run is served); a crafted `restore` ran a shell command (now:
refused, the file it would create never appears); any client could `shutdown` or replace
another's unit (now: leases); a DDA step with dt = 1e6 wedged the service, deaf to SIGTERM (now:
dt bounded by the window, and a step past the deadline is abandoned while the service keeps
answering); no authentication (now: CURVE keys from `cosim keys`); `python -m services.dda`
defaulted to the fluid's port and printed "serving" before its bind failed."""

from __future__ import annotations

import os
import pickle
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import msgpack
import numpy as np
import pytest
import zmq
from ports import free_port

from orchestrator.cli import main
from services.protocol.client import BusyError, ZmqUnit
from services.protocol.codec import decode, encode
from services.protocol.unit import UnitError
from services.scene import load_scene

# SGN on the paper scene although it neglects the overtopping (its validity envelope
# refuses the scene; these tests are not about the fluid)
SGN = ["--fluid", "sgn", "--set", "fluid.proceed_outside_validity=true"]
ROOT = Path(__file__).resolve().parents[1]
TESTS = Path(__file__).resolve().parent
SCEN = "scenarios/paper-caisson.toml"
# SGN on the paper scene for speed: outside its measured envelope, so it must be asked for
SGN = ["--fluid", "sgn", "--set", "fluid.proceed_outside_validity=true"]
ENV = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), str(TESTS)])}


def start_service(module: str, *args: str, factory: str | None = None):
    """A service process and its endpoint; waits for "serving" (printed after the bind)."""
    port = free_port()
    endpoint = f"tcp://127.0.0.1:{port}"
    if factory is None:
        cmd = [sys.executable, "-m", module, "--bind", endpoint, *args]
    else:
        code = ("import sys; from services.protocol.server import main; "
                f"sys.exit(main({factory!r}, {module!r}, sys.argv[1:]))")
        cmd = [sys.executable, "-c", code, "--bind", endpoint, *args]
    proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, env=ENV, cwd=ROOT)
    line = proc.stderr.readline().decode()
    assert "serving on" in line, line + proc.stderr.read().decode()
    return proc, endpoint


def stop(proc) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        proc.wait(20)


def raw(endpoint: str, frames: list[bytes], timeout_s: float = 10.0):
    """Send `frames` from a bare REQ socket; the decoded reply (None if no reply)."""
    ctx = zmq.Context.instance()
    s = ctx.socket(zmq.REQ)
    s.setsockopt(zmq.LINGER, 0)
    s.connect(endpoint)
    try:
        s.send_multipart(frames)
        if not s.poll(int(timeout_s * 1000)):
            return None
        return decode(s.recv())
    finally:
        s.close(0)


@pytest.fixture(scope="module")
def dda_service():
    proc, endpoint = start_service("services.dda")
    yield endpoint
    stop(proc)


@pytest.fixture(scope="module")
def scene():
    return load_scene(SCEN, ["fluid.proceed_outside_validity=true"])  # SGN, for speed


def _nd(dtype: str, shape, data: bytes) -> dict:
    return {"__nd__": True, "dtype": dtype, "shape": shape, "data": data}


MALFORMED = {
    "array": msgpack.packb([1, 2, 3]),
    "int": msgpack.packb(5),
    "nil": msgpack.packb(None),
    "garbage": b"\xc1\xff\x00junk",
    "empty": b"",
    "deep": b"\x91" * 100000 + b"\xc0",
    "op not str": encode({"op": 5}),
    "unknown op": encode({"op": "rm -rf"}),
    "no op": encode({}),
    "step without lease": encode({"op": "step", "t": 0.0, "dt": 0.01}),
    "setup scenario not text": encode({"op": "setup", "scenario": 5}),
    "setup options not a map": encode({"op": "setup", "scenario": "", "options": [1]}),
    "setup dunder option": encode({"op": "setup", "scenario": "", "options": {"__class__": 1}}),
    "complex array": msgpack.packb({"op": "ping", "a": _nd("<c16", [1], b"\0" * 16)}),
    "object array": msgpack.packb({"op": "ping", "a": _nd("|O", [1], b"\0" * 8)}),
    "short array": msgpack.packb({"op": "ping", "a": _nd("<f8", [4], b"\0" * 8)}),
    "negative shape": msgpack.packb({"op": "ping", "a": _nd("<f8", [-1], b"")}),
}


def test_malformed_messages_get_error_replies_and_the_next_run_is_served(
        dda_service, tmp_path, capsys) -> None:
    for why, body in MALFORMED.items():
        reply = raw(dda_service, [body])
        assert isinstance(reply, dict) and reply["ok"] is False and reply["error"], why
    two = raw(dda_service, [encode({"op": "ping"}), encode({"op": "ping"})])
    assert two["ok"] is False and "one frame" in two["error"]
    bad_setup = raw(dda_service, [encode({"op": "setup", "scenario": "[[[ not toml"})])
    assert bad_setup["ok"] is False and "TOML" in bad_setup["error"]
    ping = raw(dda_service, [encode({"op": "ping"})])
    assert ping == {"ok": True, "name": "dda", "protocol": 2, "leased": False, "secure": False}
    # ... and a real run is served next (the fluid in-process, the DDA over the wire)
    unit = ZmqUnit(dda_service, "dda", timeout_s=60)
    s = load_scene(SCEN, ["coupling.duration_s=0.05"])
    unit.setup(s)
    p = {"pressure": np.zeros(s.probes.count)}
    poses = [unit.step(0.01 * k, 0.01, p)["pose"] for k in range(5)]
    unit.close()
    from services.dda.unit import DdaUnit

    local = DdaUnit()
    local.setup(s)
    assert all(np.array_equal(a, local.step(0.01 * k, 0.01, p)["pose"])
               for k, a in enumerate(poses))


def test_crafted_restore_over_the_wire_runs_nothing(dda_service, scene, tmp_path) -> None:
    """The issue's exploit: a `restore` whose state is a pickle that runs `touch FILE`."""
    target = tmp_path / "pwned"

    class Touch:
        def __reduce__(self):
            return (os.system, (f"touch {target}",))

    unit = ZmqUnit(dda_service, "dda", timeout_s=60)
    unit.setup(scene)
    p = {"pressure": np.zeros(scene.probes.count)}
    a = unit.step(0.0, 0.01, p)["pose"]
    with pytest.raises(UnitError, match="restore: not a unit state"):
        unit.restore(pickle.dumps({"model": Touch(), "pressure": Touch()}))
    time.sleep(0.2)
    assert not target.exists()
    b = unit.step(0.01, 0.01, p)["pose"]  # the unit is unchanged and still served
    assert np.isfinite(b).all() and not np.array_equal(a, b)
    unit.close()


@pytest.mark.parametrize("t,dt,why", [
    (0.0, 0.0, "expected 0 < dt"), (0.0, -1.0, "expected 0 < dt"),
    (0.0, 1e6, "expected 0 < dt"), (0.0, float("nan"), "finite"),
    (0.0, float("inf"), "finite"), (float("nan"), 0.01, "finite"), (0.0, True, "finite"),
])
def test_step_times_are_checked(dda_service, scene, t, dt, why) -> None:
    """dt = 1e6 wedged the DDA service on main; dt <= 0 and NaN were accepted."""
    unit = ZmqUnit(dda_service, "dda", timeout_s=20)
    unit.setup(scene)
    p = np.zeros(scene.probes.count)
    msg = {"op": "step", "t": t, "dt": dt, "inputs": {"pressure": p}}
    with pytest.raises(UnitError, match=why):
        unit.request(msg)
    assert np.isfinite(unit.step(0.0, 0.01, {"pressure": p})["pose"]).all()
    unit.close()


def test_step_inputs_are_checked(dda_service, scene) -> None:
    unit = ZmqUnit(dda_service, "dda", timeout_s=20)
    unit.setup(scene)
    n = scene.probes.count
    for inputs, why in [({"pressure": np.zeros(n + 1)}, "shape"),
                        ({"pressure": np.full(n, np.nan)}, "NaN"),
                        ({"pose": np.zeros((9, 3))}, "unknown input"),
                        ({"pressure": "lots"}, "numeric array"),
                        ([1, 2], "map")]:
        with pytest.raises(UnitError, match=why):
            unit.request({"op": "step", "t": 0.0, "dt": 0.01, "inputs": inputs})
    unit.close()


def test_one_orchestrator_at_a_time(dda_service, scene) -> None:
    """A second client's setup is refused as busy (on main it silently replaced the first's
    unit); it cannot step, save, restore or shut down the first's unit; after the first
    closes, the second gets the service."""
    a, b = ZmqUnit(dda_service, "dda", timeout_s=20), ZmqUnit(dda_service, "dda", timeout_s=20)
    a.setup(scene)
    p = {"pressure": np.zeros(scene.probes.count)}
    a.step(0.0, 0.01, p)
    assert b.ping()["leased"] is True
    with pytest.raises(BusyError, match="serving another orchestrator"):
        b.setup(scene)
    for op in ("step", "save", "contacts", "close", "shutdown"):
        reply = raw(dda_service, [encode({"op": op, "lease": "0" * 32, "t": 0.0, "dt": 0.01})])
        assert reply["ok"] is False and reply.get("busy") is True, op
    assert a.ping()["leased"] is True  # the shutdown was refused: the service is up
    a.step(0.01, 0.01, p)
    a.close()
    b.setup(scene)  # free again
    b.step(0.0, 0.01, p)
    b.close()


def test_a_lease_lapses_when_its_holder_goes_quiet(scene) -> None:
    proc, endpoint = start_service("services.dda", "--lease-idle-s", "1")
    try:
        a, b = ZmqUnit(endpoint, "dda", timeout_s=20), ZmqUnit(endpoint, "dda", timeout_s=20)
        a.setup(scene)
        time.sleep(2.0)  # a crashed orchestrator sends nothing more
        b.setup(scene)
        with pytest.raises(BusyError):
            a.step(0.0, 0.01, {"pressure": np.zeros(scene.probes.count)})
        b.close()
    finally:
        stop(proc)


def test_a_step_past_the_deadline_is_abandoned_and_the_service_keeps_answering(tmp_path) -> None:
    """The unit's step holds the interpreter lock for hours (security_units.Hog). The service
    still answers pings meanwhile, abandons the step at its deadline with an error reply, and
    serves the next setup; SIGTERM then ends it at once."""
    scene = load_scene("scenarios/wall-flat.toml")
    proc, endpoint = start_service("hog", "--step-timeout-s", "2", factory="security_units:Hog")
    try:
        unit = ZmqUnit(endpoint, "hog", timeout_s=60)
        unit.setup(scene)
        t0 = time.monotonic()
        unit.begin_step(0.0, 0.01, {"n": np.array([1e15])})
        other = ZmqUnit(endpoint, "hog", timeout_s=2)
        assert other.ping(timeout_s=2)["leased"] is True  # answered while the unit works
        with pytest.raises(UnitError, match="did not finish within the service's deadline"):
            unit.end_step()
        assert time.monotonic() - t0 < 20
        unit.setup(scene)
        assert unit.step(0.0, 0.01, {"n": np.array([10.0])})["x"][0] == pytest.approx(3.01)
        unit.begin_step(0.01, 0.01, {"n": np.array([1e15])})  # wedged again, then SIGTERM
        time.sleep(0.5)
        t1 = time.monotonic()
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(15) == 0
        assert time.monotonic() - t1 < 10
    finally:
        stop(proc)


def test_sigterm_ends_the_real_services(scene) -> None:
    for module in ("services.dda", "services.fluid"):
        proc, endpoint = start_service(module)
        unit = ZmqUnit(endpoint, module.split(".")[1], timeout_s=60)
        unit.setup(scene)
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(15) == 0
        assert "stopped" in proc.stderr.read().decode()


def test_oversized_message_is_dropped_and_the_service_survives() -> None:
    proc, endpoint = start_service("services.dda", "--max-message-mb", "1")
    try:
        assert raw(endpoint, [b"\x00" * (2 << 20)], timeout_s=2) is None  # connection dropped
        assert raw(endpoint, [encode({"op": "ping"})])["ok"] is True
    finally:
        stop(proc)


def test_dda_defaults_to_its_own_port_and_says_serving_only_once_bound() -> None:
    out = subprocess.run([sys.executable, "-m", "services.dda", "--help"], capture_output=True,
                         text=True, env=ENV, cwd=ROOT, timeout=60)
    assert "tcp://127.0.0.1:5556" in out.stdout
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        res = subprocess.run([sys.executable, "-m", "services.dda", "--bind",
                              f"tcp://127.0.0.1:{port}"], capture_output=True, text=True,
                             env=ENV, cwd=ROOT, timeout=60)
    assert res.returncode == 2
    assert "cannot bind" in res.stderr and "serving" not in res.stderr


def test_non_loopback_bind_needs_keys_or_insecure(tmp_path) -> None:
    port = free_port()
    res = subprocess.run([sys.executable, "-m", "services.dda", "--bind", f"tcp://0.0.0.0:{port}"],
                         capture_output=True, text=True, env=ENV, cwd=ROOT, timeout=60)
    assert res.returncode == 2 and "without CURVE keys" in res.stderr
    assert "serving" not in res.stderr
    proc, _ = start_service("services.dda", "--insecure")  # allowed when asked for
    stop(proc)


def test_curve_keys_admit_only_the_authorised_client(tmp_path, scene, capsys) -> None:
    keys, other = tmp_path / "keys", tmp_path / "other"
    assert main(["keys", str(keys)]) == 0
    assert main(["keys", str(other)]) == 0
    for f in ("server.key", "server.key_secret", "client.key", "client.key_secret",
              "authorized_clients/client.key"):
        assert (keys / f).is_file(), f
    assert (keys / "client.key_secret").stat().st_mode & 0o077 == 0
    assert main(["keys", str(keys)]) == 2  # existing keys are never replaced
    assert "already holds keys" in capsys.readouterr().err
    proc, endpoint = start_service("services.dda", "--keys", str(keys))
    try:
        with pytest.raises(UnitError, match="no reply"):
            ZmqUnit(endpoint, "dda", timeout_s=1).ping(timeout_s=1)  # no keys
        with pytest.raises(UnitError, match="no reply"):
            ZmqUnit(endpoint, "dda", timeout_s=1, keys_dir=str(other)).ping(timeout_s=1)
        unit = ZmqUnit(endpoint, "dda", timeout_s=60, keys_dir=str(keys))
        assert unit.ping()["secure"] is True
        unit.setup(scene)
        assert np.isfinite(unit.step(0.0, 0.01, {"pressure": np.zeros(scene.probes.count)})
                           ["pose"]).all()
        unit.close()
    finally:
        stop(proc)


def test_cosim_run_over_curve(tmp_path, capsys) -> None:
    """The orchestrator side of the keys: coupling.keys_dir (or COSIM_KEYS_DIR) in `cosim
    run`; the poses equal the in-process run's bit for bit."""
    keys = tmp_path / "keys"
    assert main(["keys", str(keys)]) == 0
    procs = [start_service(m, "--keys", str(keys)) for m in ("services.fluid", "services.dda")]
    try:
        sets = ['coupling.transport="zmq"', f'coupling.fluid_endpoint="{procs[0][1]}"',
                f'coupling.dda_endpoint="{procs[1][1]}"', f'coupling.keys_dir="{keys}"']
        common = [*SGN, "--no-progress", "--set", "coupling.duration_s=0.1"]
        assert main(["run", SCEN, "--out", str(tmp_path / "z"), *common,
                     *[a for s in sets for a in ("--set", s)]]) == 0
        assert main(["run", SCEN, "--out", str(tmp_path / "i"), *common]) == 0
        from orchestrator.readback import read_run

        z, i = read_run(tmp_path / "z" / "run.mcap"), read_run(tmp_path / "i" / "run.mcap")
        assert np.array_equal(z.pose, i.pose) and np.array_equal(z.pressure, i.pressure)
        capsys.readouterr()
        wrong = [*sets[:3], 'coupling.keys_dir="/nonexistent"']
        assert main(["run", SCEN, "--out", str(tmp_path / "w"), *common,
                     *[a for s in wrong for a in ("--set", s)]]) == 2
        assert "[coupling.keys_dir]" in capsys.readouterr().err
        assert not (tmp_path / "w").exists()
    finally:
        for p, _ in procs:
            stop(p)


def test_malformed_endpoint_is_one_clear_error(tmp_path, capsys) -> None:
    code = main(["run", SCEN, "--out", str(tmp_path / "r"), "--no-progress", "--set",
                 'coupling.transport="zmq"', "--set", 'coupling.fluid_endpoint="garbage"'])
    assert code == 2
    err = capsys.readouterr().err
    assert "[coupling.fluid_endpoint]" in err and "Traceback" not in err


def test_a_killed_service_leaves_no_worker_behind() -> None:
    """Even when the service itself is killed outright (SIGKILL), its unit's process goes."""
    proc, endpoint = start_service("hog", factory="security_units:Hog")
    try:
        scene = load_scene("scenarios/wall-flat.toml")
        unit = ZmqUnit(endpoint, "hog", timeout_s=30)
        unit.setup(scene)
        unit.begin_step(0.0, 0.01, {"n": np.array([1e15])})  # the worker is stuck in C
        time.sleep(0.5)
        children = Path(f"/proc/{proc.pid}/task/{proc.pid}/children").read_text().split()
        assert len(children) == 1
        worker = Path(f"/proc/{children[0]}")
        proc.kill()
        proc.wait(10)
        def alive() -> bool:
            try:
                return (worker / "stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
            except FileNotFoundError:
                return False

        t0 = time.monotonic()
        while alive():
            assert time.monotonic() - t0 < 10, "the worker outlived its service"
            time.sleep(0.1)
    finally:
        stop(proc)


def test_a_remote_setup_cannot_name_where_the_service_writes(tmp_path) -> None:
    """The issue's rmtree setup sent to the fluid service: refused with the key at fault (exit
    status 2 in `cosim run`), the folder untouched, the service still serving."""
    from services.scene.errors import ScenarioError

    precious = tmp_path / "precious"
    precious.mkdir()
    (precious / "thesis.tex").write_text("years of work")
    proc, endpoint = start_service("services.fluid")
    try:
        for where in (str(precious), "../../../../" + str(precious)):
            scene = load_scene(SCEN, ['fluid.model="openfoam"',
                                      f"fluid.openfoam_case_dir={where!r}"])
            unit = ZmqUnit(endpoint, "fluid", timeout_s=60)
            with pytest.raises(ScenarioError, match="inside the run's output folder") as e:
                unit.setup(scene)
            assert e.value.key == "fluid.openfoam_case_dir"
            unit.close()
        assert (precious / "thesis.tex").read_text() == "years of work"
        assert raw(endpoint, [encode({"op": "ping"})])["leased"] is False
    finally:
        stop(proc)
