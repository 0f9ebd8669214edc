"""Robust readback (orchestrator/readback.py) of a real run's log.

On main, `cosim inspect/report/replay` read with chunk CRCs off: of 150 single-bit flips in a
good log, 12 silently changed poses or pressures and 59 gave tracebacks, and a log whose footer
was cut (a crash at the very end) held every window but was refused. Here: every flip is either
caught (one clear error) or provably harmless (the data read equal the original's); a cut log
is read up to its last complete window with a warning; `cosim inspect --recover` writes a
finished copy; foreign or malformed files are one clear error."""

from __future__ import annotations

import json
import random
import shutil
from pathlib import Path

import numpy as np
import pytest
from mcap.writer import Writer

from orchestrator.cli import UserError, main
from orchestrator.readback import read_run, scan

# SGN on the paper scene although it neglects the overtopping (its validity envelope
# refuses the scene; these tests are not about the fluid)
SGN = ["--fluid", "sgn", "--set", "fluid.proceed_outside_validity=true"]
ROOT = Path(__file__).resolve().parents[1]
SCEN = str(ROOT / "scenarios" / "paper-caisson.toml")
# SGN on the paper scene for speed: outside its measured envelope, so it must be asked for
SGN = ["--fluid", "sgn", "--set", "fluid.proceed_outside_validity=true"]
N = 150  # 1.5 s of 0.01 s windows: two chunks


@pytest.fixture(scope="module")
def good(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("good")
    assert main(["run", SCEN, *SGN, "--no-progress", "--out", str(out / "r"),
                 "--set", f"coupling.duration_s={N / 100}"]) == 0
    return out / "r" / "run.mcap"


def _same(a, b, n: int | None = None) -> bool:
    n = b.n_windows if n is None else n
    return (a.n_windows == n and np.array_equal(a.pose, b.pose[:n])
            and np.array_equal(a.pressure, b.pressure[:n]) and np.array_equal(a.eta, b.eta[:n])
            and np.array_equal(a.velocity, b.velocity[:n]) and a.windows == b.windows[:n]
            and a.contacts == b.contacts[:n])


def test_good_log_reads_back_whole(good, capsys) -> None:
    run = read_run(good)
    assert run.n_windows == N and run.problem == "" and run.status["status"] == "completed"
    assert capsys.readouterr().err == ""
    assert len(scan(good).messages) > N * 5


def _chunk_offsets(path: Path) -> list[tuple[int, int]]:
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        s = make_reader(f).get_summary()
    return [(c.chunk_start_offset, c.chunk_length) for c in s.chunk_indexes]


def test_a_bit_flip_in_a_chunk_is_detected(good, tmp_path, capsys) -> None:
    bad = tmp_path / "bad.mcap"
    data = bytearray(good.read_bytes())
    start, length = _chunk_offsets(good)[1]
    data[start + length // 2] ^= 0x10
    bad.write_bytes(bytes(data))
    assert main(["inspect", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "is damaged" in err and "--recover" in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1
    fixed = tmp_path / "fixed.mcap"
    assert main(["inspect", str(bad), "--recover", str(fixed)]) == 0
    rec, ref = read_run(fixed), read_run(good)
    assert 0 < rec.n_windows < N and _same(rec, ref, rec.n_windows)  # the windows before it
    assert rec.status["status"] == "failed" and "recovered" in rec.status["message"]


def test_single_bit_flips_are_caught_or_harmless(good, tmp_path) -> None:
    """150 random single-bit flips over the whole file (seeded): each read either fails with
    one UserError or gives exactly the original data; never a traceback, never other data."""
    ref = read_run(good, warn=False)
    base = good.read_bytes()
    rng = random.Random(20240)
    bad = tmp_path / "flip.mcap"
    caught = harmless = 0
    for _ in range(150):
        data = bytearray(base)
        i = rng.randrange(len(data))
        data[i] ^= 1 << rng.randrange(8)
        bad.write_bytes(bytes(data))
        try:
            run = read_run(bad, warn=False)
        except UserError as exc:
            assert "\n" not in str(exc)
            caught += 1
            continue
        assert _same(run, ref) and run.status == ref.status, f"byte {i}: data changed"
        harmless += 1
    print(f"single-bit flips: {caught} caught, {harmless} harmless (data equal)")
    assert caught + harmless == 150 and caught > 100


def test_a_cut_footer_recovers_every_window(good, tmp_path, capsys) -> None:
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(good.read_bytes()[:-37])  # footer record and closing magic gone
    run = read_run(cut)
    assert "warning" in capsys.readouterr().err and run.problem
    assert _same(run, read_run(good, warn=False)) and run.status["status"] == "completed"
    fixed = tmp_path / "fixed.mcap"
    assert main(["inspect", str(cut), "--recover", str(fixed)]) == 0
    capsys.readouterr()
    again = read_run(fixed)
    assert again.problem == "" and capsys.readouterr().err == ""
    assert _same(again, read_run(good, warn=False))
    assert again.status["status"] == "completed"  # the run's own status survived
    assert main(["inspect", str(cut), "--recover", str(fixed)]) == 2  # never overwritten


def test_a_log_cut_mid_data_reads_its_complete_windows(good, tmp_path, capsys) -> None:
    """A writer killed mid-run: the log ends inside a chunk. The chunks before it are read,
    with a warning naming how many windows they hold; report and replay work on it."""
    (s2, l2) = _chunk_offsets(good)[1]
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(good.read_bytes()[: s2 + l2 // 3])
    run = read_run(cut)
    err = capsys.readouterr().err
    assert f"reading the {run.n_windows} complete windows" in err
    assert 50 < run.n_windows < N and _same(run, read_run(good, warn=False), run.n_windows)
    assert run.status["status"] == "failed"
    assert main(["report", str(cut), "--out", str(tmp_path / "rep")]) == 0
    assert len(list((tmp_path / "rep").glob("*.png"))) == 5
    fixed = tmp_path / "fixed.mcap"
    assert main(["inspect", str(cut), "--recover", str(fixed)]) == 0
    assert read_run(fixed).n_windows == run.n_windows


def test_foreign_and_malformed_files_are_one_clear_error(good, tmp_path, capsys) -> None:
    text = tmp_path / "notes.mcap"
    text.write_text("not a log")
    other = tmp_path / "other.mcap"
    with open(other, "wb") as f:
        w = Writer(f)
        w.start()
        sid = w.register_schema("x", "jsonschema", b"{}")
        cid = w.register_channel("/camera", "json", sid)
        w.add_message(cid, log_time=1, publish_time=1, data=b"{}")
        w.finish()
    malformed = tmp_path / "malformed.mcap"
    with open(malformed, "wb") as f:
        w = Writer(f)
        w.start()
        sid = w.register_schema("x", "jsonschema", b"{}")
        ids = {t: w.register_channel(t, "json", sid) for t in ("/scene", "/dda/pose")}
        w.add_message(ids["/scene"], log_time=0, publish_time=0, data=json.dumps(
            {"probes": {"points": []}, "gauges": {"names": []}, "blocks": [1, 2]}).encode())
        w.add_message(ids["/dda/pose"], log_time=1, publish_time=1,
                      data=json.dumps({"window": 0, "t": 0.01, "pose": [1, 2, 3]}).encode())
        w.finish()
    for path, says in ((text, "is not an MCAP file"), (other, "not a cosim run log"),
                       (malformed, "is malformed"), (tmp_path / "none.mcap", "no such run")):
        assert main(["inspect", str(path)]) == 2
        err = capsys.readouterr().err
        assert says in err and "Traceback" not in err, err
        assert len(err.strip().splitlines()) == 1
    shutil.copy(good, tmp_path / "copy.mcap")
    assert main(["inspect", str(tmp_path / "copy.mcap"), "--recover",
                 str(tmp_path / "copy.mcap")]) == 2


@pytest.mark.parametrize("background", [True, False])
def test_values_json_cannot_hold_do_not_break_the_log(tmp_path, background) -> None:
    """On main a non-finite number reaching the MCAP writer (1e308 * density, an Inf
    residual) was a JSON traceback and a lost log; now it is written as null."""
    from dataclasses import replace

    from orchestrator.observers.base import RunStatus
    from orchestrator.observers.mcap_log import McapLogger
    from orchestrator.runner import run_coupled
    from orchestrator.testing import ToyFluid, ToySolid
    from services.scene import load_scene

    class Keep:
        def start(self, info):
            self.info, self.recs = info, []

        def window(self, rec):
            self.recs.append(rec)

        def finish(self, status):
            pass

    keep = Keep()
    run_coupled(load_scene(SCEN, ["coupling.duration_s=0.03"]), ToyFluid(), ToySolid(), [keep])
    path = tmp_path / "run.mcap"
    log = McapLogger(path, background=background)
    log.start(keep.info)
    for k, rec in enumerate(keep.recs):
        log.window(replace(rec, residual_pose=float("inf"), residual_pressure=float("nan"),
                           wall={"fluid": float("inf")}) if k == 1 else rec)
    log.finish(RunStatus("completed", 3, wall_s=float("nan")))
    run = read_run(path)
    assert run.n_windows == 3 and np.isnan(run.windows[1]["residual_pose"])
    assert np.isnan(run.windows[1]["wall_s"]["fluid"]) and run.status["wall_s"] is None
    assert main(["inspect", str(path)]) == 0
