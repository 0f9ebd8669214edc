"""docker-compose.yml: accepted by a strict Compose Specification parser, and its three
services run exactly as compose starts them.

The parser is the `compose-spec` package from PyPI (Python bindings of the Rust crate
compose_spec: unknown keys, wrong types, bad durations or conditions and undefined secrets
are errors). It reads the file as compose does before validating: YAML merge keys (`<<`)
applied (PyYAML, YAML 1.1; the crate does not apply them itself) and `${NAME:-default}`
interpolated (the crate does not interpolate either). A broken variant of each kind must be
refused, so the check cannot pass on a parser that accepts anything.

There is no Docker engine on this machine, so the engine's part is emulated and everything
else is the compose file's own: each service's command (the image's ENTRYPOINT for the
orchestrator), its image environment (Dockerfile ENV) and compose environment, its secrets
laid out at their targets, the healthchecks run until both units answer (depends_on:
service_healthy), the orchestrator started after, all three as an unprivileged user (the
compose `user:` ids) writing to the bind-mounted output directory. What is mapped, as the
engine would: container paths (/app, /run/secrets, /tmp) to folders of the test; the
service hostnames and 0.0.0.0 to 127.0.0.1, and the ports to free ones (other tests share
this machine). Reference for the values: the in-process run of the same scenario.
"""

from __future__ import annotations

import json
import os
import re
import shlex
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from ports import free_port

ROOT = Path(__file__).resolve().parents[1]
COMPOSE = ROOT / "docker-compose.yml"
DURATION = "0.2"


def _load() -> dict:
    import yaml

    return yaml.safe_load(COMPOSE.read_text())


_VAR = re.compile(r"\$\{(?P<name>\w+)(?::-(?P<default>[^}]*))?\}")


def interpolate(value, env: dict[str, str]):
    """Compose's ${NAME} / ${NAME:-default} interpolation, recursively."""
    if isinstance(value, str):
        return _VAR.sub(lambda m: env.get(m["name"]) or (m["default"] or ""), value)
    if isinstance(value, list):
        return [interpolate(v, env) for v in value]
    if isinstance(value, dict):
        return {k: interpolate(v, env) for k, v in value.items()}
    return value


def _parse(doc: dict) -> list[str]:
    """The compose_spec parser's reading of `doc` (merged and interpolated): service names,
    ValueError when the document is not a valid compose file."""
    from compose_spec import PyCompose

    compose = PyCompose.from_json(json.dumps(doc))
    compose.validate()  # cross references: secrets, networks, volumes, configs
    compose.to_spec()
    return compose.service_names()


def test_compose_file_is_accepted_by_a_strict_compose_spec_parser() -> None:
    doc = _load()
    for env in ({}, {"COSIM_UID": "1234", "COSIM_GID": "1234", "COSIM_DURATION_S": "0.5"}):
        assert _parse(interpolate(doc, env)) == ["fluid", "dda", "orchestrator"]


def _broken(path: str, value=None, rename: str | None = None) -> dict:
    """The interpolated compose document with one key renamed or one value replaced."""
    doc = interpolate(_load(), {})
    *parents, last = path.split(".")
    node = doc
    for key in parents:
        node = node[int(key)] if isinstance(node, list) else node[key]
    if rename is not None:
        node[rename] = node.pop(last)
    else:
        node[int(last) if isinstance(node, list) else last] = value
    return doc


@pytest.mark.parametrize("doc, message", [
    (_broken("services.fluid.healthcheck", rename="healthchek"), "healthchek"),
    (_broken("services.dda.build.dockerfile", rename="dockerfil"), "dockerfil"),
    (_broken("secrets", rename="secretz"), "secretz"),
    (_broken("services.dda.user", [1000]), "invalid type"),
    (_broken("services.dda.command", {"a": 1}), "invalid type"),
    (_broken("services.dda.healthcheck.retries", "many"), "invalid type"),
    (_broken("services.dda.healthcheck.interval", "5 parsecs"), "duration"),
    (_broken("services.orchestrator.depends_on.fluid.condition", "service_health"),
     "service_health"),
    (_broken("services.dda.secrets.0.source", "no_such_key"), "no_such_key"),
], ids=["service-key", "build-key", "top-level-key", "user-type", "command-type",
        "retries-type", "duration", "condition", "undefined-secret"])
def test_the_compose_parser_refuses_a_broken_compose_file(doc, message) -> None:
    with pytest.raises(ValueError, match=message):
        _parse(doc)


def test_compose_file_orders_checks_and_secures_the_stack() -> None:
    doc = interpolate(_load(), {"COSIM_UID": "1234", "COSIM_GID": "1234"})
    svc = doc["services"]
    for name, port in (("fluid", 5555), ("dda", 5556)):
        test = svc[name]["healthcheck"]["test"]
        assert test[0] == "CMD" and f"tcp://127.0.0.1:{port}" in test
        assert f"tcp://0.0.0.0:{port}" in svc[name]["command"]
    assert svc["orchestrator"]["depends_on"] == {
        "fluid": {"condition": "service_healthy"}, "dda": {"condition": "service_healthy"}}
    for s in svc.values():
        assert "ports" not in s  # nothing published to the host
        assert s["user"] == "1234:1234"
        assert s["environment"]["COSIM_KEYS_DIR"] == "/run/secrets/cosim-keys"
        targets = {x["target"] for x in s["secrets"]}
        assert all(t.startswith("/run/secrets/cosim-keys/") for t in targets)
    units = {x["target"].rsplit("/", 1)[-1] for x in svc["fluid"]["secrets"]}
    assert {"server.key_secret", "client.key"} <= units
    orch = {x["target"].rsplit("/", 1)[-1] for x in svc["orchestrator"]["secrets"]}
    assert "server.key_secret" not in orch and {"client.key_secret", "server.key"} <= orch
    assert set(doc["secrets"]) == {"server_key", "server_key_secret", "client_key",
                                   "client_key_secret"}


def test_units_bind_all_interfaces_only_with_curve_keys(tmp_path) -> None:
    """Secure default: the units listen on 0.0.0.0 in their containers, which only the
    server's CURVE keys make safe. No command, healthcheck or image asks for --insecure, the
    images set no COSIM_KEYS_DIR, and a unit started as its compose command but without the
    keys (the image run on its own, or the secrets left out) refuses to serve
    (services/protocol/server.py: a non-loopback bind needs keys or --insecure)."""
    doc = interpolate(_load(), {})
    for name in ("fluid", "dda"):
        s = doc["services"][name]
        image = dockerfile(ROOT / s["build"]["dockerfile"])
        argv = [*image["entrypoint"], *s["command"], *s["healthcheck"]["test"], *image["cmd"]]
        assert "--insecure" not in argv and "COSIM_KEYS_DIR" not in image["env"]
        keys = s["environment"]["COSIM_KEYS_DIR"]
        targets = {x["target"] for x in s["secrets"]}
        assert {f"{keys}/server.key_secret", f"{keys}/authorized_clients/client.key"} <= targets
        bind = s["command"][s["command"].index("--bind") + 1]
        assert bind.startswith("tcp://0.0.0.0:")
        port = free_port()  # refused before it binds; a free port all the same
        cmd = [sys.executable if a == "python" else a for a in s["command"]]
        cmd[cmd.index(bind)] = f"tcp://0.0.0.0:{port}"
        env = {**image["env"], "PATH": "/usr/bin:/bin", "HOME": str(tmp_path)}
        proc = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True,
                              timeout=300)
        assert proc.returncode == 2 and "without CURVE keys" in proc.stderr, proc.stderr[-800:]
        assert "serving" not in proc.stderr


def dockerfile(path: Path) -> dict:
    """WORKDIR, ENV, ENTRYPOINT and CMD of a Dockerfile (the forms ours use)."""
    out: dict = {"env": {}, "entrypoint": [], "cmd": [], "workdir": "/"}
    env = out["env"]
    for line in path.read_text().splitlines():
        word, _, rest = line.strip().partition(" ")
        if word == "ENV":
            for item in shlex.split(rest):
                k, _, v = item.partition("=")
                env[k] = re.sub(r"\$(\w+)", lambda m: env.get(m[1], f"${m[1]}"), v)
        elif word in ("ENTRYPOINT", "CMD"):
            out[word.lower()] = json.loads(rest)
        elif word == "WORKDIR":
            out["workdir"] = rest
    return out


class Engine:
    """What the Docker engine would do for this compose file, on this machine."""

    def __init__(self, tmp: Path, uid: int, gid: int, python: list[str],
                 pythonpath: str) -> None:
        self.tmp = tmp
        self.uid, self.gid = uid, gid
        self.python, self.pythonpath = python, pythonpath
        self.ports = {5555: free_port(), 5556: free_port()}
        self.app = tmp / "app"  # the images' WORKDIR: what they COPY, plus the ./out mount
        self.app.mkdir()
        for name in ("scenarios", "docker", "services", "orchestrator", "fmus"):
            (self.app / name).symlink_to(ROOT / name)
        self.host_out = tmp / "out"  # `mkdir -p out` by the user whose ids compose passes
        self.host_out.mkdir()
        if os.geteuid() == 0:
            os.chown(self.host_out, uid, gid)
        (self.app / "out").symlink_to(self.host_out)
        self.keys = tmp / "keys"  # `cosim keys keys`
        write_keys(self.keys)
        if os.geteuid() == 0:
            shutil.chown(self.keys, uid, gid)
            for f in self.keys.rglob("*"):
                os.chown(f, uid, gid)
        self.procs: list[subprocess.Popen] = []

    def map_path(self, s: str, svc: str) -> str:
        """Container paths to this test's folders, each mapped once."""
        where = {"/run/secrets/": f"{self.tmp}/secrets-{svc}/",
                 "/tmp/": f"{self.tmp}/tmp-{svc}/", "/app/": f"{self.app}/"}
        return re.sub(r"(?<![\w/])(/run/secrets/|/tmp/|/app/)", lambda m: where[m[1]], s)

    def map_arg(self, s: str, svc: str) -> str:
        s = self.map_path(s, svc)
        for host in ("fluid", "dda", "0.0.0.0"):
            s = s.replace(f"tcp://{host}:", "tcp://127.0.0.1:")
        for inside, outside in self.ports.items():
            s = s.replace(f"127.0.0.1:{inside}", f"127.0.0.1:{outside}")
        return s

    def lay_secrets(self, doc: dict, svc: str) -> None:
        for item in doc["services"][svc].get("secrets", []):
            src = ROOT / doc["secrets"][item["source"]]["file"]
            dest = Path(self.map_path(item["target"], svc))
            dest.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(self.keys / src.name, dest)  # ./keys/X of the compose file
        if os.geteuid() == 0:
            for f in [self.tmp / f"secrets-{svc}", *(self.tmp / f"secrets-{svc}").rglob("*")]:
                if f.exists():
                    os.chown(f, self.uid, self.gid)

    def environment(self, doc: dict, svc: str) -> dict[str, str]:
        build = doc["services"][svc]["build"]
        image = dockerfile(ROOT / build["dockerfile"])
        env = {"PATH": "/usr/bin:/bin", "HOME": "/"}
        if self.pythonpath:
            env["PYTHONPATH"] = self.pythonpath
        for k, v in {**image["env"], **doc["services"][svc].get("environment", {})}.items():
            if k == "PATH":
                continue  # /venv/bin of the image is this checkout's venv here
            env[k] = self.map_path(str(v), svc)
        tmp = self.tmp / f"tmp-{svc}"
        tmp.mkdir(exist_ok=True)
        if os.geteuid() == 0:
            os.chown(tmp, self.uid, self.gid)
        env["TMPDIR"] = str(tmp)
        return env

    def argv(self, doc: dict, svc: str) -> list[str]:
        image = dockerfile(ROOT / doc["services"][svc]["build"]["dockerfile"])
        cmd = doc["services"][svc].get("command", image["cmd"])
        argv = [*image["entrypoint"], *cmd]
        return self.program([self.map_arg(a, svc) for a in argv])

    def program(self, argv: list[str]) -> list[str]:
        """The image's programs here: its python, and `cosim` (its console script runs
        orchestrator.cli:main)."""
        if argv[0] == "python":
            return [*self.python, *argv[1:]]
        if argv[0] == "cosim":
            return [*self.python, "-m", "orchestrator.cli", *argv[1:]]
        return argv

    def popen(self, argv: list[str], env: dict[str, str], **kw) -> subprocess.Popen:
        if os.geteuid() == 0:
            kw.update(user=self.uid, group=self.gid, extra_groups=[])
        return subprocess.Popen(argv, env=env, cwd=self.app, **kw)

    def start(self, doc: dict, svc: str) -> None:
        self.lay_secrets(doc, svc)
        log = open(self.tmp / f"{svc}.log", "w")
        self.procs.append(self.popen(self.argv(doc, svc), self.environment(doc, svc),
                                     stdout=log, stderr=subprocess.STDOUT))

    def wait_healthy(self, doc: dict, svc: str) -> None:
        hc = doc["services"][svc]["healthcheck"]
        test = self.program([self.map_arg(a, svc) for a in hc["test"][1:]])
        env = self.environment(doc, svc)
        for _ in range(int(hc["retries"]) + 12):  # start_period, then the retries
            proc = self.popen(test, env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
            out, _ = proc.communicate(timeout=60)
            if proc.returncode == 0:
                return
            time.sleep(float(hc["interval"].rstrip("s")))
        raise AssertionError(f"{svc} never became healthy: {out.decode()[-500:]}")

    def stop(self) -> None:
        for p in self.procs:
            p.terminate()
        for p in self.procs:
            try:
                p.wait(20)
            except subprocess.TimeoutExpired:
                p.kill()


def write_keys(d: Path) -> None:
    """The key files `cosim keys DIR` writes (PROTOCOL v2: zmq.auth certificates)."""
    import zmq.auth

    (d / "authorized_clients").mkdir(parents=True)
    zmq.auth.create_certificates(d, "server")
    zmq.auth.create_certificates(d, "client")
    shutil.copy2(d / "client.key", d / "authorized_clients" / "client.key")


def _unprivileged() -> tuple[int, int, list[str], str]:
    """Ids to run as, and a Python that user can run with this checkout's packages: this
    interpreter, or (when it lives where that user may not go, e.g. under /root) the
    system's Python of the same version with this venv's site-packages and the checkout."""
    if os.geteuid() != 0:
        return os.getuid(), os.getgid(), [sys.executable], ""
    import numpy

    uid = gid = 65534  # nobody
    site = str(Path(numpy.__file__).resolve().parents[1])
    version = f"python{sys.version_info.major}.{sys.version_info.minor}"
    why = ""
    for python, path in (([sys.executable], ""), ([f"/usr/bin/{version}", "-s"],
                                                  f"{site}:{ROOT}")):
        env = {"PATH": "/usr/bin:/bin", **({"PYTHONPATH": path} if path else {})}
        try:
            probe = subprocess.run([*python, "-c", "import services, orchestrator, numba"],
                                   user=uid, group=gid, extra_groups=[], cwd="/", env=env,
                                   capture_output=True, text=True)
        except OSError as exc:
            why = str(exc)
            continue
        if probe.returncode == 0:
            return uid, gid, python, path
        why = probe.stderr[-300:]
    pytest.skip(f"no Python that uid {uid} can run with this checkout: {why}")


@pytest.fixture
def world_tmp():
    """A folder the unprivileged user can reach (pytest's tmp_path is under a 0700 folder)."""
    import tempfile

    d = Path(tempfile.mkdtemp(prefix="cosim-compose-"))
    d.chmod(0o755)
    yield d
    shutil.rmtree(d, ignore_errors=True)


def test_the_three_services_run_as_compose_starts_them(world_tmp) -> None:
    from orchestrator.cli import main
    from orchestrator.readback import read_run

    uid, gid, python, pythonpath = _unprivileged()
    # SGN (run although its envelope refuses the overtopped paper scene): the deployment is
    # tested here, not the fluid model `auto` picks (OpenFOAM)
    env = {"COSIM_UID": str(uid), "COSIM_GID": str(gid), "COSIM_DURATION_S": DURATION,
           "COSIM_FLUID": "sgn", "COSIM_PROCEED_OUTSIDE_VALIDITY": "true"}
    doc = interpolate(_load(), env)
    assert doc["services"]["orchestrator"]["user"] == f"{uid}:{gid}"
    tmp_path = world_tmp
    engine = Engine(tmp_path, uid, gid, python, pythonpath)
    try:
        for svc in ("fluid", "dda"):
            engine.start(doc, svc)
        for svc, cond in doc["services"]["orchestrator"]["depends_on"].items():
            assert cond["condition"] == "service_healthy"
            engine.wait_healthy(doc, svc)
        engine.lay_secrets(doc, "orchestrator")
        orch = engine.popen(engine.argv(doc, "orchestrator"),
                            engine.environment(doc, "orchestrator"),
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
        out, _ = orch.communicate(timeout=900)
        log_path = engine.host_out / "compose-paper-caisson" / "run.mcap"
        first = log_path.read_bytes() if log_path.exists() else None
        # a second `compose up` into the same ./out: refused, the first run left as it was
        again = engine.popen(engine.argv(doc, "orchestrator"),
                             engine.environment(doc, "orchestrator"),
                             stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
        out_again, _ = again.communicate(timeout=300)
    finally:
        engine.stop()
    logs = "".join((tmp_path / f"{s}.log").read_text() for s in ("fluid", "dda"))
    assert orch.returncode == 0, out.decode()[-3000:] + logs[-2000:]
    run_dir = engine.host_out / "compose-paper-caisson"
    assert again.returncode != 0 and b"already holds a run" in out_again, out_again[-2000:]
    assert (run_dir / "run.mcap").read_bytes() == first
    assert (run_dir / "run.mcap").stat().st_uid == uid  # written by the container's user
    got = read_run(run_dir / "run.mcap")
    assert got.status["status"] == "completed"
    ref_dir = tmp_path / "inproc"
    assert main(["run", str(ROOT / "scenarios/paper-caisson.toml"), "--out", str(ref_dir),
                 "--no-progress", "--fluid", "sgn", "--set", "fluid.proceed_outside_validity=true",
                 "--set", f"coupling.duration_s={DURATION}"]) == 0
    ref = read_run(ref_dir / "run.mcap")
    assert got.n_windows == ref.n_windows == round(float(DURATION) / 0.01)
    assert np.abs(got.pose - ref.pose).max() <= 1e-12
