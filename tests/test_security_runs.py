"""Outputs are never lost, through the real `cosim run` with the real units (SGN fluid, DDA).

On main: a second run silently overwrote the first; a run refused at setup deleted the previous
run's run.mcap and left a mixed folder; two orchestrators on one pair of services both ran, one
"completing" with wrong poses; SIGTERM ended a run with exit 143, no message, no summary and the
windows lost; a full disk gave a traceback and an unreadable log. Each is shown fixed here."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from ports import free_port

from orchestrator.cli import main
from orchestrator.readback import read_run
from orchestrator.testing import check_run_log

# SGN on the paper scene although it neglects the overtopping (its validity envelope
# refuses the scene; these tests are not about the fluid)
SGN = ["--fluid", "sgn", "--set", "fluid.proceed_outside_validity=true"]
ROOT = Path(__file__).resolve().parents[1]
TESTS = Path(__file__).resolve().parent
SCEN = str(ROOT / "scenarios" / "paper-caisson.toml")
# SGN on the paper scene for speed: outside its measured envelope, so it must be asked for
SGN = ["--fluid", "sgn", "--set", "fluid.proceed_outside_validity=true"]
ENV = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), str(TESTS)])}


def cosim(*args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "orchestrator.cli", *args], env=ENV,
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE)


def _snapshot(d: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(d.iterdir()) if p.is_file()}


def test_an_existing_run_folder_is_kept_intact(tmp_path, capsys) -> None:
    out = tmp_path / "run"
    short = [*SGN, "--no-progress", "--set", "coupling.duration_s=0.05"]
    assert main(["run", SCEN, "--out", str(out), *short]) == 0
    before = _snapshot(out)
    assert set(before) == {"run.mcap", "scenario.toml", "summary.json"}
    capsys.readouterr()
    # a second run into the same folder is refused and touches nothing
    assert main(["run", SCEN, "--out", str(out), *short]) == 2
    err = capsys.readouterr().err
    assert "already holds a run" in err and "--overwrite" in err
    assert _snapshot(out) == before
    # a run refused at setup (the analytic model is not valid for this scene), even with
    # --overwrite, leaves the old run as it was: no deleted log, no mixed folder
    assert main(["run", SCEN, "--out", str(out), "--overwrite", "--no-progress",
                 "--fluid", "analytic", "--set", "coupling.duration_s=0.05"]) == 2
    assert "[fluid.model]" in capsys.readouterr().err
    assert _snapshot(out) == before
    # --overwrite with a run that goes: the folder holds the new run only
    assert main(["run", SCEN, "--out", str(out), "--overwrite", *short[:-1],
                 "coupling.duration_s=0.03"]) == 0
    after = _snapshot(out)
    assert set(after) == {"run.mcap", "scenario.toml", "summary.json"}
    assert json.loads(after["summary.json"])["windows"] == 3
    assert read_run(out / "run.mcap").n_windows == 3


@pytest.fixture(scope="module")
def services():
    procs, sets = [], ['coupling.transport="zmq"']
    for name in ("fluid", "dda"):
        ep = f"tcp://127.0.0.1:{free_port()}"
        p = subprocess.Popen([sys.executable, "-m", f"services.{name}", "--bind", ep],
                             env=ENV, cwd=ROOT, stderr=subprocess.PIPE)
        assert "serving on" in p.stderr.readline().decode()
        procs.append((p, ep))
        sets.append(f'coupling.{name}_endpoint="{ep}"')
    yield [a for s in sets for a in ("--set", s)], procs
    for p, _ in procs:
        p.send_signal(signal.SIGTERM)
        p.wait(20)


def _leased(endpoint: str) -> bool:
    from services.protocol.client import ZmqUnit

    u = ZmqUnit(endpoint, "probe", timeout_s=2)
    try:
        return bool(u.ping(timeout_s=2)["leased"])
    finally:
        u.close()


def test_two_orchestrators_second_refused_first_bit_for_bit(services, tmp_path, capsys) -> None:
    """While run A holds the services, run B is refused before it writes anything; A's poses
    and pressures equal those of the same run made alone, bit for bit."""
    sets, procs = services
    args = ["run", SCEN, *SGN, "--no-progress", *sets,
            "--set", "coupling.duration_s=1.0"]
    a = cosim(*args, "--out", str(tmp_path / "a"))
    t0 = time.monotonic()
    while not _leased(procs[1][1]):
        assert a.poll() is None, a.stderr.read().decode()
        assert time.monotonic() - t0 < 120
        time.sleep(0.05)
    assert main([*args, "--out", str(tmp_path / "b")]) == 2
    err = capsys.readouterr().err
    assert "busy" in err and "serving another orchestrator" in err
    assert not (tmp_path / "b").exists()
    _, a_err = a.communicate(timeout=300)
    assert a.returncode == 0, a_err.decode()
    assert main([*args, "--out", str(tmp_path / "solo")]) == 0  # the services are free again
    ra, solo = read_run(tmp_path / "a" / "run.mcap"), read_run(tmp_path / "solo" / "run.mcap")
    assert ra.n_windows == solo.n_windows == 100
    assert np.array_equal(ra.pose, solo.pose) and np.array_equal(ra.pressure, solo.pressure)
    assert np.abs(ra.pose).max() > 0  # the units moved: a comparison that can fail


def _wait_for_windows(out: Path, proc, n_bytes: int = 1000, timeout: float = 120) -> None:
    """Until the log holds more than the header the writer process puts in it while the units
    set up (41 bytes): the scene and the first windows, i.e. the run has started."""
    t0 = time.monotonic()
    part = out / "run.mcap.partial"
    while not (part.exists() and part.stat().st_size >= n_bytes):
        assert proc.poll() is None, proc.stderr.read().decode()
        assert time.monotonic() - t0 < timeout
        time.sleep(0.05)


@pytest.mark.parametrize("signame", ["SIGTERM", "SIGHUP"])
def test_sigterm_ends_a_run_like_ctrl_c(tmp_path, signame) -> None:
    """What `docker stop`, `timeout` and schedulers send: one line, exit 128 + signal, the
    log finished with every accepted window, the summary written."""
    out = tmp_path / "r"
    p = cosim("run", SCEN, *SGN, "--no-progress", "--out", str(out))
    _wait_for_windows(out, p)
    time.sleep(1.5)  # some windows
    sig = getattr(signal, signame)
    p.send_signal(sig)
    _, stderr = p.communicate(timeout=120)
    err = stderr.decode().strip()
    assert p.returncode == 128 + sig, err
    assert len(err.splitlines()) == 1 and f"terminated by {signame}" in err, err
    run = read_run(out / "run.mcap")
    assert run.status["status"] == "interrupted"
    assert run.status["message"] == f"terminated by {signame} after {run.n_windows} windows"
    assert 0 < run.n_windows < 3000
    counts = check_run_log(out / "run.mcap")
    assert counts["/dda/pose"] == counts["/coupling/window"] == run.n_windows
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "interrupted" and s["windows"] == run.n_windows
    assert not (out / "run.mcap.partial").exists() and not (out / "run.mcap.reserve").exists()


def _mount_tmpfs(where: Path, size: str) -> bool:
    if os.geteuid() != 0 or shutil.which("mount") is None:
        return False
    where.mkdir()
    res = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(where)],
                         capture_output=True)
    return res.returncode == 0


def test_a_full_disk_ends_the_run_like_ctrl_c(tmp_path) -> None:
    """A small tmpfs, nearly full already, fills up during a 30 s run: the run ends with one
    line and exit 1, and the log on that disk is finished, holding every window the run
    accepted, with the summary."""
    disk = tmp_path / "disk"
    if not _mount_tmpfs(disk, "4m"):
        pytest.skip("cannot mount a tmpfs here (needs root)")
    try:
        free = shutil.disk_usage(disk).free
        with open(disk / "filler", "wb") as f:  # leave 800 KiB: a few hundred windows
            f.write(b"\0" * (free - 800 * 1024))
        out = disk / "r"
        p = cosim("run", SCEN, *SGN, "--no-progress", "--out", str(out))
        _, stderr = p.communicate(timeout=600)
        err = stderr.decode().strip()
        assert p.returncode == 1, err
        assert len(err.splitlines()) == 1 and "disk full" in err, err
        assert "Traceback" not in err
        run = read_run(out / "run.mcap")
        assert run.status["status"] == "failed" and "disk full" in run.status["message"]
        n = run.n_windows
        assert 0 < n < 3000 and run.status["windows"] == n
        counts = check_run_log(out / "run.mcap")
        assert counts["/dda/pose"] == counts["/coupling/window"] == n
        s = json.loads((out / "summary.json").read_text())
        assert s["windows"] == n and s["status"] == "failed"
        assert not (out / "run.mcap.reserve").exists()
    finally:
        subprocess.run(["umount", str(disk)], check=False)
